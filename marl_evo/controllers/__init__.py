"""Controllers: what chooses each agent's actions (scripted walkers, policies, baselines)."""

from marl_evo.controllers.base import (
    Controller,
    controller_names,
    make_controller,
    register_controller,
    velocity_to_action,
    wrap_angle,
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
    "controller_names",
    "make_controller",
    "register_controller",
    "velocity_to_action",
    "wrap_angle",
]
