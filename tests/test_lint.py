"""
ament_flake8 and ament_pep257, as a ROS 2 package's lint tests run them, at ROS 2's 99 columns.

The checked code is the three packages, the tests, the set-up tools and the benchmarks. Both
linters run with ament's own configuration, except for the summary-line phrasing rules D205, D400,
D401 and D415 (the first line of a docstring a single imperative sentence ending in a period): many
docstrings here open with a noun phrase over two lines, and rephrasing them is work of its own.
"""

from pathlib import Path
import subprocess
import sys

from ament_flake8 import main as ament_flake8_main


ROOT = Path(__file__).resolve().parents[1]
CHECKED = [ROOT / 'ros2_ws' / 'src', ROOT / 'tests', ROOT / 'tools', ROOT / 'bench']
PHRASING_RULES = ['D205', 'D400', 'D401', 'D415']
BIN = Path(sys.executable).parent


def run(command):
    return subprocess.run(
        [str(part) for part in command], capture_output=True, text=True, timeout=300
    )


def test_ament_flake8(tmp_path):
    default = Path(ament_flake8_main.__file__).parent / 'configuration' / 'ament_flake8.ini'
    config = tmp_path / 'flake8.ini'
    config.write_text(
        default.read_text().replace(
            'extend-ignore = ', 'extend-ignore = ' + ','.join(PHRASING_RULES) + ','
        )
    )
    result = run([BIN / 'ament_flake8', '--config', config, *CHECKED])
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]


def test_ament_pep257():
    result = run([BIN / 'ament_pep257', '--add-ignore', *PHRASING_RULES, '--', *CHECKED])
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
