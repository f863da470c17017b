"""PPO training runs with rsl-rl-lib: a training TOML -> a run folder (config, logs, checkpoints, evaluation).

A training TOML mirrors rsl-rl's runner config, plus the environment and the run's size::

    seed = 1                      # root of every random stream (models, PPO, episode seeds)
    num_envs = 64                 # simulated environments (learning agents = num_envs, or x (1 + P))
    iterations = 300              # PPO iterations in total (a resumed run goes on to this number)
    observation = "full"          # "full" (lidar, goal, self, neighbours) or "ga3c" (the 138-vector)
    actions = "continuous"        # "continuous" (speed, turn) or "discrete" (the 11 GA3C-CADRL actions)
    learn_pedestrians = false     # true: pedestrians share the policy and walk to goals of their own
    map_pool = 64                 # maps cached per config (scenario building is the costly part)
    threads = 1                   # torch and numba threads
    prefetch = true               # draw upcoming episodes' scenarios in a worker process (same episodes)

    [env]                         # an EnvConfig table, or env = "path.toml", or [env] file = "path.toml"
    file = "../envs/ga3c_open_arena.toml"   # plus overriding fields, e.g. [env.reward] progress_weight
    [runner]                      # rsl-rl runner keys: num_steps_per_env, save_interval, ...
    [algorithm]                   # PPO keys (class_name "PPO" by default): learning_rate, gamma, ...
    [actor]                       # class_name + its arguments (default: by observation and actions)
    [critic]
    [evaluation]                  # the final evaluation: episodes, seed, num_envs, pedestrian_policy

Unknown keys anywhere are errors that name the table and the allowed keys (model and algorithm
arguments are checked against the class's signature). Relative paths are relative to the TOML file.

The run folder (``OUT/NAME``, NAME the TOML's stem) holds ``config.toml`` (the resolved config:
absolute paths, every default filled in), TensorBoard logs, ``train.log`` (rsl-rl's full iteration
reports), ``model_<it>.pt`` checkpoints every ``save_interval`` iterations and at the end, ``policy.pt``
(the actor alone with its description, what `marl_evo.policies.load` reads) and ``evaluation.json``.
Checkpoints carry the environment state, the episode seed stream and the torch RNG, so running the
same command again after a kill resumes from the last checkpoint and continues exactly as the
uninterrupted run would have; the same seed gives the same weights.
"""

from __future__ import annotations

import contextlib
import copy
import inspect
import io
import json
import math
import os
import pickle
import re
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
import torch

from marl_evo.config import EnvConfig, load_toml
from marl_evo.policies.registry import POLICY_FORMAT
from marl_evo.policies.rsl_models import ACTION_KINDS, num_actions
from marl_evo.sensors.observation import OBSERVATION_KINDS
from marl_evo.threads import limit_threads

__all__ = ["default_models", "load_training_config", "resolve_training_config", "train"]

_MODELS = "marl_evo.policies.rsl_models"
TOP_LEVEL = {
    "seed": "root seed (a non-negative integer)",
    "num_envs": "simulated environments (a positive integer)",
    "iterations": "PPO iterations in total (a positive integer)",
    "observation": f"one of {list(OBSERVATION_KINDS)}",
    "actions": f"one of {list(ACTION_KINDS)}",
    "learn_pedestrians": "true or false",
    "map_pool": "maps cached per config (a positive integer, or 0 for a new map every episode)",
    "threads": "torch and numba threads (a positive integer)",
    "prefetch": "true or false: draw upcoming scenarios in a worker process",
    "env": "an EnvConfig table or a TOML path",
    "runner": "a table of rsl-rl runner keys",
    "algorithm": "a table of PPO keys",
    "actor": "a table: class_name and its arguments",
    "critic": "a table: class_name and its arguments",
    "evaluation": "a table: episodes, seed, num_envs, map_pool, pedestrian_policy",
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


# ------------------------------------------------------------------------------------ configuration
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
    if observation == "full":
        return (
            {"class_name": f"{_MODELS}:LidarModel", "hidden_dims": [256, 256], "distribution_cfg": dist},
            {"class_name": f"{_MODELS}:LidarModel", "hidden_dims": [256, 256]},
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


def _check_keys(source: str, table: str, data: Mapping[str, Any], allowed: Mapping[str, Any] | set | list) -> None:
    if not isinstance(data, Mapping):
        _fail(source, f"[{table}] must be a table, got {type(data).__name__}")
    unknown = [k for k in data if k not in allowed]
    if unknown:
        _fail(source, f"[{table}] has unknown key(s) {unknown}; allowed keys: {sorted(allowed)}")


def _int(source: str, name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        _fail(source, f"{name} = {value!r}: expected an integer >= {low}")
    return int(value)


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
        _check_keys(source, table, {k: v for k, v in data.items() if k != "class_name"}, allowed)
    for key, sub in data.items():
        if key.endswith("_cfg") and isinstance(sub, Mapping) and "class_name" in sub:
            _resolve_class_table(source, f"{table}.{key}", sub, ("self", "output_dim"))
    return dict(data)


def resolve_training_config(data: Mapping[str, Any], base_dir: str | Path = ".", source: str = "training config") -> dict[str, Any]:
    """Validate a training config (as parsed from TOML) and fill in every default."""
    base_dir = Path(base_dir)
    _check_keys(source, "top level", data, TOP_LEVEL)
    out: dict[str, Any] = {}
    out["seed"] = _int(source, "seed", data.get("seed", 0), 0)
    out["num_envs"] = _int(source, "num_envs", data.get("num_envs", 64), 1)
    out["iterations"] = _int(source, "iterations", data.get("iterations", 100), 1)
    out["observation"] = data.get("observation", "full")
    if out["observation"] not in OBSERVATION_KINDS:
        _fail(source, f"observation = {out['observation']!r}: expected one of {list(OBSERVATION_KINDS)}")
    out["actions"] = data.get("actions", "discrete" if out["observation"] == "ga3c" else "continuous")
    if out["actions"] not in ACTION_KINDS:
        _fail(source, f"actions = {out['actions']!r}: expected one of {list(ACTION_KINDS)}")
    out["learn_pedestrians"] = data.get("learn_pedestrians", False)
    if not isinstance(out["learn_pedestrians"], bool):
        _fail(source, f"learn_pedestrians = {out['learn_pedestrians']!r}: expected true or false")
    out["map_pool"] = _int(source, "map_pool", data.get("map_pool", 64), 0)
    out["threads"] = _int(source, "threads", data.get("threads", 1), 1)
    out["prefetch"] = data.get("prefetch", True)
    if not isinstance(out["prefetch"], bool):
        _fail(source, f"prefetch = {out['prefetch']!r}: expected true or false")
    if "env" not in data:
        _fail(source, "missing [env]: give an EnvConfig table or env = 'path/to/scenario.toml'")
    out["env"] = _resolve_env(source, data["env"], base_dir)

    runner = dict(data.get("runner", {}))
    _check_keys(source, "runner", runner, RUNNER_KEYS)
    runner = {**copy.deepcopy(RUNNER_KEYS), **runner}
    _int(source, "runner.num_steps_per_env", runner["num_steps_per_env"], 1)
    _int(source, "runner.save_interval", runner["save_interval"], 1)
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

    evaluation = dict(data.get("evaluation", {}))
    _check_keys(source, "evaluation", evaluation, EVALUATION_KEYS)
    evaluation = {**EVALUATION_KEYS, **evaluation}
    for key in ("episodes", "num_envs"):
        _int(source, f"evaluation.{key}", evaluation[key], 1)
    _int(source, "evaluation.seed", evaluation["seed"], 0)
    _int(source, "evaluation.map_pool", evaluation["map_pool"], 0)
    if evaluation["pedestrian_policy"]:
        from marl_evo.policies.registry import load as load_policy

        load_policy(str(evaluation["pedestrian_policy"]))  # fail early on a bad spec
    out["evaluation"] = evaluation
    return out


def _without(config: Mapping[str, Any], *keys: str) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k not in keys}


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, Mapping):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: d}


def _roundtrip(config: Mapping[str, Any]) -> dict[str, Any]:
    import tomllib

    return tomllib.loads(tomli_w.dumps(config))


# ------------------------------------------------------------------------------------------- runner
def policy_meta(config: Mapping[str, Any], env: Any) -> dict[str, Any]:
    """The policy description stored with the actor's weights (what the registry needs to rebuild it)."""
    ec = config["env"]
    return {
        "format": POLICY_FORMAT,
        "version": 1,
        "observation": config["observation"],
        "actions": config["actions"],
        "obs_dim": int(env.num_obs),
        "num_actions": num_actions(config["actions"]),
        "lidar_beams": int(ec["lidar_beams"]),
        "lidar_range": float(ec["lidar_range"]),
        "max_neighbours": int(ec["max_neighbours"]),
        "max_turn": float(ec["robot_max_turn"]),
        "group": str(config["runner"]["obs_groups"]["actor"][0]),
        "actor": copy.deepcopy(config["actor"]),
    }


def _make_runner_class():
    from rsl_rl.runners import OnPolicyRunner

    class Runner(OnPolicyRunner):
        """rsl-rl's on-policy runner whose checkpoints also hold the policy description, the environment
        state and the torch RNG (for exact resumption), written atomically."""

        policy: dict[str, Any] = {}

        def save(self, path: str, infos: dict | None = None) -> None:
            state = pickle.dumps(self.env.get_state(), protocol=pickle.HIGHEST_PROTOCOL)
            infos = {
                **(infos or {}),
                "policy": self.policy,
                "torch_rng": torch.get_rng_state(),
                "env_state": torch.frombuffer(bytearray(state), dtype=torch.uint8),
            }
            tmp = f"{path}.tmp"
            super().save(tmp, infos)
            os.replace(tmp, path)

    return Runner


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """(iteration, path) of the run's checkpoints, oldest first."""
    out = []
    for p in Path(run_dir).glob("model_*.pt"):
        m = re.fullmatch(r"model_(\d+)\.pt", p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


class _Progress:
    """One line per iteration on the terminal; rsl-rl's full report goes to train.log."""

    def __init__(self, runner: Any, log_file: io.TextIOBase, stream: Any, total: int, quiet: bool) -> None:
        self.runner, self.log_file, self.stream, self.total, self.quiet = runner, log_file, stream, total, quiet
        self.t0 = time.perf_counter()
        self.first: int | None = None
        original = runner.logger.log

        def log(it: int, *args: Any, **kwargs: Any) -> None:
            means = self._episode_means(runner.logger.ep_extras)
            with contextlib.redirect_stdout(self.log_file):
                original(it, *args, **kwargs)
            self.log_file.flush()
            self.line(it, kwargs, means)

        runner.logger.log = log

    @staticmethod
    def _episode_means(ep_extras: list[dict]) -> dict[str, float]:
        sums: dict[str, list[float]] = {}
        for ep in ep_extras:
            for k, v in ep.items():
                sums.setdefault(k, []).extend(torch.as_tensor(v).reshape(-1).tolist())
        return {k: float(np.mean(v)) for k, v in sums.items() if v}

    def line(self, it: int, kwargs: dict, means: dict[str, float]) -> None:
        if self.quiet:
            return
        if self.first is None:
            self.first = it
        done = it + 1 - self.first
        elapsed = time.perf_counter() - self.t0
        left = self.total - (it + 1)
        eta = elapsed / max(done, 1) * left
        cfg = self.runner.cfg
        steps = (it + 1) * cfg["num_steps_per_env"] * self.runner.env.num_envs
        collect, learn = kwargs.get("collect_time", 0.0), kwargs.get("learn_time", 0.0)
        fps = cfg["num_steps_per_env"] * self.runner.env.num_envs / max(collect + learn, 1e-9)
        bar_len = 20
        filled = int(bar_len * (it + 1) / self.total)
        parts = [
            f"[{'#' * filled}{'.' * (bar_len - filled)}] it {it + 1}/{self.total}",
            f"steps {steps:,}",
            f"{fps:,.0f}/s",
        ]
        if "Episode/success" in means:
            parts.append(f"success {means['Episode/success']:.2f}")
            parts.append(f"collision {means['Episode/collision']:.2f}")
            parts.append(f"len {means['Episode/length']:.0f}")
            parts.append(f"perfscore {means['Episode/perfscore']:.2f}")
        parts.append(f"eta {int(eta) // 60}:{int(eta) % 60:02d}")
        print("  ".join(parts), file=self.stream, flush=True)




def build_env(config: Mapping[str, Any]):
    """The training environment of a resolved config."""
    from marl_evo.vec_env import CrowdVecEnv

    return CrowdVecEnv(
        EnvConfig.from_dict(config["env"]),
        config["num_envs"],
        seed=config["seed"],
        observation=config["observation"],
        actions=config["actions"],
        learn_pedestrians=config["learn_pedestrians"],
        map_pool=config["map_pool"] or None,
        prefetch=config.get("prefetch", False),
    )


def train_cfg(config: Mapping[str, Any]) -> dict[str, Any]:
    """rsl-rl's runner config (a fresh deep copy: rsl-rl pops keys from what it is given)."""
    cfg = copy.deepcopy(dict(config["runner"]))
    cfg["algorithm"] = copy.deepcopy(config["algorithm"])
    cfg["actor"] = copy.deepcopy(config["actor"])
    cfg["critic"] = copy.deepcopy(config["critic"])
    return cfg


def train(
    config: str | Path | Mapping[str, Any],
    out: str | Path = "runs",
    *,
    iterations: int | None = None,
    name: str | None = None,
    quiet: bool = False,
    evaluate: bool = True,
    stream: Any = None,
) -> Path:
    """Train (or resume) the run of ``config`` in ``out/NAME``; returns the run folder.

    ``config``: a training TOML path or an already resolved dict (then give ``name``). ``iterations``
    overrides the config's total. With ``evaluate``, the finished run is evaluated into evaluation.json.
    """
    if isinstance(config, (str, Path)):
        name = name or Path(config).stem
        resolved = load_training_config(config)
    else:
        if name is None:
            raise ValueError("train(config=dict) needs a run name")
        resolved = resolve_training_config(config)
    if iterations is not None:
        resolved["iterations"] = _int("command line", "--iterations", iterations, 1)
    resolved = _roundtrip(resolved)  # exactly what config.toml holds
    stream = stream or sys.stdout
    run_dir = Path(out) / name
    stored_path = run_dir / "config.toml"
    if stored_path.exists():
        stored = load_toml(stored_path)
        a, b = _flat(_without(stored, "iterations")), _flat(_without(resolved, "iterations"))
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        if diff:
            raise ValueError(
                f"run folder {str(run_dir)!r} holds a run with a different config (differs in {diff[:8]}); "
                "use another --out, or remove the folder to start over"
            )
    run_dir.mkdir(parents=True, exist_ok=True)
    stored_path.write_text(tomli_w.dumps(resolved))

    limit_threads(resolved["threads"])
    torch.manual_seed(resolved["seed"])
    env = build_env(resolved)
    Runner = _make_runner_class()
    log_file = open(run_dir / "train.log", "a", encoding="utf-8")
    try:
        with contextlib.redirect_stdout(log_file):
            runner = Runner(env, train_cfg(resolved), log_dir=str(run_dir), device="cpu")
            runner.add_git_repo_to_log(str(Path(__file__).resolve()))
        runner.policy = policy_meta(resolved, env)
        done = _resume(runner, env, run_dir, stream, quiet)
        remaining = resolved["iterations"] - done
        if remaining > 0:
            progress = _Progress(runner, log_file, stream, resolved["iterations"], quiet)
            if not quiet:
                what = f"resuming at iteration {done}" if done else "starting"
                print(f"train {name}: {what}, {remaining} iteration(s) of {runner.cfg['num_steps_per_env']} steps x "
                      f"{env.num_envs} agents -> {run_dir}", file=stream, flush=True)
            progress.t0 = time.perf_counter()
            with contextlib.redirect_stdout(log_file):
                runner.learn(remaining)
        elif not quiet:
            print(f"train {name}: already at {done} iteration(s), nothing to train", file=stream, flush=True)
    finally:
        log_file.close()
        env.close()
    export_policy(run_dir)
    if evaluate:
        _final_evaluation(run_dir, resolved, stream, quiet)
    return run_dir


def _resume(runner: Any, env: Any, run_dir: Path, stream: Any, quiet: bool) -> int:
    """Load the newest readable checkpoint; returns the number of completed iterations (0: fresh)."""
    for it, path in reversed(checkpoints(run_dir)):
        try:
            infos = runner.load(str(path), map_location="cpu")
        except Exception as exc:  # a checkpoint cut short by a kill: try the one before
            print(f"train: skipping unreadable checkpoint {path.name}: {exc}", file=stream, flush=True)
            continue
        infos = infos or {}
        if "env_state" in infos:
            env.set_state(pickle.loads(infos["env_state"].numpy().tobytes()))
        if "torch_rng" in infos:
            torch.set_rng_state(infos["torch_rng"])
        return int(runner.current_learning_iteration) + 1
    return 0


def export_policy(run_dir: str | Path) -> Path:
    """Write ``policy.pt`` (actor weights + description) from the run's newest checkpoint."""
    run_dir = Path(run_dir)
    found = checkpoints(run_dir)
    if not found:
        raise ValueError(f"run folder {str(run_dir)!r} has no model_*.pt checkpoint to export")
    it, path = found[-1]
    data = torch.load(path, map_location="cpu", weights_only=True)
    meta = dict(data["infos"]["policy"])
    meta["trained_iterations"] = it + 1
    out = run_dir / "policy.pt"
    tmp = run_dir / "policy.pt.tmp"
    torch.save({"policy": meta, "actor_state_dict": data["actor_state_dict"]}, tmp)
    os.replace(tmp, out)
    return out


def _final_evaluation(run_dir: Path, config: Mapping[str, Any], stream: Any, quiet: bool) -> None:
    from marl_evo.evaluation.rollout import evaluate, format_summary
    from marl_evo.policies.registry import load as load_policy

    ev = config["evaluation"]
    env_config = EnvConfig.from_dict(config["env"])
    policy = load_policy(str(run_dir / "policy.pt"), env_config)
    t0 = time.perf_counter()
    report = evaluate(
        env_config,
        policy,
        ev["episodes"],
        ev["seed"],
        pedestrian_policy=ev["pedestrian_policy"] or None,
        num_envs=ev["num_envs"],
        map_pool=ev["map_pool"] or None,
    )
    report["wall_time_s"] = time.perf_counter() - t0
    report["run"] = str(run_dir)
    (run_dir / "evaluation.json").write_text(json.dumps(report, indent=1, default=_json_default))
    if not quiet:
        print(f"evaluation over seeds {ev['seed']}..{ev['seed'] + ev['episodes'] - 1} -> {run_dir / 'evaluation.json'}",
              file=stream, flush=True)
        print(format_summary(report["summary"]), file=stream, flush=True)


def _json_default(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, (np.integer, np.floating, np.bool_)):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
