"""The controller interface and registry: anything that chooses actions for some agents of a batch.

A controller drives the agents of a mask [E, N]; it can drive any agent, the robot included. It
returns actions in the common action space (speed [m/s], heading change [rad]); the dynamics clip
them to each agent's limits. A controller that reads an observation names its kind in
``observation`` ("full", "full+memory" or "ga3c") and the simulation builds it for the masked agents;
scripted controllers read their plan and the world state directly (``observation = None``). A controller
that builds observations itself for one it wraps (the navigator, estimated sensing) says through
``reads_tracks`` whether they need the robot's tracks (`marl_evo.sensors.tracking`).

Implementations register themselves with `register_controller`, and importing the package
`marl_evo.controllers` imports the built-in ones: look controllers up through it (`make_controller`,
`controller_names`), so that every built-in one is registered.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from marl_evo.registry import Registry
from marl_evo.world.state import WorldState


class Controller:
    """Base class: ``act`` fills the actions [E, N, 2] of the agents in ``mask``."""

    name: ClassVar[str] = ""
    observation: ClassVar[str | None] = None
    version: ClassVar[int] = 1
    """Raised when what the controller does changes, so that stored results of the earlier one are not
    taken for its own (`marl_evo.policies.registry.behaviour_version`)."""

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        raise NotImplementedError

    @property
    def reads_tracks(self) -> bool:
        """Whether the observations this controller reads (or builds for one it wraps) need the robot's
        tracks kept by the simulation: an observation kind of `TRACKED_KINDS`. Wrappers override it."""
        return self.observation in TRACKED_KINDS

    def reset(self, state: WorldState, envs: np.ndarray) -> None:
        """Called after environments ``envs`` were loaded with new episodes (e.g. to clear memory)."""

    def load_episodes(self, state: WorldState, envs: np.ndarray, scenarios: Sequence[Any]) -> None:
        """Called instead of `reset` with the episodes as drawn (``scenarios[j]`` is in slot ``envs[j]``);
        only a privileged controller that plans on the whole episode (the oracle) needs them."""
        self.reset(state, envs)


TRACKED_KINDS = frozenset({"full+memory"})
"""Observation kinds that read the robot's tracks (`marl_evo.sensors.observation` says the same)."""

_CONTROLLERS: Registry[type[Controller]] = Registry("controller", set_name=True)


def register_controller(name: str) -> Callable[[type[Controller]], type[Controller]]:
    """Class decorator: register a controller class under ``name``."""
    return _CONTROLLERS.register(name)


def controller_class(name: str) -> type[Controller]:
    """The registered controller class ``name`` (a ValueError names the registered ones)."""
    return _CONTROLLERS.get(name)


def controller_names() -> tuple[str, ...]:
    return _CONTROLLERS.names()


def make_controller(name: str, **kwargs) -> Controller:
    """A registered controller by name, or a "module:Class" string."""
    if name in _CONTROLLERS:
        return _CONTROLLERS.get(name)(**kwargs)
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"controller {name!r} could not be imported: {exc}") from None
        return cls(**kwargs)
    raise ValueError(f"unknown controller {name!r}; expected one of {sorted(_CONTROLLERS.names())} or 'module:Class'")
