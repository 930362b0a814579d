"""
Fuzz the entry points with corrupt input: one line and exit 2 (1 for a failed run), no traceback.

Hypothesis mutates real input (a bag recorded through the graph, the paper scenario file, the
generated parameter file): bits flipped, bytes overwritten, files cut short. The mutants go to the
entry points in process: ``cyl analyze``, ``cyl replay``, ``cyl run --offline`` and a node
executable's ``--help`` (which declares every parameter of the file). Each test is bounded by
``max_examples``.
"""

import json
from pathlib import Path
import shutil
import tempfile
import warnings

from cyl_control.cli import main
from cyl_control.experiments import PAPER_SERIES
from cyl_control.pipeline import run_spec_recorded
from cyl_msgs_util.bag_reader import TruncatedBagWarning
from cyl_msgs_util.node_support import run_node
from cyl_sim.plant_node import PlantNode
from hypothesis import given, HealthCheck, settings, strategies as st
import pytest


SRC = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
SCENARIO_FILE = SRC / 'cyl_sim' / 'cyl_sim' / 'scenarios' / 'paper.yaml'
PARAMETER_FILE = SRC / 'cyl_sim' / 'config' / 'paper.yaml'
MCAP = 'robust_0.mcap'


def bounded(examples: int):
    """Hypothesis settings of ``examples`` cases; the fixtures' files are copied, never changed."""
    return settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
    )


@pytest.fixture
def recorded_bag(ros_domain, tmp_path):
    """Return the bag directory of a 0.3 s robust run recorded through the graph."""
    spec = next(spec for spec in PAPER_SERIES if spec.name == 'robust')
    bag = tmp_path / 'robust'
    run_spec_recorded(spec, bag, {'duration': 0.3})
    return bag


def flip(data: bytes, position: int, bit: int) -> bytes:
    """Return ``data`` with bit ``bit`` of byte ``position % len(data)`` flipped."""
    changed = bytearray(data)
    changed[position % len(changed)] ^= 1 << bit
    return bytes(changed)


@st.composite
def mutants(draw, data: bytes) -> bytes:
    """Return ``data`` with one to three bits flipped or bytes overwritten, or cut short."""
    if draw(st.booleans()):
        return data[: draw(st.integers(0, len(data) - 1))]
    changed = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        position = draw(st.integers(0, len(changed) - 1))
        changed[position] = draw(st.integers(0, 255))
    return bytes(changed)


def copy_with(bag: Path, scratch: Path, name: str, content: bytes) -> Path:
    """Copy ``bag`` into ``scratch`` with its file ``name`` replaced by ``content``."""
    copy = Path(shutil.copytree(bag, scratch / bag.name))
    (copy / name).write_bytes(content)
    return copy


def cli(argv, capfd):
    """
    Run ``cyl argv`` in process; return (exit status, stderr, warnings raised).

    Nothing may escape ``main`` but its exit status: no exception, no traceback.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        status = main([str(arg) for arg in argv])
    err = capfd.readouterr().err
    assert 'Traceback' not in err
    assert status in (0, 1, 2), err
    if status:
        assert err.strip().splitlines()[-1].startswith('cyl: '), err
    return status, err, [warning.category for warning in caught]


def test_every_bit_flipped_in_a_recorded_bag_is_refused_in_one_line(recorded_bag, capfd):
    data = (recorded_bag / MCAP).read_bytes()

    @bounded(120)
    @given(position=st.integers(0, len(data) - 1), bit=st.integers(0, 7))
    def check(position, bit):
        with tempfile.TemporaryDirectory() as scratch:
            bag = copy_with(recorded_bag, Path(scratch), MCAP, flip(data, position, bit))
            status, err, _ = cli(['analyze', bag, '--out', Path(scratch) / 'out'], capfd)
            assert status == 2
            assert err.startswith(f'cyl: error: {bag / MCAP}: corrupt MCAP file: ')
            assert err.count('\n') == 1

    check()


def test_a_cut_bag_is_read_up_to_its_cut_with_a_warning_never_called_corrupt(recorded_bag, capfd):
    data = (recorded_bag / MCAP).read_bytes()

    @bounded(15)  # each analysed cut draws its three plots (0.7 s)
    @given(cut=st.integers(0, len(data) - 1))
    def check(cut):
        with tempfile.TemporaryDirectory() as scratch:
            bag = copy_with(recorded_bag, Path(scratch), MCAP, data[:cut])
            status, err, raised = cli(['analyze', bag, '--out', Path(scratch) / 'out'], capfd)
            assert TruncatedBagWarning in raised
            assert status == 0 or (status == 2 and 'no tick has a state' in err), err

    check()


def test_a_mutated_metadata_yaml_is_read_or_refused_in_one_line_naming_it(recorded_bag, capfd):
    text = (recorded_bag / 'metadata.yaml').read_bytes()
    other = st.sampled_from([b'foo: 1\n', b'- 1\n', b'', b'\xff\xfe', b'a: *b\n',
                             b'rosbag2_bagfile_information: {relative_file_paths: 3}\n'])

    @bounded(60)
    @given(content=mutants(text) | other)
    def check(content):
        with tempfile.TemporaryDirectory() as scratch:
            bag = copy_with(recorded_bag, Path(scratch), 'metadata.yaml', content)
            out = Path(scratch) / 'out'
            status, err, _ = cli(['analyze', bag, '--out', out], capfd)
            assert status in (0, 2)
            if status:
                assert f'{bag / "metadata.yaml"}: ' in err and err.count('\n') == 1, err
            else:
                assert json.loads((out / 'metrics.json').read_text())['runs'][0]['iae'] > 0

    check()


def test_replay_refuses_a_corrupt_bag_before_publishing(recorded_bag, capfd):
    data = (recorded_bag / MCAP).read_bytes()

    @bounded(8)
    @given(position=st.integers(0, len(data) - 1), bit=st.integers(0, 7))
    def check(position, bit):
        with tempfile.TemporaryDirectory() as scratch:
            bag = copy_with(recorded_bag, Path(scratch), MCAP, flip(data, position, bit))
            status, err, _ = cli(['replay', bag, '--rate', '1000'], capfd)
            assert status == 2 and 'corrupt MCAP file' in err and 'replayed' not in err

    check()


def test_replay_of_a_cut_bag_or_mutated_metadata_ends_in_status_0_or_one_line(
        recorded_bag, capfd):
    mcap, text = ((recorded_bag / name).read_bytes() for name in (MCAP, 'metadata.yaml'))

    @bounded(6)
    @given(name=st.sampled_from([MCAP, 'metadata.yaml']), cut=st.floats(0, 1), data=st.data())
    def check(name, cut, data):
        cut_mcap = mcap[: int(cut * len(mcap))]
        content = data.draw(mutants(text)) if name == 'metadata.yaml' else cut_mcap
        with tempfile.TemporaryDirectory() as scratch:
            bag = copy_with(recorded_bag, Path(scratch), name, content)
            status, _, _ = cli(['replay', bag, '--rate', '1000'], capfd)
            assert status in (0, 2)

    check()


@bounded(60)
@given(content=mutants(SCENARIO_FILE.read_bytes()))
def test_a_mutated_scenario_file_runs_or_ends_in_one_line(content, tmp_path, capfd):
    with tempfile.NamedTemporaryFile(dir=tmp_path, suffix='.yaml') as scenario:
        scenario.write(content)
        scenario.flush()
        cli(['run', '--offline', '--controller', 'pid', '--scenario', scenario.name,
             '--duration', '0.02'], capfd)


@bounded(40)
@given(content=mutants(PARAMETER_FILE.read_bytes()))
def test_a_mutated_parameter_file_is_declared_or_refused_in_one_line(content, tmp_path, capfd):
    with tempfile.NamedTemporaryFile(dir=tmp_path, suffix='.yaml') as parameters:
        parameters.write(content)
        parameters.flush()
        status = run_node(PlantNode, ['--help', '--ros-args', '--params-file', parameters.name])
    err = capfd.readouterr().err
    assert 'Traceback' not in err
    assert status in (0, 2)
    if status:
        assert err.strip().splitlines()[-1].startswith('PlantNode: error: '), err
