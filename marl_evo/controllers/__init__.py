"""Controllers: what chooses each agent's actions (scripted walkers, policies, baselines).

Importing this package registers the built-in controllers (their modules register themselves with
`register_controller`), so `make_controller` and `controller_names` see them all.
"""

from marl_evo.controllers import classical, policy, scripted  # noqa: F401  (registration side effects)
from marl_evo.controllers.base import (
    Controller,
    controller_class,
    controller_names,
    make_controller,
    register_controller,
)
from marl_evo.controllers.policy import PolicyController
from marl_evo.controllers.scripted import Circle, Linear, RandomWalk, Static, StraightToGoal

__all__ = [
    "Circle",
    "Controller",
    "Linear",
    "PolicyController",
    "RandomWalk",
    "Static",
    "StraightToGoal",
    "controller_class",
    "controller_names",
    "make_controller",
    "register_controller",
]
