"""Environment configuration: the paper's seven design variables, the fixed parameters, and ranges.

`EnvConfig` describes one environment distribution (a map family and its variables, the pedestrian
generator, the robot, the sensors and the PerfScore). `VariableRanges` holds, for each design
variable, its values from the easiest to the hardest end (the paper's training ranges ship as
``marl_evo/data/paper_training.toml``); the curriculum and the sensitivity evaluation draw configs
from it. Both load from and save to TOML; unknown keys, wrong types, NaN and out-of-range values
raise a `ValueError` that names the field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w

from marl_evo.fields import check_int, check_number

DESIGN_VARIABLES: tuple[str, ...] = (
    "room_number",
    "room_size",
    "corridor_width",
    "convexity",
    "pedestrian_number",
    "pedestrian_speed",
    "pedestrian_policy",
)
"""The paper's seven design variables, in the paper's order."""

INTEGER_VARIABLES = frozenset({"room_number", "pedestrian_number"})
INITIAL_HEADINGS = ("random", "goal")
VELOCITY_ESTIMATES = ("exact", "difference", "kalman")
"""How a policy sees other agents' velocities (`marl_evo.sensors.estimation`)."""
MAP_FAMILIES = ("rooms", "empty", "open", "forest", "campus", "irregular")
"""The map families a config may name (built in `marl_evo.maps.families`; the map registry accepts
only these names, so the two lists stay equal)."""


@dataclass(frozen=True)
class _Bound:
    """What a numeric field allows: a closed or half-open interval, optionally integral."""

    low: float
    high: float
    integer: bool = False
    low_open: bool = False
    allow_inf: bool = False


def _check_number(owner: str, name: str, value: Any, bound: _Bound) -> float | int:
    """The field checks of `marl_evo.fields`, by the field's bound."""
    if bound.integer:
        return check_int(owner, name, value, int(bound.low), int(bound.high), whole_floats=True)
    return check_number(owner, name, value, bound.low, bound.high, low_open=bound.low_open, allow_inf=bound.allow_inf)


def _check_convexity(owner: str, value: Any) -> float:
    allowed = "a whole number >= 1 (the paper uses 1, 2, 3, 4 and 100) or inf"
    where = f"{owner}.convexity"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ValueError(f"{where} = {value!r}: expected {allowed}")
    if math.isinf(value) and value > 0:
        return math.inf
    if value < 1 or not float(value).is_integer():
        raise ValueError(f"{where} = {value!r}: expected {allowed}")
    return float(value)


@dataclass(frozen=True)
class PerfScoreConfig:
    """The PerfScore terms (paper, "Performance Score Formulation") and an optional training shaping.

    Per step: ``goal`` once when the goal is reached; ``-wall_penalty`` while the clearance to static
    obstacles is negative; ``-(1 - exp(c_d - pedestrian_distance))`` while the clearance to the
    nearest pedestrian c_d is at most ``pedestrian_distance``. Two separate shaping terms are for
    training from scratch (0 = PerfScore only): ``progress_weight`` times the metres gained towards the
    goal, ``-collision_penalty`` on every step the agent overlaps another agent (c_d < 0), and
    ``-collision_event_penalty`` once per collision event (the step an agent enters a wall contact or an
    overlap). With ``end_on_collision`` an agent's first event ends its episode, so the event penalty is
    a terminal collision penalty: what a collision costs at test time, where an episode with one is a
    failure, whatever happens after it.
    """

    goal: float = 1.0
    wall_penalty: float = 0.25
    pedestrian_distance: float = 0.3
    progress_weight: float = 0.0
    collision_penalty: float = 0.0
    collision_event_penalty: float = 0.0

    _BOUNDS = {
        "goal": _Bound(0.0, 100.0),
        "wall_penalty": _Bound(0.0, 100.0),
        "pedestrian_distance": _Bound(0.0, 10.0),
        "progress_weight": _Bound(0.0, 100.0),
        "collision_penalty": _Bound(0.0, 100.0),
        "collision_event_penalty": _Bound(0.0, 100.0),
    }

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _check_number("reward", f.name, getattr(self, f.name), self._BOUNDS[f.name]))

    def __repr__(self) -> str:
        """The dataclass's repr without the fields added later while they hold their default
        (`LATER_FIELDS`), so that fingerprints of stored results taken from reprs still match."""
        later = {name for table, name in LATER_FIELDS if table == "reward"}
        parts = [f"{f.name}={getattr(self, f.name)!r}" for f in fields(self)
                 if not (f.name in later and getattr(self, f.name) == f.default)]
        return f"{type(self).__name__}({', '.join(parts)})"


LATER_FIELDS: tuple[tuple[str, str], ...] = (("reward", "collision_event_penalty"),)
"""(table, field) of the fields `EnvConfig.to_dict` leaves out at their default ("" = top level)."""

_ENV_BOUNDS: dict[str, _Bound] = {
    "room_number": _Bound(0, 16, integer=True),
    "room_size": _Bound(0.0, 1.0),
    "corridor_width": _Bound(0.0, 1.0),
    "pedestrian_number": _Bound(0, 64, integer=True),
    "pedestrian_speed": _Bound(0.0, 5.0),
    "pedestrian_policy": _Bound(0.0, 1.0),
    "arena_size": _Bound(4.0, 200.0),
    "dt": _Bound(0.0, 1.0, low_open=True),
    "time_limit": _Bound(0.0, 3600.0, low_open=True),
    "robot_radius": _Bound(0.05, 2.0),
    "robot_speed": _Bound(0.0, 5.0, low_open=True),
    "robot_max_turn": _Bound(0.0, math.pi, low_open=True),
    "goal_tolerance": _Bound(0.0, 5.0, low_open=True),
    "goal_distance_min": _Bound(0.0, 500.0),
    "goal_distance_max": _Bound(0.0, 500.0, low_open=True, allow_inf=True),
    "lidar_beams": _Bound(1, 4096, integer=True),
    "lidar_range": _Bound(0.0, 100.0, low_open=True),
    "max_neighbours": _Bound(0, 64, integer=True),
    "pedestrian_radius_min": _Bound(0.05, 2.0),
    "pedestrian_radius_max": _Bound(0.05, 2.0),
    "pedestrian_speed_spread": _Bound(0.0, 1.0),
    "random_walk_period": _Bound(0.0, 60.0, low_open=True),
    "random_walk_range": _Bound(0.0, 50.0, low_open=True),
    "start_clearance": _Bound(0.0, 5.0),
    "sensing_noise": _Bound(0.0, 10.0),
    "hidden_pedestrians": _Bound(0, 64, integer=True),
}


@dataclass(frozen=True)
class EnvConfig:
    """One environment distribution: map, pedestrians, robot, sensors and PerfScore.

    The first seven fields are the paper's design variables; the rest are the fixed parameters of
    DESIGN.md (metres, seconds, radians). Every value is validated on construction.
    """

    # --- the paper's design variables ---
    room_number: int = 2
    """Rooms connected by corridors; 0 = one open arena."""
    room_size: float = 0.75
    """0..1, scales the mean and the maximum room side."""
    corridor_width: float = 0.75
    """0..1, scales every corridor's width; 0 still fits the robot with margin."""
    convexity: float = 2.0
    """How corridors bend: a whole number >= 1 (zig-zag legs grow with it) or inf (straight or one turn)."""
    pedestrian_number: int = 14
    pedestrian_speed: float = 1.5
    """Mean pedestrian speed [m/s]."""
    pedestrian_policy: float = 0.4
    """Fraction of hard pedestrians (circle and random walkers); the rest walk linearly."""

    # --- fixed parameters ---
    map_family: str = "rooms"
    """Registered map family: rooms, empty, open (no walls), forest, campus, irregular."""
    arena_size: float = 28.0
    """Side of the open arena [m]; rooms are laid out on a square of this side per four rooms (room
    sides grow with it: 4.4-7.5 m at room_size 0.5 and 5.8-10 m at room_size 1 for 28 m)."""
    dt: float = 0.2
    time_limit: float = 30.0
    robot_radius: float = 0.5
    robot_speed: float = 1.0
    """Preferred (maximum) robot speed [m/s]."""
    robot_max_turn: float = math.pi / 6
    """Largest heading change per step [rad]."""
    goal_tolerance: float = 0.3
    goal_distance_min: float = 4.0
    goal_distance_max: float = 10.0
    lidar_beams: int = 360
    lidar_range: float = 6.0
    max_neighbours: int = 10
    """Neighbour slots in the observation (nearest first, masked)."""
    pedestrian_radius_min: float = 0.2
    pedestrian_radius_max: float = 0.5
    pedestrian_speed_spread: float = 0.5
    """Circle and random walkers draw speeds uniformly in mean * [1 - spread, 1 + spread]."""
    random_walk_period: float = 2.0
    """Seconds between a random walker's new waypoint and speed."""
    random_walk_range: float = 3.0
    """Largest distance [m] to a random walker's next waypoint."""
    start_clearance: float = 0.2
    """Smallest gap [m] between any two agents' start discs, and between any two goal-driven agents'
    goal discs (the robot's and those of pedestrians with goals of their own); 0.3 m where space allows."""
    initial_heading: str = "random"
    """Where agents with goals point at the start: "random" or "goal" (as gym-collision-avoidance does)."""
    end_on_collision: bool = True
    """Training episodes end at a collision; evaluation suites set False and count events."""
    sensing_noise: float = 0.0
    """Standard deviation [m] of Gaussian noise on the positions a policy sees of other agents (0: exact;
    see `marl_evo.sensors.estimation`)."""
    velocity_estimate: str = "exact"
    """Other agents' velocities as a policy sees them: "exact", "difference" (of the noisy positions) or
    "kalman" (a constant-velocity Kalman filter per agent over the noisy positions)."""
    hidden_pedestrians: int = 0
    """Scripted walkers (of ``pedestrian_number``) that start hidden against a wall beside the robot's
    route and step out across it (`marl_evo.world.stepping_out`); 0: none."""
    reward: PerfScoreConfig = field(default_factory=PerfScoreConfig)

    def __post_init__(self) -> None:
        for name, bound in _ENV_BOUNDS.items():
            object.__setattr__(self, name, _check_number("EnvConfig", name, getattr(self, name), bound))
        object.__setattr__(self, "convexity", _check_convexity("EnvConfig", self.convexity))
        if not isinstance(self.map_family, str):
            raise ValueError(f"EnvConfig.map_family = {self.map_family!r}: expected a string")
        if self.map_family not in MAP_FAMILIES:
            raise ValueError(
                f"EnvConfig.map_family = {self.map_family!r}: expected one of {sorted(MAP_FAMILIES)}"
            )
        if self.initial_heading not in INITIAL_HEADINGS:
            raise ValueError(
                f"EnvConfig.initial_heading = {self.initial_heading!r}: expected one of {list(INITIAL_HEADINGS)}"
            )
        if self.velocity_estimate not in VELOCITY_ESTIMATES:
            raise ValueError(
                f"EnvConfig.velocity_estimate = {self.velocity_estimate!r}: expected one of {list(VELOCITY_ESTIMATES)}"
            )
        if not isinstance(self.end_on_collision, bool):
            raise ValueError(f"EnvConfig.end_on_collision = {self.end_on_collision!r}: expected true or false")
        if isinstance(self.reward, Mapping):
            object.__setattr__(self, "reward", _from_mapping(PerfScoreConfig, self.reward, "reward"))
        if not isinstance(self.reward, PerfScoreConfig):
            raise ValueError(f"EnvConfig.reward = {self.reward!r}: expected a [reward] table")
        if self.pedestrian_radius_min > self.pedestrian_radius_max:
            raise ValueError(
                f"EnvConfig.pedestrian_radius_min = {self.pedestrian_radius_min} exceeds "
                f"pedestrian_radius_max = {self.pedestrian_radius_max}"
            )
        if self.hidden_pedestrians > self.pedestrian_number:
            raise ValueError(
                f"EnvConfig.hidden_pedestrians = {self.hidden_pedestrians} exceeds "
                f"pedestrian_number = {self.pedestrian_number}: expected 0..{self.pedestrian_number}"
            )
        if self.goal_distance_min >= self.goal_distance_max:
            raise ValueError(
                f"EnvConfig.goal_distance_min = {self.goal_distance_min} must be below "
                f"goal_distance_max = {self.goal_distance_max}"
            )

    @property
    def max_steps(self) -> int:
        """The time limit in steps."""
        return int(round(self.time_limit / self.dt))

    def variables(self) -> dict[str, float | int]:
        """The seven design variables as a dict."""
        return {name: getattr(self, name) for name in DESIGN_VARIABLES}

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed (validated)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"EnvConfig has no field(s) {sorted(unknown)}; allowed: {_field_names(EnvConfig)}")
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain data. Fields added after results were first stored (`LATER_FIELDS`) are
        left out while they hold their default, so every stored config, cache key and run folder of
        earlier versions still matches."""
        data = dataclasses.asdict(self)
        for table, name in LATER_FIELDS:
            sub = data[table] if table else data
            if sub[name] == getattr(type(getattr(self, table)) if table else type(self), name):
                del sub[name]
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EnvConfig:
        return _from_mapping(cls, data, "EnvConfig")

    @classmethod
    def from_toml(cls, path: str | Path) -> EnvConfig:
        """Load from a TOML file whose top-level keys are fields (a ``[reward]`` table for the reward)."""
        return cls.from_dict(load_toml(path))

    def to_toml(self, path: str | Path) -> None:
        Path(path).write_text(tomli_w.dumps(self.to_dict()))


def _field_names(cls: type) -> list[str]:
    return [f.name for f in fields(cls) if not f.name.startswith("_")]


def _from_mapping(cls: type, data: Mapping[str, Any], owner: str) -> Any:
    if not isinstance(data, Mapping):
        raise ValueError(f"{owner}: expected a table of fields, got {type(data).__name__}")
    allowed = _field_names(cls)
    unknown = [key for key in data if key not in allowed]
    if unknown:
        raise ValueError(f"{owner}: unknown key(s) {unknown}; allowed keys: {allowed}")
    return cls(**dict(data))


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning a missing file or a syntax error into a ValueError naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"config file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path} is not valid TOML: {exc}") from None


@dataclass(frozen=True)
class VariableRange:
    """The values one design variable takes in training, ordered from the easiest to the hardest.

    Continuous variables give their two ends (``easiest`` may be above ``hardest``: larger rooms are
    easier); discrete variables (convexity) give ``levels`` in order of difficulty.
    """

    name: str
    easiest: float
    hardest: float
    levels: tuple[float, ...] | None = None

    @property
    def integer(self) -> bool:
        return self.name in INTEGER_VARIABLES

    def grid(self, n: int) -> list[float | int]:
        """n values from the easiest to the hardest, evenly spaced (discrete: evenly spaced levels)."""
        if not isinstance(n, int) or n < 2:
            raise ValueError(f"grid size n = {n!r}: expected an integer >= 2")
        if self.levels is not None:
            if n >= len(self.levels):
                return list(self.levels)
            picks = [round(i * (len(self.levels) - 1) / (n - 1)) for i in range(n)]
            return [self.levels[i] for i in picks]
        values = [self.easiest + (self.hardest - self.easiest) * i / (n - 1) for i in range(n)]
        if self.integer:
            return [int(round(v)) for v in values]
        return [float(v) for v in values]

    def steps(self) -> list[float | int]:
        """Every curriculum step: each level, each integer, or 5 points for a continuous variable."""
        if self.levels is not None:
            return list(self.levels)
        if self.integer:
            lo, hi = int(self.easiest), int(self.hardest)
            step = 1 if hi >= lo else -1
            return list(range(lo, hi + step, step))
        return self.grid(5)

    def at(self, fraction: float) -> float | int:
        """The value a fraction of the way from the easiest (0) to the hardest (1) end."""
        if self.levels is not None:
            return self.levels[int(round(fraction * (len(self.levels) - 1)))]
        value = self.easiest + (self.hardest - self.easiest) * fraction
        return int(round(value)) if self.integer else float(value)

    @property
    def moderate(self) -> float | int:
        return self.at(0.5)

    def draw(self, rng: Any) -> float | int:
        """A value drawn uniformly over the range (a level, an integer, or a number) from ``rng``."""
        if self.levels is not None:
            return self.levels[int(rng.integers(len(self.levels)))]
        if self.integer:
            lo, hi = sorted((int(self.easiest), int(self.hardest)))
            return int(rng.integers(lo, hi + 1))
        lo, hi = sorted((self.easiest, self.hardest))
        return float(rng.uniform(lo, hi))


@dataclass(frozen=True)
class VariableRanges:
    """The training range of every design variable plus the fixed parameters they share."""

    ranges: tuple[VariableRange, ...]
    base: EnvConfig = field(default_factory=EnvConfig)

    def __post_init__(self) -> None:
        names = [r.name for r in self.ranges]
        if sorted(names) != sorted(DESIGN_VARIABLES):
            raise ValueError(f"ranges: expected exactly the variables {list(DESIGN_VARIABLES)}, got {names}")
        for r in self.ranges:  # every value of the range must make a valid config
            for value in {r.easiest, r.hardest, *(r.levels or ())}:
                self.base.replace(**{r.name: value})

    def __getitem__(self, name: str) -> VariableRange:
        for r in self.ranges:
            if r.name == name:
                return r
        raise ValueError(f"unknown design variable {name!r}; expected one of {list(DESIGN_VARIABLES)}")

    def config_at(self, fraction: float | Mapping[str, float]) -> EnvConfig:
        """The config with every variable a fraction of the way to its hardest end (or one per variable)."""
        if isinstance(fraction, Mapping):
            return self.base.replace(**{n: self[n].at(f) for n, f in fraction.items()})
        return self.base.replace(**{r.name: r.at(fraction) for r in self.ranges})

    def easiest(self) -> EnvConfig:
        return self.config_at(0.0)

    def moderate(self) -> EnvConfig:
        return self.config_at(0.5)

    def hardest(self) -> EnvConfig:
        return self.config_at(1.0)

    def grid(self, name: str, n: int) -> list[float | int]:
        return self[name].grid(n)

    def sample(self, rng: Any, names: tuple[str, ...] = DESIGN_VARIABLES) -> EnvConfig:
        """A config with the named variables drawn uniformly over their ranges (in order) from ``rng``."""
        return self.base.replace(**{name: self[name].draw(rng) for name in names})

    def sweep(self, name: str, n: int, others: float = 0.5) -> list[EnvConfig]:
        """Configs with ``name`` on its n-point grid and every other variable at the fraction ``others``."""
        base = self.config_at(others)
        return [base.replace(**{name: v}) for v in self.grid(name, n)]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "ranges") -> VariableRanges:
        unknown = [k for k in data if k not in ("fixed", "ranges")]
        if unknown:
            raise ValueError(f"{source}: unknown top-level key(s) {unknown}; allowed: ['fixed', 'ranges']")
        base = EnvConfig.from_dict(data.get("fixed", {}))
        table = data.get("ranges", {})
        unknown = [k for k in table if k not in DESIGN_VARIABLES]
        if unknown:
            raise ValueError(f"{source}: unknown variable(s) {unknown}; allowed: {list(DESIGN_VARIABLES)}")
        ranges = []
        for name in DESIGN_VARIABLES:
            if name not in table:
                raise ValueError(f"{source}: missing range for {name!r}")
            spec = dict(table[name])
            bad = [k for k in spec if k not in ("easiest", "hardest", "levels")]
            if bad:
                raise ValueError(f"{source}: ranges.{name} has unknown key(s) {bad}; allowed: easiest, hardest, levels")
            if "levels" in spec:
                levels = tuple(spec["levels"])
                if len(levels) < 2:
                    raise ValueError(f"{source}: ranges.{name}.levels needs at least two values")
                ranges.append(VariableRange(name, levels[0], levels[-1], levels))
            else:
                try:
                    ranges.append(VariableRange(name, spec["easiest"], spec["hardest"]))
                except KeyError:
                    raise ValueError(f"{source}: ranges.{name} needs 'easiest' and 'hardest' (or 'levels')") from None
        return cls(tuple(ranges), base)

    @classmethod
    def from_toml(cls, path: str | Path) -> VariableRanges:
        return cls.from_dict(load_toml(path), str(path))

    def to_dict(self) -> dict[str, Any]:
        table: dict[str, Any] = {}
        for r in self.ranges:
            table[r.name] = {"levels": list(r.levels)} if r.levels else {"easiest": r.easiest, "hardest": r.hardest}
        return {"fixed": self.base.to_dict(), "ranges": table}

    def to_toml(self, path: str | Path) -> None:
        Path(path).write_text(tomli_w.dumps(self.to_dict()))


def default_ranges_path() -> Path:
    """The installed copy of the paper's training ranges."""
    return Path(str(resources.files("marl_evo") / "data" / "paper_training.toml"))


def paper_ranges() -> VariableRanges:
    """The paper's training ranges (Training Environment Generation), as installed with the package."""
    return VariableRanges.from_toml(default_ranges_path())

