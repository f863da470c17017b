"""Training config: a training TOML -> a resolved dict (absolute paths, every default filled in).

Validation happens here, before anything runs: unknown keys anywhere are errors that name the table and
the allowed keys (model and algorithm arguments are checked against the class's signature); out-of-range
values name the field. The format is described in `marl_evo.training`.
"""

from __future__ import annotations

import copy
import inspect
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import tomli_w

from marl_evo import fields
from marl_evo.config import EnvConfig, load_toml
from marl_evo.controllers.action_codes import ACTION_KINDS
from marl_evo.fields import check_keys
from marl_evo.policies.registry import load as load_policy
from marl_evo.sensors.observation import FULL_KINDS, OBSERVATION_KINDS
from marl_evo.training.curriculum import curriculum_config
from marl_evo.training.imitation import resolve_teacher
from marl_evo.vec_env import GOAL_KINDS, GUARD_KINDS

__all__ = [
    "EVALUATION_KEYS",
    "RUNNER_KEYS",
    "TOP_LEVEL",
    "check_curriculum",
    "check_int",
    "config_differences",
    "default_models",
    "load_training_config",
    "resolve_training_config",
    "stored_form",
    "train_cfg",
]

_MODELS = "marl_evo.policies.rsl_models"
TOP_LEVEL = {
    "seed": "root seed (a non-negative integer)",
    "num_envs": "simulated environments (a positive integer)",
    "iterations": "PPO iterations in total (a positive integer)",
    "total_steps": "environment-step budget: stop after the iteration that reaches it (a positive integer)",
    "curriculum": "a curriculum TOML path (curricula/*.toml): it sets the seven design variables",
    "observation": f"one of {list(OBSERVATION_KINDS)}",
    "actions": f"one of {list(ACTION_KINDS)}",
    "learn_pedestrians": "true or false",
    "goal": f"one of {list(GOAL_KINDS)}: what the observations hold as the goal (waypoint: the hierarchical "
            "navigator's, as wp+ shows it at evaluation; evaluate such a policy as wp+RUN_DIR)",
    "guards": f"a list of the navigator's guards among {list(GUARD_KINDS)} that act on the learner's actions in "
              "training, as wp+guard+ and wp+crowd+ do at evaluation (needs goal = 'waypoint'; evaluate such a "
              "policy as wp+guard+crowd+RUN_DIR)",
    "map_pool": "maps cached per config (a positive integer, or 0 for a new map every episode)",
    "threads": "torch and numba threads (a positive integer)",
    "prefetch": "true or false: draw upcoming scenarios in a worker process",
    "overlap": "true or false (default false): the PPO update in a learner process, overlapped with the next "
               "rollout's collection, which acts with the weights one update behind (marl_evo.training.overlap)",
    "env": "an EnvConfig table or a TOML path",
    "runner": "a table of rsl-rl runner keys",
    "algorithm": "a table of PPO keys",
    "actor": "a table: class_name and its arguments",
    "critic": "a table: class_name and its arguments",
    "evaluation": "a table: episodes, seed, num_envs, map_pool, pedestrian_policy",
    "init": "a policy file whose actor weights PPO starts from (e.g. another run's imitation/student.pt); the "
            "environment steps it records count in this run's budget",
    "teacher": "a table: imitation before PPO (policy, bc_steps, dagger_rounds, dagger_steps, beta, epochs, "
               "batch_size, learning_rate, std; marl_evo.training.imitation)",
}
RUNNER_KEYS = {
    "num_steps_per_env": 24,
    "save_interval": 50,
    "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
    "check_for_nan": True,
    "logger": "tensorboard",
    "run_name": None,
    "torch_compile_mode": None,
}
EVALUATION_KEYS = {"episodes": 100, "seed": 0, "num_envs": 16, "map_pool": 0, "pedestrian_policy": ""}
_MODEL_FIXED = ("self", "obs", "obs_groups", "obs_set", "output_dim")
_ALGO_FIXED = ("self", "actor", "critic", "storage", "device", "multi_gpu_cfg")

def default_models(observation: str, actions: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The default actor and critic tables for an observation and action kind."""
    if observation == "ga3c" and actions == "discrete":
        return (
            {"class_name": f"{_MODELS}:GA3CActor", "distribution_cfg": {"class_name": f"{_MODELS}:CategoricalDistribution"}},
            {"class_name": f"{_MODELS}:GA3CCritic"},
        )
    dist = (
        {"class_name": f"{_MODELS}:CategoricalDistribution"}
        if actions == "discrete"
        else {"class_name": "GaussianDistribution", "init_std": 0.5, "std_type": "log"}
    )
    if observation in FULL_KINDS:
        memory = {"neighbour_memory": True} if observation == "full+memory" else {}
        return (
            {"class_name": f"{_MODELS}:LidarModel", "hidden_dims": [256, 256], **memory, "distribution_cfg": dist},
            {"class_name": f"{_MODELS}:LidarModel", "hidden_dims": [256, 256], **memory},
        )
    return (
        {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": [256, 256], "obs_normalization": True, "distribution_cfg": dist},
        {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": [256, 256], "obs_normalization": True},
    )


def load_training_config(path: str | Path) -> dict[str, Any]:
    """Read and resolve a training TOML (see the module docstring); errors name the file."""
    path = Path(path)
    return resolve_training_config(load_toml(path), base_dir=path.resolve().parent, source=str(path))


def _fail(source: str, message: str) -> None:
    raise ValueError(f"{source}: {message}")


def check_int(source: str, name: str, value: Any, low: int) -> int:
    """``value`` as an int, or a ValueError naming ``source`` and ``name`` unless it is an integer >= ``low``."""
    return fields.check_int(source, name, value, low, sep=": ")


def _path(base_dir: Path, value: str) -> str:
    p = Path(os.path.expandvars(os.path.expanduser(value)))
    return str(p if p.is_absolute() else (base_dir / p).resolve())


def _resolve_env(source: str, value: Any, base_dir: Path) -> dict[str, Any]:
    if isinstance(value, str):
        value = {"file": value}
    if not isinstance(value, Mapping):
        _fail(source, f"env must be a table of EnvConfig fields or a TOML path, got {type(value).__name__}")
    table = dict(value)
    data: dict[str, Any] = {}
    if "file" in table:
        file = _path(base_dir, str(table.pop("file")))
        try:
            data = load_toml(file)
        except ValueError as exc:
            _fail(source, f"[env] file: {exc}")
    for key, v in table.items():
        if key == "reward" and isinstance(v, Mapping):
            data["reward"] = {**dict(data.get("reward", {})), **dict(v)}
        else:
            data[key] = v
    try:
        return EnvConfig.from_dict(data).to_dict()
    except ValueError as exc:
        _fail(source, f"[env]: {exc}")
    raise AssertionError  # unreachable


def _signature_keys(cls: Callable, fixed: tuple[str, ...]) -> set[str] | None:
    """Keyword arguments a class takes (None: it accepts any)."""
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return None
    return {n for n in params if n not in fixed}


def _resolve_class_table(source: str, table: str, data: Mapping[str, Any], fixed: tuple[str, ...]) -> dict[str, Any]:
    from rsl_rl.utils import resolve_callable

    name = data.get("class_name")
    if not isinstance(name, str) or not name:
        _fail(source, f"[{table}] class_name = {name!r}: expected a class name such as 'module.path:ClassName'")
    try:
        cls = resolve_callable(name)
    except Exception as exc:
        _fail(source, f"[{table}] class_name = {name!r} could not be resolved: {exc}")
    allowed = _signature_keys(cls, fixed)
    if allowed is not None:
        check_keys(source, {k: v for k, v in data.items() if k != "class_name"}, allowed, table)
    for key, sub in data.items():
        if key.endswith("_cfg") and isinstance(sub, Mapping) and "class_name" in sub:
            _resolve_class_table(source, f"{table}.{key}", sub, ("self", "output_dim"))
    return dict(data)


def resolve_training_config(data: Mapping[str, Any], base_dir: str | Path = ".", source: str = "training config") -> dict[str, Any]:
    """Validate a training config (as parsed from TOML) and fill in every default."""
    base_dir = Path(base_dir)
    check_keys(source, data, TOP_LEVEL, "top level")
    out: dict[str, Any] = {}
    out["seed"] = check_int(source, "seed", data.get("seed", 0), 0)
    out["num_envs"] = check_int(source, "num_envs", data.get("num_envs", 64), 1)
    if "total_steps" in data:  # only when given: configs without it resolve as before
        out["total_steps"] = check_int(source, "total_steps", data["total_steps"], 1)
    out["iterations"] = check_int(source, "iterations", data.get("iterations", 100), 1)
    out["observation"] = data.get("observation", "full")
    if out["observation"] not in OBSERVATION_KINDS:
        _fail(source, f"observation = {out['observation']!r}: expected one of {list(OBSERVATION_KINDS)}")
    out["actions"] = data.get("actions", "discrete" if out["observation"] == "ga3c" else "continuous")
    if out["actions"] not in ACTION_KINDS:
        _fail(source, f"actions = {out['actions']!r}: expected one of {list(ACTION_KINDS)}")
    out["learn_pedestrians"] = data.get("learn_pedestrians", False)
    if not isinstance(out["learn_pedestrians"], bool):
        _fail(source, f"learn_pedestrians = {out['learn_pedestrians']!r}: expected true or false")
    if "goal" in data:  # only when given: configs without it resolve (and resume) as before
        out["goal"] = data["goal"]
        if out["goal"] not in GOAL_KINDS:
            _fail(source, f"goal = {out['goal']!r}: expected one of {list(GOAL_KINDS)}")
    if "guards" in data:  # only when given: configs without it resolve (and resume) as before
        guards = data["guards"]
        if (not isinstance(guards, list) or any(g not in GUARD_KINDS for g in guards)
                or len(set(guards)) != len(guards)):
            _fail(source, f"guards = {guards!r}: expected a list of distinct names among {list(GUARD_KINDS)}")
        if guards and out.get("goal", "goal") != "waypoint":
            _fail(source, f"guards = {guards!r} need goal = 'waypoint' (they are the navigator's)")
        out["guards"] = [g for g in GUARD_KINDS if g in guards]
    out["map_pool"] = check_int(source, "map_pool", data.get("map_pool", 64), 0)
    out["threads"] = check_int(source, "threads", data.get("threads", 1), 1)
    out["prefetch"] = data.get("prefetch", True)
    if not isinstance(out["prefetch"], bool):
        _fail(source, f"prefetch = {out['prefetch']!r}: expected true or false")
    if "overlap" in data:  # only where given: the configs of earlier runs resolve as they did
        if not isinstance(data["overlap"], bool):
            _fail(source, f"overlap = {data['overlap']!r}: expected true or false")
        out["overlap"] = data["overlap"]
    if "env" not in data:
        _fail(source, "missing [env]: give an EnvConfig table or env = 'path/to/scenario.toml'")
    out["env"] = _resolve_env(source, data["env"], base_dir)
    if "curriculum" in data:
        curriculum = data["curriculum"]
        if not isinstance(curriculum, str) or not curriculum:
            _fail(source, f"curriculum = {curriculum!r}: expected the path of a curriculum TOML")
        out["curriculum"] = _path(base_dir, curriculum)
        check_curriculum(source, "curriculum", out)

    runner = dict(data.get("runner", {}))
    check_keys(source, runner, RUNNER_KEYS, "runner")
    runner = {**copy.deepcopy(RUNNER_KEYS), **runner}
    check_int(source, "runner.num_steps_per_env", runner["num_steps_per_env"], 1)
    if "total_steps" in out and "iterations" not in data:  # the most a budget can need: no scoring steps
        per_iteration = runner["num_steps_per_env"] * out["num_envs"]
        out["iterations"] = -(-out["total_steps"] // per_iteration)
    check_int(source, "runner.save_interval", runner["save_interval"], 1)
    out["runner"] = {k: v for k, v in runner.items() if v is not None}

    algorithm = {"class_name": "PPO", **dict(data.get("algorithm", {}))}
    out["algorithm"] = _resolve_class_table(source, "algorithm", algorithm, _ALGO_FIXED)

    actor_default, critic_default = default_models(out["observation"], out["actions"])
    for name, default in (("actor", actor_default), ("critic", critic_default)):
        given = dict(data.get(name, {}))
        table = {**default, **given} if given.get("class_name", default["class_name"]) == default["class_name"] else given
        if table.get("checkpoint"):
            table["checkpoint"] = _path(base_dir, str(table["checkpoint"]))
        if str(table.get("class_name", "")).endswith(":LidarModel"):  # the lidar layout comes from the env
            table.setdefault("lidar_beams", out["env"]["lidar_beams"])
            table.setdefault("lidar_range", out["env"]["lidar_range"])
        out[name] = _resolve_class_table(source, name, table, _MODEL_FIXED)
    if "distribution_cfg" not in out["actor"]:
        _fail(source, "[actor] needs a distribution_cfg table (PPO samples actions from it)")

    if "teacher" in data:  # only when given: configs without it resolve (and resume) as before

        if out["actions"] != "continuous" or out["learn_pedestrians"]:
            _fail(source, "[teacher] needs actions = 'continuous' and learn_pedestrians = false")
        out["teacher"] = resolve_teacher(source, data["teacher"])

    if "init" in data:
        if "teacher" in data:
            _fail(source, "init and [teacher] both set: PPO starts either from a policy file or from its own imitation")
        if not isinstance(data["init"], str) or not data["init"]:
            _fail(source, f"init = {data['init']!r}: expected the path of a policy file")
        out["init"] = _path(base_dir, data["init"])
        if not Path(out["init"]).is_file():
            _fail(source, f"init = {data['init']!r}: no file at {out['init']}")

    evaluation = dict(data.get("evaluation", {}))
    check_keys(source, evaluation, EVALUATION_KEYS, "evaluation")
    evaluation = {**EVALUATION_KEYS, **evaluation}
    for key in ("episodes", "num_envs"):
        check_int(source, f"evaluation.{key}", evaluation[key], 1)
    check_int(source, "evaluation.seed", evaluation["seed"], 0)
    check_int(source, "evaluation.map_pool", evaluation["map_pool"], 0)
    if evaluation["pedestrian_policy"]:
        load_policy(str(evaluation["pedestrian_policy"]))  # fail early on a bad spec
    out["evaluation"] = evaluation
    return out


def check_curriculum(source: str, field: str, config: Mapping[str, Any]) -> None:
    """Fail (naming ``field``) unless ``config["curriculum"]`` is a readable curriculum file that fits
    the run: its ranges with the run's ``[env]`` as fixed parameters, no learning pedestrians."""
    path = Path(config["curriculum"])
    if not path.is_file():
        _fail(source, f"{field} = {str(path)!r}: file not found")
    if config["learn_pedestrians"]:
        _fail(source, f"{field}: learn_pedestrians = true cannot be used with a curriculum (it sets "
                      "pedestrian_number, and learning agents never leave the batch)")
    try:
        curriculum_config(config)
    except ValueError as exc:
        text = str(exc)
        text = text[len(str(path)):].lstrip(": ") if text.startswith(str(path)) else text
        _fail(source, f"{field} = {str(path)!r}: {text}")


def stored_form(config: Mapping[str, Any]) -> dict[str, Any]:
    """The config exactly as ``config.toml`` holds it (written and read back as TOML)."""
    import tomllib

    return tomllib.loads(tomli_w.dumps(config))


def config_differences(stored: Mapping[str, Any], resolved: Mapping[str, Any]) -> list[str]:
    """Dotted keys whose values differ between two resolved configs, ``iterations``, ``total_steps`` and
    ``threads`` aside (a resumed run may go on to a new total, on another number of threads)."""
    a = _flat(_without(stored, "iterations", "total_steps", "threads"))
    b = _flat(_without(resolved, "iterations", "total_steps", "threads"))
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def train_cfg(config: Mapping[str, Any]) -> dict[str, Any]:
    """rsl-rl's runner config (a fresh deep copy: rsl-rl pops keys from what it is given)."""
    cfg = copy.deepcopy(dict(config["runner"]))
    cfg["algorithm"] = copy.deepcopy(config["algorithm"])
    cfg["actor"] = copy.deepcopy(config["actor"])
    cfg["critic"] = copy.deepcopy(config["critic"])
    return cfg


def _without(config: Mapping[str, Any], *keys: str) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k not in keys}


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, Mapping):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: d}
