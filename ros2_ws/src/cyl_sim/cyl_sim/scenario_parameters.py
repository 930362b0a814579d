"""
The scenario as ROS parameters, for every node shell of the workbench.

The scenario is the ``scenario`` parameter (paper, nominal or a YAML file: the base) with every
scenario key (``duration``, ``nominal.m3``, ...) also declared, read-only, from the scenario's
parameter schema with the base's value as default: one parameter file configures every node alike,
and a runner hands a node a whole scenario as parameter overrides (``scenario_parameters``). The
trajectory keys declared are those of the ``trajectory.type`` in effect; a sum_of_sines scenario's
``terms`` are one array of ``TERM_FIELDS`` numbers per term.
"""

from __future__ import annotations

from cyl_msgs_util.node_support import ConfigurationError, declare_parameters

from .scenario import (
    build_scenario,
    checked_value,
    merge_config,
    resolve_config,
    SCENARIO_PARAMETERS,
    ScenarioError,
    TRAJECTORY_KEYS,
)


SOURCE = 'scenario'  #: the one parameter of the schema that is not a scenario key
TERM_FIELDS = 5  #: numbers per sum_of_sines term: amplitude (3), frequency, phase


def scenario_parameters(config: dict, prefix: str = '') -> dict:
    """
    Return the scenario keys of a resolved ``config`` as parameter values by dotted name.

    The values are of the schema's types: arrays as float lists, sum_of_sines terms as one flat
    array.
    """
    flat = {}
    for key, value in config.items():
        path = prefix + key
        if isinstance(value, dict):
            flat |= scenario_parameters(value, path + '.')
        elif path == 'trajectory.terms':
            flat[path] = [
                float(x)
                for term in value
                for x in (*term['amplitude'], term['frequency'], term.get('phase', 0.0))
            ]
        else:
            checked = checked_value(path, value)
            flat[path] = list(checked) if isinstance(checked, tuple) else checked
    return flat


def scenario_mapping(values: dict) -> dict:
    """
    Return the nested scenario mapping of parameter values by dotted name.

    Values that are None (unset) are left out.
    """
    nested: dict = {}
    for path, value in values.items():
        if value is None:
            continue
        if path == 'trajectory.terms':
            rows = [value[i:i + TERM_FIELDS] for i in range(0, len(value), TERM_FIELDS)]
            value = [
                {'amplitude': list(amplitude), 'frequency': frequency, 'phase': phase}
                for *amplitude, frequency, phase in rows
            ]
        *parents, leaf = path.split('.')
        node = nested
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = list(value) if isinstance(value, tuple) else value
    return nested


def declare_scenario(node):
    """
    Declare ``scenario`` and every scenario key on ``node``.

    Returns the Scenario they describe.
    """
    try:
        source = declare_parameters(node, SCENARIO_PARAMETERS.subset([SOURCE]))[SOURCE]
        base = resolve_config(source)
        defaults = scenario_parameters(base)
        kind = declare_parameters(
            node, SCENARIO_PARAMETERS.subset(['trajectory.type']), defaults=defaults
        )['trajectory.type']
        if kind != base['trajectory']['type']:  # the base has no values for this type's keys
            defaults = {
                key: value for key, value in defaults.items() if not key.startswith('trajectory.')
            }
        keys = [
            key
            for key in SCENARIO_PARAMETERS.names
            if key not in (SOURCE, 'trajectory.type')
            and (
                not key.startswith('trajectory.') or key.partition('.')[2] in TRAJECTORY_KEYS[kind]
            )
        ]
        values = declare_parameters(node, SCENARIO_PARAMETERS.subset(keys), defaults=defaults)
        overrides = scenario_mapping(values | {'trajectory.type': kind})
        return build_scenario(merge_config(base, overrides))
    except ScenarioError as error:
        raise ConfigurationError(str(error)) from None
