"""The controllers, by name: ``make_controller('robust', scenario, mode='sign')``."""

from .adaptive_optimal import AdaptiveOptimalController
from .base import Controller, controller_schema
from .computed_torque import ComputedTorqueController
from .fopid import FopidController
from .pid import PidController
from .robust import RobustController


CONTROLLERS = {
    cls.name: cls
    for cls in (
        RobustController,
        PidController,
        FopidController,
        AdaptiveOptimalController,
        ComputedTorqueController,
    )
}


def controller_class(name: str) -> type:
    """Return the controller class registered as ``name``."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(
            f'unknown controller {name!r}; allowed: {", ".join(CONTROLLERS)}'
        ) from None


def make_controller(name: str, scenario, **overrides) -> Controller:
    """
    Build a controller ``name`` for ``scenario``.

    ``overrides`` set some of its declared parameters.
    """
    return controller_class(name).from_scenario(scenario, **overrides)


__all__ = ['CONTROLLERS', 'Controller', 'controller_class', 'controller_schema', 'make_controller']
