"""Parameter schemas: loading, one-line refusals, descriptors, frozen values, generated files."""

import dataclasses
from pathlib import Path
import pickle
import subprocess
import sys

from conftest import EXCITING_TRAJECTORY
from cyl_control.controller_node import CONTROLLER_NODE_PARAMETERS
from cyl_control.controllers import CONTROLLERS, make_controller
from cyl_control.graph import isolated_context
from cyl_msgs_util.node_support import ConfigurationError, declare_parameters, descriptor
from cyl_msgs_util.parameters import package_schema, ParameterError, schema_from_mapping
from cyl_sim.plant_node import PlantNode
from cyl_sim.scenario import load_scenario, resolve_config, SCENARIO_PARAMETERS
from cyl_sim.scenario_parameters import scenario_mapping, scenario_parameters
from cyl_sim.trajectory_node import TrajectoryNode
import pytest
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.parameter import Parameter
import yaml


ROOT = Path(__file__).resolve().parents[1]
SHIPPED = [
    ('cyl_sim', 'scenario'),
    ('cyl_sim', 'plant'),
    ('cyl_sim', 'trajectory'),
    ('cyl_control', 'controller_node'),
    ('cyl_msgs_util', 'recorder'),
    ('cyl_msgs_util', 'player'),
]
SHIPPED += [('cyl_control', name) for name in CONTROLLERS]


def schema(text: str):
    return schema_from_mapping(yaml.safe_load(text), 'test.yaml')


GAINS = schema("""
gains:
  kp: {type: double, default_value: 2, description: "gain [N/m]", validation: {gt_eq<>: [0.0]}}
  mode:
    type: string
    default_value: fast
    description: "how"
    read_only: true
    validation: {one_of<>: [[fast, slow]]}
  limits:
    torque: {type: double_array, default_value: [1.0, 2.0, 3.0], description: "limit [N]",
             validation: {fixed_size<>: [3], gt<>: [0.0]}}
  window: {type: int, default_value: 10, description: "points", validation: {bounds<>: [1, 100]}}
  lag.time: {type: double, description: "unset: derived [s]", validation: {lt_eq<>: [5.0]}}
""")


@pytest.mark.parametrize('package, name', SHIPPED)
def test_every_shipped_schema_loads_with_descriptions(package, name):
    loaded = package_schema(package, name)
    assert loaded.names and all(spec.description for spec in loaded)


def test_nested_maps_and_dotted_names_are_both_names():
    assert GAINS.names == ('kp', 'mode', 'limits.torque', 'window', 'lag.time')
    assert GAINS.defaults == {
        'kp': 2.0,
        'mode': 'fast',
        'limits.torque': (1.0, 2.0, 3.0),
        'window': 10,
    }
    assert isinstance(GAINS.defaults['kp'], float)  # a double's int default is converted


@pytest.mark.parametrize(
    'text, message',
    [
        ('a: {x: {type: float, description: d}}', 'test.yaml: x: type must be one of bool, int'),
        (
            'a: {x: {type: int, description: d, validation: {between<>: [1, 2]}}}',
            'x: unknown validator between<>',
        ),
        ('a: {x: {type: int, description: d, unit: s}}', 'x: unknown key unit'),
        ('a: {x: {type: int}}', 'x: a description is required'),
        (
            'a: {x: {type: int, description: d, default_value: 0, validation: {gt<>: [0]}}}',
            'x: default_value must be positive, got 0',
        ),
        (
            'a: {x: {type: int, description: d, validation: {gt<>: 0}}}',
            'the arguments of gt<> must be a list',
        ),
        ('a: {1x: {type: int, description: d}}', "'1x' is not a valid parameter name"),
        ('{a: {}, b: {}}', 'must hold one namespace mapping'),
    ],
)
def test_invalid_schemas_are_refused_naming_the_parameter(text, message):
    with pytest.raises(ParameterError, match=message.replace('(', r'\(')):
        schema(text)


@pytest.mark.parametrize(
    'name, value, message',
    [
        ('kp', -1.0, 'parameter kp must be >= 0.0, got -1.0'),
        ('kp', 'big', "parameter kp must be a number, got 'big'"),
        ('kp', True, 'parameter kp must be a number, got True'),
        ('kp', float('nan'), 'parameter kp must be finite, got nan'),
        ('mode', 'medium', "parameter mode must be one of fast, slow, got 'medium'"),
        (
            'limits.torque',
            [1.0, 2.0],
            'parameter limits.torque must be a list of 3 numbers, got [1.0',
        ),
        (
            'limits.torque',
            [1, 0, 2],
            'parameter limits.torque must be positive (every entry), got',
        ),
        ('window', 0, 'parameter window must be in [1, 100], got 0'),
        ('window', 2.5, 'parameter window must be a whole number, got 2.5'),
        ('lag.time', 6.0, 'parameter lag.time must be <= 5.0, got 6.0'),
    ],
)
def test_refusals_are_one_line_naming_the_parameter(name, value, message):
    with pytest.raises(ParameterError) as refused:
        GAINS.check({name: value})
    assert str(refused.value).startswith(message) and '\n' not in str(refused.value)


def test_unknown_names_are_refused_and_values_converted():
    with pytest.raises(ParameterError, match='unknown gains parameter kq; allowed: kp, mode, '):
        GAINS.check({'kq': 1.0})
    checked = GAINS.check({'kp': 3, 'limits.torque': [1, 2, 3]})
    assert checked == {'kp': 3.0, 'limits.torque': (1.0, 2.0, 3.0)}


def test_values_are_frozen_nested_and_pickle():
    values = GAINS.frozen(GAINS.defaults | {'lag.time': None})
    assert values.kp == 2.0 and values.limits.torque == (1.0, 2.0, 3.0) and values.lag.time is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        values.kp = 3.0
    with pytest.raises(ParameterError, match='parameter lag.time of gains has no value'):
        GAINS.frozen(GAINS.defaults)
    with pytest.raises(ParameterError, match='parameter kp must be >= 0.0'):
        GAINS.frozen(GAINS.defaults | {'kp': -1.0, 'lag.time': None})
    pid = make_controller('pid', load_scenario('paper'), kp=25.0).params
    assert pid.kp == 25.0 and pickle.loads(pickle.dumps(pid)) == pid
    keys = SCENARIO_PARAMETERS.subset(['nominal.m3', 'disturbances.viscous.enabled'])
    nested = keys.frozen({'nominal.m3': 1.0, 'disturbances.viscous.enabled': True})
    assert nested.disturbances.viscous.enabled and nested.nominal.m3 == 1.0


def test_descriptors_carry_description_choices_ranges_and_read_only():
    kp, mode, torque, window, lag = (descriptor(spec) for spec in GAINS)
    assert kp.description == 'gain [N/m]' and not kp.read_only and not kp.integer_range
    (kp_range,) = kp.floating_point_range
    assert (kp_range.from_value, kp_range.to_value) == (0.0, float('inf'))
    assert mode.description == 'how (one of: fast, slow)' and mode.read_only
    assert not torque.floating_point_range  # ROS ranges are scalar: the schema checks those
    assert (window.integer_range[0].from_value, window.integer_range[0].to_value) == (1, 100)
    (lag_range,) = lag.floating_point_range
    assert (lag_range.from_value, lag_range.to_value) == (float('-inf'), 5.0)
    assert isinstance(kp, ParameterDescriptor)


def test_declared_parameters_refuse_bad_values_at_start_and_at_run_time(ros_domain):
    with isolated_context(ros_domain) as context:
        brake = [Parameter('safe_action', value='brake')]
        with pytest.raises(ConfigurationError, match='parameter safe_action must be one of '):
            PlantNode(context=context, parameter_overrides=brake)
        plant = PlantNode(context=context)
        assert plant.settings.command_timeout == 0.1 and plant.settings.safe_action == 'hold'
        result = plant.set_parameters(brake)[0]
        assert not result.successful
        assert result.reason.startswith('parameter safe_action must be one of')
        assert plant.set_parameters([Parameter('safe_action', value='gravity')])[0].successful
        with pytest.raises(dataclasses.FrozenInstanceError):
            plant.settings.mode = 'free_running'
        node = rclpy_node(context)
        values = declare_parameters(node, GAINS, prefix='pid', defaults={'kp': 4.0})
        assert values == GAINS.defaults | {'kp': 4.0, 'lag.time': None}
        assert list(node.get_parameter('pid.limits.torque').value) == [1.0, 2.0, 3.0]
        negative = Parameter('pid.limits.torque', value=[1.0, -2.0, 3.0])
        refused = node.set_parameters([negative])[0]
        assert refused.reason.startswith('parameter pid.limits.torque must be positive (every')
        for each in (plant, node):
            each.destroy_node()


def rclpy_node(context):
    import rclpy

    return rclpy.create_node('schema_test', context=context)


@pytest.mark.parametrize(
    'trajectory',
    [
        EXCITING_TRAJECTORY,
        {'type': 'quintic', 'start': [0.0, 0.3, 0.2], 'goal': [1.0, 0.5, 0.4], 'duration': 1.5},
        {
            'type': 'sinusoid',
            'offset': [0.0, 0.4, 0.3],
            'amplitude': [0.2, 0.1, 0.1],
            'phase': 0.5,
        },
    ],
)
def test_a_scenario_travels_as_parameter_overrides(ros_domain, trajectory):
    scenario = load_scenario({'name': 'moved', 'duration': 2, 'trajectory': trajectory})
    flat = scenario_parameters(scenario.config)
    assert scenario_parameters(scenario_mapping(flat)) == flat
    with isolated_context(ros_domain) as context:
        node = TrajectoryNode(
            context=context, parameter_overrides=[Parameter(k, value=v) for k, v in flat.items()]
        )
        assert node.scenario.name == 'moved' and node.scenario.num_ticks == 2000
        for t in (0.0, 0.7, 1.9):
            assert [list(a) for a in node.scenario.trajectory.sample(t)] == [
                list(a) for a in scenario.trajectory.sample(t)
            ]
        node.destroy_node()


def test_choices_are_what_the_code_implements():
    from cyl_msgs_util.bag_writer import COMPRESSIONS
    from cyl_msgs_util.recorder_node import RECORDER_PARAMETERS

    assert CONTROLLER_NODE_PARAMETERS['controller'].choices == tuple(CONTROLLERS)
    assert set(RECORDER_PARAMETERS['compression'].choices) == set(COMPRESSIONS)


def test_paper_parameters_round_trip():
    paper = resolve_config('paper')
    assert scenario_mapping(scenario_parameters(paper)) == paper


def test_config_files_and_readme_tables_are_generated_from_the_schemas():
    result = subprocess.run(
        [sys.executable, str(ROOT / 'tools' / 'parameter_docs.py'), '--check'],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
