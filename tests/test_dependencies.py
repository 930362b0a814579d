"""
The packages stand along one dependency direction and declare every import in their package.xml.

cyl_msgs_util (the graph's interface, bag stack, parameter machinery) is the ground floor, cyl_sim
stands on it, cyl_control on both. Every module a package imports (anywhere in its code, first use
inside a function included) is an ``exec_depend`` of its package.xml, and every ``exec_depend`` is
imported: a rosdep or bloom build gets exactly what the code needs. ``colcon graph`` shows the same
edges.
"""

import ast
import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest


SRC = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
#: each package and the workbench packages it may stand on
FLOORS = {
    'cyl_msgs_util': set(),
    'cyl_sim': {'cyl_msgs_util'},
    'cyl_control': {'cyl_msgs_util', 'cyl_sim'},
}
#: Python modules whose rosdep key is not their import name (pip-only ones have rosdep's ``-pip``
#: keys)
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'scipy': 'python3-scipy',
    'matplotlib': 'python3-matplotlib',
    'mcap': 'python3-mcap-pip',
    'rosbags': 'python3-rosbags-pip',
    'foxglove': 'python3-foxglove-sdk-pip',
    'zstandard': 'python3-zstandard',
    'distributed': 'python3-distributed',
    'pyarrow': 'python3-pyarrow',
}


def imported_modules(package: str) -> set:
    """Top-level names of every absolute import in the package's modules (setup.py excluded)."""
    names = set()
    for path in (SRC / package / package).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split('.')[0])
    return names - set(sys.stdlib_module_names) - {'__future__', package}


def declared(package: str, tag: str) -> set:
    root = ElementTree.parse(SRC / package / 'package.xml').getroot()
    return {element.text.strip() for element in root.iter(tag)}


@pytest.mark.parametrize('package', sorted(FLOORS))
def test_every_import_is_declared_and_every_declaration_imported(package):
    needed = {ROSDEP_KEYS.get(name, name) for name in imported_modules(package)}
    assert needed == declared(package, 'exec_depend'), (
        f'{package}: imported but not declared '
        f'{sorted(needed - declared(package, "exec_depend"))}, declared but not imported '
        f'{sorted(declared(package, "exec_depend") - needed)}'
    )


@pytest.mark.parametrize('package', sorted(FLOORS))
def test_packages_import_only_the_floors_below_them(package):
    ours = imported_modules(package) & set(FLOORS)
    assert ours <= FLOORS[package], (
        f'{package} imports {sorted(ours - FLOORS[package])} from above it'
    )


def test_colcon_graph_shows_the_dependency_edges():
    colcon = Path(sys.executable).parent / 'colcon'
    output = subprocess.run(
        [str(colcon), '--log-base', os.devnull, 'graph', '--dot', '--base-paths', str(SRC)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    edges = {
        tuple(part.strip().strip('"') for part in line.split('[')[0].split('->'))
        for line in output.splitlines()
        if '->' in line
    }
    assert edges == {(package, floor) for package, floors in FLOORS.items() for floor in floors}
