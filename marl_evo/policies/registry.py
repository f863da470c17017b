"""Policies by name: `load(spec)` gives a `RobotPolicy` that can drive the robot or any pedestrian.

A spec is one of:

* a registered scripted controller name (``"straight"``, ``"static"``, ``"linear"``, ...; see
  `marl_evo.controllers.controller_names`);
* ``"ga3c-cadrl:PREFIX"``: the published GA3C-CADRL network read from the TensorFlow checkpoint
  ``PREFIX`` (``PREFIX.index`` + ``PREFIX.data-00000-of-00001``), acting greedily (the most probable of
  its 11 actions, speed scaled by the agent's preferred speed), as published;
* a path to a policy or checkpoint file (``.pt``) written by this project's training
  (`marl_evo.training`), or to a run folder (its ``policy.pt``, else its newest ``model_*.pt``);
* ``"wp+SPEC"``: any of the above inside the hierarchical navigator
  (`marl_evo.planning.navigator.WaypointNavigator`): a global plan on the known map and the gap
  waypoint planner on the lidar scan give it a waypoint, which it sees as its goal (``wp+mpc``,
  ``wp+straight``, ``wp+ga3c-cadrl:PREFIX``, ``wp+policies/NAME.pt``, ``wp+RUN_DIR``);
  ``"wp+walls+SPEC"`` also shows a GA3C-CADRL network the nearest walls as standing agents (it sees
  no walls otherwise; other policies are unaffected); ``"wp+guard+SPEC"`` cuts any step of the wrapped
  policy that would run into a wall of the lidar scan (the navigator's wall guard), ``"wp+crowd+SPEC"``
  replaces an action predicted to run into another agent (the crowd guard); any of them may be given.

Every policy maps observations [M, D] (numpy, of the kind it names in ``observation``) to actions
[M, 2] = (speed [m/s], heading change [rad]), and ``as_controller()`` turns it into a `Controller`
for `CrowdSimulation`. A bad spec (unknown name, missing file, corrupt checkpoint, an observation that
does not fit the config) raises ValueError naming the spec and what is allowed, before any work.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from marl_evo.config import EnvConfig
from marl_evo.controllers import (
    Controller,
    PolicyController,
    controller_class,
    controller_names,
    make_controller,
)
from marl_evo.controllers.action_codes import decode_actions, decode_discrete, v_pref_from_observation
from marl_evo.oracle.navigator import OracleController
from marl_evo.planning.navigator import WaypointNavigator
from marl_evo.planning.predictive import PredictivePlanner
from marl_evo.policies.ga3c_cadrl import GA3CCADRL
from marl_evo.sensors.estimation import EstimatedSensing
from marl_evo.sensors.observation import FULL_KINDS, observation_size

__all__ = [
    "NAVIGATOR_PREFIX",
    "POLICY_FORMAT",
    "GA3CPolicy",
    "NavigatorPolicy",
    "OraclePolicy",
    "PredictivePolicy",
    "RobotPolicy",
    "ScriptedPolicy",
    "SensedPolicy",
    "TorchPolicy",
    "as_trained",
    "load",
    "spec_help",
    "spec_label",
    "split_navigator",
]

GA3C_PREFIX = "ga3c-cadrl:"
NAVIGATOR_PREFIX = "wp+"
WALLS_OPTION = "walls+"
"""After ``wp+``: the wrapped GA3C-CADRL network also sees the nearest walls as standing agents."""
GUARD_OPTION = "guard+"
"""After ``wp+``: the navigator's wall guard cuts any step that would run into a wall of the scan
(`marl_evo.planning.wall_guard`)."""
CROWD_OPTION = "crowd+"
"""After ``wp+``: the navigator's crowd guard replaces an action predicted to run into another agent
(`marl_evo.planning.crowd_guard`)."""
NAVIGATOR_OPTIONS = (GUARD_OPTION, CROWD_OPTION, WALLS_OPTION)
"""The navigator's options, in the order a canonical spec writes them."""
POLICY_FORMAT = "marl-evo-policy"
"""The ``format`` tag of the policy description stored in this project's checkpoints."""

_NEEDS_ARGUMENTS = frozenset({"policy"})


def spec_help() -> str:
    """What a policy spec may be (for error messages and command-line help)."""
    names = ", ".join(repr(n) for n in scripted_names())
    return (
        f"a scripted controller name ({names}), 'oracle' (drives the certified path of the solvability oracle; "
        "it knows the pedestrians' future), 'predictive' (plans on the crowd's predicted motion), 'ga3c-cadrl:PATH_PREFIX' (the published GA3C-CADRL "
        "TensorFlow checkpoint, e.g. ga3c-cadrl:shared/ga3c_cadrl/network_01900000), or the path of a run "
        "folder or .pt checkpoint written by `marl-evo train`; any of them prefixed with 'wp+' (e.g. wp+mpc) "
        "drives to waypoints of the hierarchical navigator (global plan + gap waypoint planner); 'wp+walls+' "
        "also shows GA3C-CADRL the nearest walls as standing agents; 'wp+guard+' cuts any step that would run "
        "into a wall of the lidar scan; 'wp+crowd+' replaces an action predicted to run into another agent"
    )


def scripted_names() -> list[str]:
    return sorted(n for n in controller_names() if n not in _NEEDS_ARGUMENTS)


class RobotPolicy:
    """Maps observations [M, D] of kind ``observation`` to actions [M, 2] (speed, heading change)."""

    spec: str = ""
    observation: str | None = None
    """"full", "ga3c", or None for a scripted controller that reads the world state directly."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def as_controller(self) -> Controller:
        """A controller that drives any agents of a `CrowdSimulation` with this policy."""
        return PolicyController(self, self.observation or "full")

    @property
    def controller_key(self) -> str:
        """The controller name to register this policy under in a simulation."""
        return f"policy:{self.spec}"

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.spec!r})"


class ScriptedPolicy(RobotPolicy):
    """A registered scripted controller (it reads its plan and the world state, not an observation)."""

    def __init__(self, name: str) -> None:
        self.spec = name
        self.name = name
        self.observation = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        raise TypeError(
            f"scripted policy {self.name!r} acts from the world state, not from observations: "
            "use as_controller() in a CrowdSimulation"
        )

    def as_controller(self) -> Controller:
        return make_controller(self.name)

    @property
    def controller_key(self) -> str:
        return self.name


ORACLE = "oracle"
"""The privileged oracle navigator (`marl_evo.oracle.navigator`): it drives the certified space-time path."""


class OraclePolicy(ScriptedPolicy):
    """The oracle navigator: it knows the pedestrians' future and drives the certified path of
    `marl_evo.oracle` (a reference row and a teacher, not a fair competitor)."""

    def __init__(self) -> None:
        super().__init__(ORACLE)

    def as_controller(self) -> Controller:
        return OracleController()


PREDICTIVE = "predictive"
"""The predictive planner (`marl_evo.planning.predictive`): the oracle's search on predicted motion."""


class PredictivePolicy(ScriptedPolicy):
    """The predictive planner: space-time planning on the crowd's predicted motion, every step."""

    def __init__(self) -> None:
        super().__init__(PREDICTIVE)

    def as_controller(self) -> Controller:
        return PredictivePlanner()


class GA3CPolicy(RobotPolicy):
    """The published GA3C-CADRL network, greedy: the most probable action, speed x preferred speed."""

    def __init__(self, spec: str, net: torch.nn.Module) -> None:
        self.spec = spec
        self.net = net.eval()
        self.observation = "ga3c"

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        with torch.inference_mode():
            index = self.net.act(x).numpy()
        return decode_discrete(index, np.asarray(obs)[:, 3])


class TorchPolicy(RobotPolicy):
    """An actor trained by this project (rsl-rl model), deterministic (its mean / most probable action).

    ``meta`` is the policy description stored with the weights: observation kind and size, action
    kind ("continuous": normalised (speed, turn) in [-1, 1]^2; "discrete": GA3C action index), the
    actor's class and arguments, the turn limit it was trained with.
    """

    def __init__(self, spec: str, actor: torch.nn.Module, meta: Mapping[str, Any]) -> None:
        self.spec = spec
        self.actor = actor.eval()
        self.meta = dict(meta)
        self.observation = str(meta["observation"])
        self.actions = str(meta["actions"])
        self.max_turn = float(meta["max_turn"])
        self.group = str(meta.get("group", "policy"))
        self._v_pref = lambda obs: v_pref_from_observation(obs, self.observation, int(meta.get("lidar_beams", 0)))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        # lazy: torch's training stack (tensordict, rsl_rl) takes seconds to import
        from tensordict import TensorDict

        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != int(self.meta["obs_dim"]):
            raise ValueError(f"policy {self.spec!r} expects observations [M, {self.meta['obs_dim']}], got {obs.shape}")
        x = torch.from_numpy(obs)
        with torch.inference_mode():
            raw = self.actor(TensorDict({self.group: x}, batch_size=[len(x)])).numpy()
        return decode_actions(raw, self.actions, self._v_pref(obs), self.max_turn)


class NavigatorPolicy(RobotPolicy):
    """A policy inside the hierarchical navigator: it drives to gap waypoints along a global plan.

    It acts from the world state (the navigator builds the wrapped policy's observation with the
    waypoint as the goal), so like a scripted policy it is used through ``as_controller()``. The sensors
    (lidar beams and range, neighbour slots) are the config's.
    """

    def __init__(
        self, spec: str, inner: RobotPolicy, config: EnvConfig | None = None, *, walls_as_neighbours: bool = False,
        wall_guard: bool = False, crowd_guard: bool = False,
    ) -> None:
        self.spec = spec
        self.inner = inner
        self.observation = None
        self.walls_as_neighbours = bool(walls_as_neighbours)
        self.wall_guard = bool(wall_guard)
        self.crowd_guard = bool(crowd_guard)
        config = config if config is not None else EnvConfig()
        self.sensors = {
            "lidar_beams": config.lidar_beams,
            "lidar_range": config.lidar_range,
            "max_neighbours": config.max_neighbours,
        }

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        raise TypeError(
            f"policy {self.spec!r} plans on the map and the scan, not from observations: "
            "use as_controller() in a CrowdSimulation"
        )

    def as_controller(self) -> Controller:
        return WaypointNavigator(
            self.inner.as_controller(), walls_as_neighbours=self.walls_as_neighbours, wall_guard=self.wall_guard,
            crowd_guard=self.crowd_guard, **self.sensors,
        )

    @property
    def controller_key(self) -> str:
        return self.spec


# ---------------------------------------------------------------------------------------------- load
def split_navigator(spec: str) -> tuple[str, str]:
    """(the navigator prefix of a spec with its options as given, e.g. ``"wp+"``, ``"wp+walls+"``,
    ``"wp+guard+"``, or ``""``; the wrapped spec)."""
    spec = spec.strip()
    if not spec.startswith(NAVIGATOR_PREFIX):
        return "", spec
    options, inner = _navigator_options(spec[len(NAVIGATOR_PREFIX) :])
    return NAVIGATOR_PREFIX + "".join(options), inner


def _navigator_options(rest: str) -> tuple[list[str], str]:
    """(the navigator options at the start of ``rest``, in the order given; the spec after them)."""
    options: list[str] = []
    rest = rest.strip()
    while True:
        option = next((o for o in NAVIGATOR_OPTIONS if rest.startswith(o) and o not in options), None)
        if option is None:
            return options, rest
        options.append(option)
        rest = rest[len(option) :].strip()


def behaviour_version(spec: str) -> int:
    """The version of the planner a scripted spec names (`Controller.version`; the navigator's prefix
    aside), 1 for every other spec: part of the fingerprint of stored results, whose files (checkpoints)
    are hashed instead."""
    name = split_navigator(spec)[1]
    if name == PREDICTIVE:
        return PredictivePlanner.version
    if name in scripted_names():
        return controller_class(name).version
    return 1


def spec_label(spec: str, *, checkpoint: bool = False) -> str:
    """A short name for a policy spec in tables and legends. The navigator's prefix is kept (a wrapped
    policy's row differs from the policy's own); a checkpoint goes by its file's stem (a run's
    ``policy.pt`` by its run folder), a run folder by its name, the published GA3C-CADRL as
    "GA3C-CADRL" (``checkpoint``: with its checkpoint's name)."""
    prefix, inner = split_navigator(spec)
    if inner.startswith(GA3C_PREFIX):
        name = Path(inner[len(GA3C_PREFIX):]).name
        return prefix + (f"GA3C-CADRL ({name})" if checkpoint else "GA3C-CADRL")
    if "/" in inner or inner.endswith(".pt"):
        p = Path(inner)
        if p.suffix == ".pt":
            return prefix + (p.parent.name if p.stem == "policy" and p.parent.name else p.stem)
        return prefix + p.name
    return prefix + inner


class SensedPolicy(RobotPolicy):
    """A policy that sees other agents through `marl_evo.sensors.estimation.EstimatedSensing` (the
    config's ``sensing_noise`` and ``velocity_estimate``); everything else is the wrapped policy's."""

    def __init__(self, inner: RobotPolicy, config: EnvConfig) -> None:
        self.inner = inner
        self.spec = inner.spec
        self.observation = inner.observation
        self.sigma = config.sensing_noise
        self.velocity = config.velocity_estimate
        self.sensors = {
            "lidar_beams": config.lidar_beams,
            "lidar_range": config.lidar_range,
            "max_neighbours": config.max_neighbours,
        }

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.inner(obs)

    def as_controller(self) -> Controller:
        return EstimatedSensing(self.inner.as_controller(), self.sigma, self.velocity, **self.sensors)

    @property
    def controller_key(self) -> str:
        return f"sensed({self.sigma:g},{self.velocity}):{self.inner.controller_key}"


def load(spec: str, config: EnvConfig | None = None) -> RobotPolicy:
    """The policy named by ``spec`` (see the module docstring). With ``config``, also check that the
    policy's observation fits that config's sensors; a config with estimated sensing (``sensing_noise``
    > 0 or ``velocity_estimate`` not "exact") wraps the policy in `SensedPolicy`."""
    policy = _load(spec, config)
    if config is not None and (config.sensing_noise > 0.0 or config.velocity_estimate != "exact"):
        return SensedPolicy(policy, config)
    return policy


def _load(spec: str, config: EnvConfig | None = None, *, in_navigator: bool = False) -> RobotPolicy:
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"policy spec {spec!r}: expected {spec_help()}")
    spec = spec.strip()
    if spec.startswith(NAVIGATOR_PREFIX):
        options, inner = _navigator_options(spec[len(NAVIGATOR_PREFIX) :])
        if not inner or inner.startswith((NAVIGATOR_PREFIX, *NAVIGATOR_OPTIONS)):
            raise ValueError(
                f"policy spec {spec!r}: 'wp+' (with the options {', '.join(repr(o) for o in NAVIGATOR_OPTIONS)}, each at "
                f"most once) wraps one policy, e.g. wp+mpc; expected it followed by {spec_help()}"
            )
        canonical = NAVIGATOR_PREFIX + "".join(o for o in NAVIGATOR_OPTIONS if o in options) + inner
        return NavigatorPolicy(canonical, _load(inner, config, in_navigator=True), config,
                               walls_as_neighbours=WALLS_OPTION in options, wall_guard=GUARD_OPTION in options,
                               crowd_guard=CROWD_OPTION in options)
    if spec.startswith(GA3C_PREFIX):
        return _load_ga3c(spec)
    if spec == ORACLE:
        return OraclePolicy()
    if spec == PREDICTIVE:
        return PredictivePolicy()
    if spec in scripted_names():
        return ScriptedPolicy(spec)
    if spec in _NEEDS_ARGUMENTS:
        raise ValueError(f"policy spec {spec!r} is a controller that needs a callable; expected {spec_help()}")
    path = Path(spec).expanduser()
    if path.exists() or _looks_like_path(spec):
        policy = _load_torch(spec, path)
        if config is not None:
            _check_fits(policy, config)
        if policy.meta.get("goal") == "waypoint" and not in_navigator:
            warnings.warn(
                f"policy {spec!r} was trained with the navigator's waypoint as its goal; on its own it sees the "
                f"episode's goal instead (use wp+{spec} to drive it as it was trained)", stacklevel=3)
        return policy
    raise ValueError(f"unknown policy spec {spec!r}: expected {spec_help()}")


def as_trained(path: str | Path) -> str:
    """The spec that drives the policy file (or run folder) ``path`` as it was trained: ``wp+PATH`` for a
    policy whose goal was the navigator's waypoint, else ``PATH``."""
    file = resolve_checkpoint(Path(path))
    meta, _ = read_policy_file(file, str(path))
    return f"{NAVIGATOR_PREFIX}{path}" if meta.get("goal") == "waypoint" else str(path)


def _looks_like_path(spec: str) -> bool:
    return "/" in spec or "\\" in spec or spec.endswith(".pt") or spec.startswith(".")


def _load_ga3c(spec: str) -> GA3CPolicy:
    prefix = spec[len(GA3C_PREFIX) :]
    if not prefix:
        raise ValueError(f"policy spec {spec!r}: 'ga3c-cadrl:' needs a checkpoint prefix, e.g. ga3c-cadrl:DIR/network_01900000")
    prefix = str(Path(prefix).expanduser())
    missing = [p for p in (prefix + ".index", prefix + ".data-00000-of-00001") if not Path(p).is_file()]
    if missing:
        raise ValueError(
            f"policy spec {spec!r}: checkpoint file(s) not found: {missing}; expected a TensorFlow checkpoint "
            "prefix whose .index and .data-00000-of-00001 files exist"
        )
    try:
        net = GA3CCADRL.from_tf_checkpoint(prefix)
    except ValueError as exc:
        raise ValueError(f"policy spec {spec!r}: not a readable GA3C-CADRL checkpoint: {exc}") from None
    return GA3CPolicy(spec, net)


def resolve_checkpoint(path: Path) -> Path:
    """The file a run folder stands for (its policy.pt, else its newest model_*.pt), or the file itself."""
    if path.is_dir():
        if (path / "policy.pt").is_file():
            return path / "policy.pt"
        models = sorted(path.glob("model_*.pt"), key=_iteration_of)
        if not models:
            raise ValueError(f"run folder {str(path)!r} holds no policy.pt and no model_*.pt checkpoint")
        return models[-1]
    return path


def _iteration_of(path: Path) -> int:
    m = re.fullmatch(r"model_(\d+)\.pt", path.name)
    return int(m.group(1)) if m else -1


def read_policy_file(path: Path, spec: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(meta, actor state dict) from a policy file or a training checkpoint."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt, truncated, not a torch file at all, or holding code objects
        raise ValueError(f"policy spec {spec!r}: {str(path)!r} is not a marl-evo checkpoint (it cannot be read as "
                         f"tensors and plain data: {_first_line(exc)}); it was not loaded") from None
    if not isinstance(data, dict):
        raise ValueError(f"policy spec {spec!r}: {str(path)!r} does not hold a marl-evo policy")
    meta = data.get("policy")
    if meta is None and isinstance(data.get("infos"), dict):
        meta = data["infos"].get("policy")
    state = data.get("actor_state_dict")
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT or not isinstance(state, dict):
        raise ValueError(
            f"policy spec {spec!r}: {str(path)!r} is a torch file but not a marl-evo policy (no policy "
            "description or actor weights); expected a policy.pt or model_*.pt written by `marl-evo train`"
        )
    return meta, state


def _first_line(exc: Exception) -> str:
    """The gist of a torch loading error: its last non-empty line, without torch's advice on
    ``weights_only`` (loading an untrusted file with code is exactly what must not be done)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    gist = [line for line in lines if "weights_only" not in line and "file an issue" not in line
            and "documentation of torch.load" not in line]
    text = gist[-1] if gist else type(exc).__name__
    return text.split(". ")[0].rstrip(".")[:200]


def _load_torch(spec: str, path: Path) -> TorchPolicy:
    if not path.exists():
        raise ValueError(f"policy spec {spec!r}: no such file or folder; expected {spec_help()}")
    file = resolve_checkpoint(path)
    meta, state = read_policy_file(file, spec)
    try:
        actor = build_actor(meta)
        actor.load_state_dict(state)
    except Exception as exc:
        raise ValueError(f"policy spec {spec!r}: the weights in {str(file)!r} do not fit their model: {exc}") from None
    return TorchPolicy(spec, actor, meta)


def build_actor(meta: Mapping[str, Any]) -> torch.nn.Module:
    """An untrained actor of the class and arguments ``meta`` describes (weights loaded by the caller)."""
    # lazy: torch's training stack (rsl_rl, tensordict) takes seconds to import
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    group = str(meta.get("group", "policy"))
    obs = TensorDict({group: torch.zeros(1, int(meta["obs_dim"]))}, batch_size=[1])
    cfg = dict(meta["actor"])
    cfg.pop("checkpoint", None)  # the weights come from the state dict
    cls, kwargs = resolve_class(cfg)
    return cls(obs, {"actor": [group]}, "actor", int(meta["num_actions"]), **kwargs)


def _check_fits(policy: RobotPolicy, config: EnvConfig) -> None:
    if not isinstance(policy, TorchPolicy):
        return
    need = observation_size(policy.observation, config.lidar_beams, config.max_neighbours)
    if need != int(policy.meta["obs_dim"]):
        detail = ""
        if policy.observation in FULL_KINDS:
            detail = (
                f" (trained with lidar_beams = {policy.meta.get('lidar_beams')}, max_neighbours = "
                f"{policy.meta.get('max_neighbours')}; the config has {config.lidar_beams} and {config.max_neighbours})"
            )
        raise ValueError(
            f"policy spec {policy.spec!r} reads '{policy.observation}' observations of size {policy.meta['obs_dim']}, "
            f"but this config gives {need}{detail}"
        )
