"""
Run ament_flake8 and ament_pep257 as a ROS 2 package's lint tests do, at 99 columns.

The checked code is the three packages, the tests, the set-up tools and the benchmarks, each linter
with ament's own default configuration.
"""
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
CHECKED = [ROOT / 'ros2_ws' / 'src', ROOT / 'tests', ROOT / 'tools', ROOT / 'bench']
BIN = Path(sys.executable).parent


def run(command):
    """Run a linter; return the completed process with its text output."""
    return subprocess.run([str(part) for part in command], capture_output=True, text=True,
                          timeout=300)


def test_ament_flake8():
    result = run([BIN / 'ament_flake8', *CHECKED])
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]


def test_ament_pep257():
    result = run([BIN / 'ament_pep257', *CHECKED])
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
