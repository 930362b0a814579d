"""The scenario as ROS parameters, for every node shell of the workbench.

The scenario is the ``scenario`` parameter (paper, nominal or a YAML file) with every scenario key
(``duration``, ``nominal.m3``, ...) also declared, read-only, so one parameter file configures every node alike.
"""
from __future__ import annotations

from cyl_msgs_util.node_support import ConfigurationError, declare

from .scenario import SCENARIO_KEY_DOCS, ScenarioError, build_scenario, flatten, resolve_config, unflatten


def declare_scenario(node):
    """Declare ``scenario`` and every scenario key on ``node``; return the Scenario they describe."""
    source = declare(node, 'scenario', 'paper', 'scenario: paper, nominal or a YAML file merged over paper',
                     read_only=True)
    try:
        base = resolve_config(source)
        values = {key: declare(node, key, value, SCENARIO_KEY_DOCS[key], read_only=True)
                  for key, value in flatten(base).items()}
        return build_scenario(resolve_config(source, unflatten(values)))
    except ScenarioError as error:
        raise ConfigurationError(str(error)) from None
