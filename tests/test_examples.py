"""
The files under examples/ are the ones the README's commands use, and they work as written there.

Each ``cyl run --offline`` command of the README runs as written; each parameters file gives the
node executables the values it states (their ``--help`` lists the values in effect).
"""

import json
from pathlib import Path
import re
import shlex
import subprocess

from conftest import VENV_BIN
from cyl_control.cli import main
import pytest
import yaml


ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()
COMMANDS = [
    line.split('#')[0].strip()
    for block in re.findall(r'```sh\n(.*?)```', README, re.S)
    for line in block.splitlines()
]


def test_every_example_is_used_by_the_readme_and_every_one_used_exists():
    shipped = sorted(str(p.relative_to(ROOT)) for p in (ROOT / 'examples').iterdir())
    assert sorted(set(re.findall(r'examples/[\w.]+', README))) == shipped


@pytest.mark.parametrize(
    'command', [c for c in COMMANDS if c.startswith('cyl run --offline') and 'examples/' in c]
)
def test_readme_offline_runs_of_example_scenarios_run_as_written(command, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    assert main(shlex.split(command)[1:]) == 0
    assert capsys.readouterr().out.splitlines()[0].startswith('run ')


@pytest.mark.parametrize('example', ['robust_sign.yaml', 'pid_gains.yaml'])
def test_example_parameters_are_the_nodes_values(example):
    parameters = yaml.safe_load((ROOT / 'examples' / example).read_text())
    parameters = parameters['/**']['ros__parameters']
    executable = 'robust_controller' if example == 'robust_sign.yaml' else 'controller_host'
    assert any(f'--params-file examples/{example}' in c for c in COMMANDS + [README])
    listed = subprocess.run(
        [str(VENV_BIN / 'ros2'), 'run', 'cyl_control', executable, '--help', '--ros-args',
         '--params-file', str(ROOT / 'examples' / example)],
        capture_output=True, text=True, timeout=120,
    ).stdout
    for name, value in parameters.items():
        assert f'\n  {name} = {value!r}\n' in listed, name


def test_the_foxglove_layout_plots_the_bridged_topics_and_its_script_s_output():
    layout = json.loads((ROOT / 'examples' / 'foxglove_layout.json').read_text())
    (script,) = layout['userNodes'].values()
    source = script['sourceCode']
    assert 'inputs = ["/joint_states", "/desired"]' in source
    output = re.search(r'output = "(\S+)"', source).group(1)
    fields = set(re.search(r'type Output = \{(.*?)\}', source).group(1).replace(';', ' ').split())
    paths = [p['value'] for plot in layout['configById'].values() for p in plot['paths']]
    for path in paths:
        topic, field = re.match(r'(/[\w/]+)\.(\w+)', path).groups()
        assert (topic, field) == ('/joint_commands', 'effort') or (
            topic == output and f'{field}:' in fields
        ), path
    assert sorted(re.findall(r'Plot!\w+', json.dumps(layout['layout']))) == sorted(
        layout['configById'])
