"""Packaging: the ament shim, the ros2 fallback CLI and a colcon build of ros2_ws."""

import ast
import os
from pathlib import Path
import shutil
import subprocess
import sys

from ament_index_python import get_package_prefix
from cyl_venv.ament_shim import PACKAGES as SHIM_PACKAGES
import pytest


ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())
VENV_BIN = Path(sys.executable).parent
INDEX = Path('share', 'ament_index', 'resource_index', 'packages')


def console_scripts(package):
    """Return the console_scripts names declared in the package's setup.py."""
    tree = ast.parse((SRC / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            specs = ast.literal_eval(node.value)['console_scripts']
            return sorted(spec.split('=')[0].strip() for spec in specs)
    return []


def clean_env(**extra):
    """Return os.environ without ROS/colcon path variables, updated with ``extra``."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH')
    }
    env.update(extra)
    return env


def run(cmd, **kwargs):
    """Run ``cmd`` capturing text output."""
    return subprocess.run(
        [str(c) for c in cmd], capture_output=True, text=True, timeout=120, **kwargs
    )


def run_shim(prefix, path):
    """Run the shim on ``prefix`` with ``PATH=path``; assert success and return stdout."""
    proc = run(
        [sys.executable, '-m', 'cyl_venv.ament_shim', '--prefix', prefix],
        env=clean_env(PATH=str(path)),
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def snapshot(prefix):
    """Return {relative path: content or link target} of every file below ``prefix``."""
    return {
        str(p.relative_to(prefix)): os.readlink(p) if p.is_symlink() else p.read_bytes()
        for p in sorted(prefix.rglob('*'))
        if p.is_file() or p.is_symlink()
    }


@pytest.fixture(scope='module')
def no_ros2_path(tmp_path_factory):
    """Return a PATH without any ros2 on it."""
    return tmp_path_factory.mktemp('empty_path')


@pytest.fixture(scope='module')
def shim_prefix(tmp_path_factory, no_ros2_path):
    """Return a fresh prefix the shim has set up (twice, checking it is idempotent)."""
    prefix = tmp_path_factory.mktemp('prefix')
    run_shim(prefix, no_ros2_path)
    first = snapshot(prefix)
    run_shim(prefix, no_ros2_path)
    assert snapshot(prefix) == first
    return prefix


def ros2(prefix, *args):
    """Run the fallback installed in ``prefix`` with only ``prefix`` on AMENT_PREFIX_PATH."""
    return run([prefix / 'bin' / 'ros2', *args], env=clean_env(AMENT_PREFIX_PATH=str(prefix)))


def assert_ament_layout(prefix: Path, package: str) -> list:
    """
    Assert ``prefix`` holds ``package`` as an ament prefix does; return its executables.

    The prefix must hold an index marker, package.xml, config files, and an executable
    ``lib/<package>/<exe>`` per console script; those executables are returned.
    """
    assert (prefix / INDEX / package).is_file()
    assert (prefix / 'share' / package / 'package.xml').is_file()
    for yaml in (SRC / package / 'config').glob('*.yaml'):
        assert (prefix / 'share' / package / 'config' / yaml.name).is_file(), yaml
    launchers = [prefix / 'lib' / package / exe for exe in console_scripts(package)]
    for launcher in launchers:
        assert launcher.is_file() and os.access(launcher, os.X_OK), launcher
    return launchers


def test_shim_covers_every_package():
    assert sorted(SHIM_PACKAGES) == PACKAGES


def test_shim_launchers_resolve_like_ros2run(shim_prefix, monkeypatch):
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(shim_prefix))
    for package in PACKAGES:
        prefix = Path(get_package_prefix(package))
        assert prefix == shim_prefix
        for launcher in assert_ament_layout(prefix, package):
            assert launcher.read_text().startswith(f'#!{sys.executable}\n')


def test_shim_removes_only_its_own_stale_launchers(tmp_path, no_ros2_path):
    run_shim(tmp_path, no_ros2_path)
    lib = tmp_path / 'lib' / 'cyl_sim'
    shutil.copy(lib / console_scripts('cyl_sim')[0], lib / 'removed_entry_point')
    (lib / 'foreign').write_text('#!/bin/sh\n')
    run_shim(tmp_path, no_ros2_path)
    assert not (lib / 'removed_entry_point').exists()
    assert (lib / 'foreign').exists()


def test_shim_installs_fallback_only_without_real_ros2(tmp_path, no_ros2_path):
    real_bin = tmp_path / 'real_bin'
    real_bin.mkdir()
    (real_bin / 'ros2').write_text('#!/bin/sh\n')
    (real_bin / 'ros2').chmod(0o755)
    prefix = tmp_path / 'prefix'
    fallback = prefix / 'bin' / 'ros2'

    assert 'using the real ros2' in run_shim(prefix, real_bin)
    assert not fallback.exists()
    run_shim(prefix, no_ros2_path)
    assert os.access(fallback, os.X_OK)
    run_shim(prefix, f'{prefix / "bin"}{os.pathsep}{real_bin}')
    assert not fallback.exists()


def test_venv_resolves_without_ament_prefix_path():
    """The venv's .pth (installed by `make setup`) puts the venv on AMENT_PREFIX_PATH."""
    code = (
        "from ament_index_python import get_package_prefix; print(get_package_prefix('cyl_sim'))"
    )
    for cmd in (
        [sys.executable, '-c', code],
        [sys.executable, '-m', 'cyl_venv.ros2_fallback', 'pkg', 'prefix', 'cyl_sim'],
    ):
        proc = run(cmd, env=clean_env())
        assert proc.returncode == 0, f'{proc.stderr}\n(has `make setup` run the shim on the venv?)'
        assert Path(proc.stdout.strip()).resolve() == Path(sys.prefix).resolve()


def test_fallback_runs_cyl_help(shim_prefix):
    proc = ros2(shim_prefix, 'run', 'cyl_control', 'cyl', '--help')
    assert proc.returncode == 0, proc.stderr
    assert 'usage' in proc.stdout.lower()


def test_fallback_errors_like_ros2run(shim_prefix):
    proc = ros2(shim_prefix, 'run', 'nonexistent_pkg', 'x')
    assert (proc.returncode, proc.stderr.strip()) == (1, "Package 'nonexistent_pkg' not found")
    proc = ros2(shim_prefix, 'run', 'cyl_control', 'no_such_exe')
    assert (proc.returncode, proc.stderr.strip()) == (1, 'No executable found')
    proc = ros2(shim_prefix, 'service', 'list')
    assert proc.returncode == 1 and 'provides only ros2 run, ros2 pkg, ros2 node' in proc.stderr


def test_fallback_pkg_verbs(shim_prefix):
    proc = ros2(shim_prefix, 'pkg', 'executables', 'cyl_control')
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [
        f'cyl_control {exe}' for exe in console_scripts('cyl_control')
    ]
    assert ros2(shim_prefix, 'pkg', 'prefix', 'cyl_sim').stdout.strip() == str(shim_prefix)
    assert set(PACKAGES) <= set(ros2(shim_prefix, 'pkg', 'list').stdout.split())


@pytest.fixture
def demo_prefix(tmp_path):
    """Return a hand-made ament prefix with a package 'demo' holding shell executables."""
    (tmp_path / INDEX).mkdir(parents=True)
    (tmp_path / INDEX / 'demo').touch()
    for rel, body in (
        ('args', 'echo "$@"'),
        ('pid', 'echo $$'),
        ('a/twin', ''),
        ('b/twin', ''),
        ('.hidden/args', ''),
    ):
        exe = tmp_path / 'lib' / 'demo' / rel
        exe.parent.mkdir(parents=True, exist_ok=True)
        exe.write_text(f'#!/bin/sh\n{body}\n')
        exe.chmod(0o755)
    return tmp_path


def fallback(prefix, *args):
    """Run the fallback module with only ``prefix`` (and the venv) on AMENT_PREFIX_PATH."""
    return run(
        [sys.executable, '-m', 'cyl_venv.ros2_fallback', *args],
        env=clean_env(AMENT_PREFIX_PATH=str(prefix)),
    )


def test_fallback_run_semantics(demo_prefix):
    proc = fallback(demo_prefix, 'run', 'demo', 'args', '--ros-args', '-p', 'x:=1')
    assert (proc.returncode, proc.stdout) == (0, '--ros-args -p x:=1\n')
    proc = fallback(demo_prefix, 'run', '--prefix', 'echo PREFIX', 'demo', 'args', '--help')
    assert proc.stdout == f'PREFIX {demo_prefix}/lib/demo/args --help\n'
    with subprocess.Popen(
        [sys.executable, '-m', 'cyl_venv.ros2_fallback', 'run', 'demo', 'pid'],
        stdout=subprocess.PIPE,
        text=True,
        env=clean_env(AMENT_PREFIX_PATH=str(demo_prefix)),
    ) as child:
        assert int(child.communicate(timeout=60)[0]) == child.pid  # exec'd, not a grandchild
    proc = fallback(demo_prefix, 'run', 'demo', 'twin')
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [
        'Multiple executables found:',
        f'- {demo_prefix}/lib/demo/a/twin',
        f'- {demo_prefix}/lib/demo/b/twin',
    ]


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """``colcon build`` of a copy of ros2_ws/src, shared by the colcon tests; returns install/."""
    ws = tmp_path_factory.mktemp('ws')
    shutil.copytree(SRC, ws / 'src', ignore=shutil.ignore_patterns('*.egg-info', '__pycache__'))
    env = clean_env(
        PATH=f'{VENV_BIN}{os.pathsep}{os.environ["PATH"]}', COLCON_HOME=str(ws / 'colcon_home')
    )
    env.pop('PYTHONPATH', None)
    proc = run(
        [
            VENV_BIN / 'colcon',
            'build',
            '--base-paths',
            'src',
            '--event-handlers',
            'console_cohesion+',
            'desktop_notification-',
        ],
        cwd=ws,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / 'install'


@pytest.mark.timeout(180)
def test_colcon_install_layout(colcon_install):
    for package in PACKAGES:
        assert_ament_layout(colcon_install / package, package)


@pytest.mark.timeout(180)
def test_colcon_cyl_starts_from_sourced_install(colcon_install):
    cyl = colcon_install / 'cyl_control' / 'lib' / 'cyl_control' / 'cyl'
    where = "import importlib.util; print(importlib.util.find_spec('cyl_control.cli').origin)"
    script = (f'source "{colcon_install}/setup.bash" && "{cyl}" --help && "{sys.executable}" -c '
              f'"{where}"')
    env = clean_env()
    env.pop('PYTHONPATH', None)
    proc = run(['bash', '-c', script], env=env)
    assert proc.returncode == 0, proc.stderr
    assert 'usage' in proc.stdout.lower()
    assert Path(proc.stdout.splitlines()[-1]).is_relative_to(colcon_install)
