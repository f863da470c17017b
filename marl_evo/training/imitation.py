"""Imitation before PPO: behaviour cloning from a teacher, then DAgger, then (in `train`) PPO from there.

A training config with a ``[teacher]`` table runs this phase before its first PPO iteration:

* **round 0, behaviour cloning**: the teacher drives ``bc_steps`` environment steps; every step's
  observation is stored with the teacher's action;
* **rounds 1..``dagger_rounds``, DAgger**: the student drives, except that on each step each
  environment takes the teacher's action with probability beta_k (``beta`` in round 1, falling linearly
  to ``beta / dagger_rounds`` in the last); the teacher labels every state the student visits
  (``dagger_steps`` steps a round); the data of every round so far is kept;
* after each round the student (the run's actor) is fitted to all the data so far: ``epochs`` passes of
  mean squared error between its deterministic action and the teacher's, in the policy's normalised
  action space, Adam at ``learning_rate``;
* at the end the actor's action noise is set to ``std`` and PPO starts from those weights (the critic
  starts untrained).

The teacher is any policy spec that acts from the world state (`marl_evo.policies.registry`):
``oracle`` (privileged: it knows the pedestrians' future), ``predictive`` (it sees what the robot
sees and reads the crowd's history), ``mpc``, ``wp+mpc``. It sees each episode as drawn (its
``load_episodes`` hook) and acts on the true state and goal; the student sees its own observation (the
waypoint, with ``goal = "waypoint"``). Episodes are drawn by their own seed stream (a child of the run
seed) over the run's configs: with a curriculum, uniformly over its ranges (imitation is not scheduled;
PPO's episodes then follow the curriculum). The phase's environment steps count in the run's step
budget, as scoring steps do.

Every round is kept in ``RUN/imitation/``: the round's data (``round_K.npz``: the actor's fixed features
as float16, the teacher's actions), the student after it (``student_K.pt``, weights only) and a line of
``imitation.jsonl`` (steps, teacher share, episodes, their success and collisions, the fit's loss); a
stopped run resumes after its last finished round, with the same result as an uninterrupted one (the
student is always fitted to the float16 data as read back). ``student.pt`` beside them is the student
after the last round as a policy file (``marl-evo evaluate --policy RUN/imitation/student.pt``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from marl_evo.config import EnvConfig
from marl_evo.curriculum.simple import NoOptions, Uniform
from marl_evo.executors import progress_bar
from marl_evo.fields import check_int, check_number
from marl_evo.policies.registry import load as load_policy
from marl_evo.policies.registry import read_policy_file
from marl_evo.training.curriculum import curriculum_config
from marl_evo.training.slots import CurriculumSlots
from marl_evo.vec_env import CrowdVecEnv
from marl_evo.world.state import ROBOT

__all__ = ["TEACHER_KEYS", "imitation_steps", "normalised_actions", "resolve_teacher", "run_imitation"]

TEACHER_KEYS: dict[str, Any] = {
    "policy": "oracle",
    "bc_steps": 100_000,
    "dagger_rounds": 4,
    "dagger_steps": 50_000,
    "beta": 0.5,
    "epochs": 10,
    "batch_size": 512,
    "learning_rate": 1e-3,
    "std": 0.2,
}
"""The ``[teacher]`` table's keys and defaults."""
_TEACHER_HELP = {
    "policy": "the teacher's policy spec, one that acts from the world state (oracle, predictive, mpc, wp+mpc)",
    "bc_steps": "environment steps the teacher drives in the behaviour-cloning round (an integer >= 0)",
    "dagger_rounds": "DAgger rounds after it (an integer >= 0)",
    "dagger_steps": "environment steps per DAgger round (an integer >= 1)",
    "beta": "the teacher's share of the actions in the first DAgger round, falling linearly after (0-1)",
    "epochs": "passes over all the data after each round (an integer >= 1)",
    "batch_size": "samples per gradient step (an integer >= 1)",
    "learning_rate": "Adam's learning rate (a number > 0)",
    "std": "the actor's action noise for PPO after imitation (a number > 0)",
}
DIR_NAME = "imitation"
LOG_NAME = "imitation.jsonl"
SEED_SALT = 0x1A17
"""Mixed into the run seed for the imitation episodes' seed stream (apart from PPO's)."""


def resolve_teacher(source: str, data: Any) -> dict[str, Any]:
    """The ``[teacher]`` table checked and with every default; a ValueError names the bad field."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: [teacher] must be a table, got {type(data).__name__}")
    unknown = [k for k in data if k not in TEACHER_KEYS]
    if unknown:
        raise ValueError(f"{source}: [teacher] has unknown key(s) {unknown}; allowed keys: "
                         + "; ".join(f"{k}: {v}" for k, v in _TEACHER_HELP.items()))
    out = {**TEACHER_KEYS, **dict(data)}
    for key, low in (("bc_steps", 0), ("dagger_rounds", 0), ("dagger_steps", 1), ("epochs", 1), ("batch_size", 1)):
        check_int(source, f"teacher.{key}", out[key], low, sep=": ")
    for key, low, high in (("beta", 0.0, 1.0), ("learning_rate", 0.0, 1.0), ("std", 0.0, 10.0)):
        out[key] = check_number(source, f"teacher.{key}", out[key], low, high, low_open=key != "beta", sep=": ")
    if out["bc_steps"] == 0 and out["dagger_rounds"] == 0:
        raise ValueError(f"{source}: [teacher] with bc_steps = 0 and dagger_rounds = 0 imitates nothing")

    spec = out["policy"]
    try:
        policy = load_policy(str(spec))
    except ValueError as exc:
        raise ValueError(f"{source}: teacher.policy: {exc}") from None
    if policy.observation is not None:
        raise ValueError(f"{source}: teacher.policy = {spec!r} acts from observations; a teacher must act from "
                         "the world state (oracle, predictive, mpc, wp+mpc)")
    return out


def _round_steps(config: Mapping[str, Any]) -> list[int]:
    """Environment steps of each round (whole batch steps: a multiple of ``num_envs``)."""
    t, e = config["teacher"], int(config["num_envs"])
    steps = ([t["bc_steps"]] if t["bc_steps"] else []) + [t["dagger_steps"]] * t["dagger_rounds"]
    return [-(-s // e) * e for s in steps]


def imitation_steps(config: Mapping[str, Any], rounds: int | None = None) -> int:
    """Environment steps of the first ``rounds`` rounds of the config's imitation (all: None; 0 without
    a ``[teacher]``)."""
    if not config.get("teacher"):
        return 0
    steps = _round_steps(config)
    return int(sum(steps if rounds is None else steps[:rounds]))


def _betas(config: Mapping[str, Any]) -> list[float]:
    """The teacher's share of the actions in each round."""
    t = config["teacher"]
    r = t["dagger_rounds"]
    dagger = [t["beta"] * (r - k) / r for k in range(r)]
    return ([1.0] if t["bc_steps"] else []) + dagger


def normalised_actions(actions: np.ndarray, kind: str, v_max: np.ndarray, max_turn: np.ndarray) -> np.ndarray:
    """(speed, heading change) [M, 2] -> the policy's raw actions [M, 2] in [-1, 1]^2 (the inverse of
    `marl_evo.policies.rsl_models.decode_continuous`, clipped)."""
    if kind != "continuous":
        raise ValueError(f"imitation needs continuous actions, not {kind!r}")
    a = np.asarray(actions, dtype=np.float64)
    speed = 2.0 * a[:, 0] / np.maximum(np.asarray(v_max, dtype=np.float64), 1e-9) - 1.0
    turn = a[:, 1] / np.maximum(np.asarray(max_turn, dtype=np.float64), 1e-9)
    return np.clip(np.stack([speed, turn], axis=1), -1.0, 1.0)


def _imitation_env(config: Mapping[str, Any], round_index: int) -> Any:
    """Round ``round_index``'s environment: the run's configs (a curriculum's ranges drawn uniformly), a
    seed stream of its own (from the run seed and the round), no prefetching. Each round starts fresh,
    so a resumed phase draws the same episodes as an uninterrupted one."""
    seed = np.random.SeedSequence([int(config["seed"]), SEED_SALT, int(round_index)])

    curriculum = None
    if config.get("curriculum"):
        ranges = curriculum_config(config).ranges
        curriculum = Uniform(NoOptions(), ranges, seed.spawn(1)[0])
        curriculum.update(0, None)
    env = CrowdVecEnv(
        EnvConfig.from_dict(config["env"]), config["num_envs"], seed=int(seed.generate_state(1)[0]),
        observation=config["observation"], actions=config["actions"], learn_pedestrians=False,
        map_pool=config["map_pool"] or None, prefetch=False, goal=config.get("goal", "goal"),
        slots=None if curriculum is None else CurriculumSlots(curriculum),
    )
    if curriculum is not None:
        env.reset()
    return env


def _input_key(actor: Any, group: str) -> str:
    """Where the actor reads its input: its fixed features' key, or its observation group."""
    return actor.feature_key if hasattr(actor, "feature_key") else group


def _inputs(actor: Any, obs: TensorDict, key: str) -> torch.Tensor:
    with torch.no_grad():
        return actor.featurize(obs) if hasattr(actor, "feature_key") else obs[key]


def _collect(env: Any, actor: Any, teacher: Any, key: str, steps: int, beta: float, rng: np.random.Generator,
             progress: Any) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """``steps`` environment steps with the mixture (teacher with probability ``beta`` per environment and
    step, else the student): the actor's inputs and the teacher's normalised actions on every state."""
    sim = env.sim
    e = sim.num_envs
    seen: list[Any] = [None] * e
    inputs, labels = [], []
    outcomes = {"episodes": 0, "success": 0.0, "collision": 0.0}
    mask = np.zeros((e, sim.num_agents), bool)
    for _ in range(steps // e):
        fresh = np.array([sim.scenarios[k] is not seen[k] for k in range(e)])
        if fresh.any():
            envs = np.flatnonzero(fresh)
            teacher.load_episodes(sim.state, envs, [sim.scenarios[k] for k in envs])
            for k in envs:
                seen[k] = sim.scenarios[k]
        if mask.shape[1] != sim.num_agents:
            mask = np.zeros((e, sim.num_agents), bool)
        mask[:, ROBOT] = True
        s = sim.state
        taught = teacher.act(s, mask, None)[:, ROBOT]
        target = normalised_actions(taught, env.actions, s.v_max[:, ROBOT], s.max_turn[:, ROBOT])
        obs = env.get_observations()
        x = _inputs(actor, obs, key)
        with torch.no_grad():
            own = actor(TensorDict({key: x}, batch_size=[e])).numpy().astype(np.float64)
        use_teacher = rng.random(e) < beta
        act = np.where(use_teacher[:, None], target, own)
        inputs.append(x.numpy().astype(np.float16))
        labels.append(target.astype(np.float32))
        _, _, _, extras = env.step(torch.from_numpy(act.astype(np.float32)))
        log = extras.get("log") or {}
        if "Episode/success" in log:
            outcomes["episodes"] += len(log["Episode/success"])
            outcomes["success"] += float(log["Episode/success"].sum())
            outcomes["collision"] += float(log["Episode/collision"].sum())
        progress(e)
    n = max(outcomes["episodes"], 1)
    stats = {"episodes": outcomes["episodes"], "success": outcomes["success"] / n, "collision": outcomes["collision"] / n}
    return np.concatenate(inputs), np.concatenate(labels), stats


def _fit(actor: Any, key: str, inputs: np.ndarray, labels: np.ndarray, teacher: Mapping[str, Any],
         seed: int) -> float:
    """``epochs`` passes of mean squared error on all the data; the last pass's mean loss."""
    x = torch.from_numpy(inputs.astype(np.float32))
    y = torch.from_numpy(labels)
    params = [p for n, p in actor.named_parameters() if "distribution" not in n and "std" not in n]
    opt = torch.optim.Adam(params, lr=teacher["learning_rate"])
    gen = torch.Generator().manual_seed(int(seed))
    b = int(teacher["batch_size"])
    actor.train()
    loss_sum = 0.0
    for _ in range(int(teacher["epochs"])):
        order = torch.randperm(len(x), generator=gen)
        loss_sum, batches = 0.0, 0
        for start in range(0, len(x), b):
            idx = order[start:start + b]
            out = actor(TensorDict({key: x[idx]}, batch_size=[len(idx)]))
            loss = torch.mean((out - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach())
            batches += 1
        loss_sum /= max(batches, 1)
    actor.eval()
    return loss_sum


def _set_std(actor: Any, std: float) -> None:
    dist = getattr(actor, "distribution", None)
    with torch.no_grad():
        if hasattr(dist, "log_std_param"):
            dist.log_std_param.fill_(float(np.log(std)))
        elif hasattr(dist, "std_param"):
            dist.std_param.fill_(float(std))


def _save_atomic(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def run_imitation(config: Mapping[str, Any], run_dir: Path, actor: Any, meta: Mapping[str, Any], stream: Any,
                  quiet: bool = False) -> int:
    """Run (or resume) the config's imitation on ``actor`` in place; returns its environment steps.
    ``meta`` is the run's policy description (for ``student.pt``)."""
    teacher_cfg = config["teacher"]
    folder = Path(run_dir) / DIR_NAME
    folder.mkdir(parents=True, exist_ok=True)
    steps, betas = _round_steps(config), _betas(config)
    key = _input_key(actor, str(config["runner"]["obs_groups"]["actor"][0]))
    done = 0
    while done < len(steps) and (folder / f"student_{done}.pt").is_file() and (folder / f"round_{done}.npz").is_file():
        done += 1
    if done:
        actor.load_state_dict(torch.load(folder / f"student_{done - 1}.pt", weights_only=True))
    log_path = folder / LOG_NAME
    lines = log_path.read_text(encoding="utf-8").splitlines()[:done] if log_path.is_file() else []
    log_path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    if done < len(steps):
        teacher = load_policy(str(teacher_cfg["policy"]), None).as_controller()
        data = [np.load(folder / f"round_{k}.npz") for k in range(done)]
        inputs = [d["inputs"] for d in data]
        labels = [d["labels"] for d in data]
        for k in range(done, len(steps)):
            what = "behaviour cloning" if k == 0 and teacher_cfg["bc_steps"] else f"DAgger round {k}"
            env = _imitation_env(config, k)
            bar = progress_bar(not quiet, steps[k], 0, f"imitation, {what} ({teacher_cfg['policy']})", "step")
            try:
                rng = np.random.default_rng([int(config["seed"]), SEED_SALT, k])
                x, y, stats = _collect(env, actor, teacher, key, steps[k], betas[k], rng, bar.update)
            finally:
                bar.close()
                env.close()
            tmp = folder / f"round_{k}.tmp.npz"
            np.savez(tmp, inputs=x, labels=y)
            os.replace(tmp, folder / f"round_{k}.npz")
            inputs.append(x)
            labels.append(y)
            loss = _fit(actor, key, np.concatenate(inputs), np.concatenate(labels), teacher_cfg,
                        seed=int(config["seed"]) * 1000 + k)
            _save_atomic(actor.state_dict(), folder / f"student_{k}.pt")
            record = {"round": k, "steps": steps[k], "teacher_share": betas[k],
                      "samples": int(sum(map(len, inputs))), "loss": loss, **stats}
            with log_path.open("a", encoding="utf-8") as f:
                f.write(json.dumps(record) + "\n")
            if not quiet:
                print(f"imitation, {what}: teacher share {betas[k]:.2f}, {stats['episodes']} episodes, success "
                      f"{stats['success']:.3f}, collision {stats['collision']:.3f}, fit loss {loss:.4f}",
                      file=stream, flush=True)
    _set_std(actor, teacher_cfg["std"])
    _save_atomic({"policy": {**dict(meta), "imitation_rounds": len(steps), "environment_steps": imitation_steps(config)},
                  "actor_state_dict": actor.state_dict()}, folder / "student.pt")
    return imitation_steps(config)


def start_steps(config: Mapping[str, Any]) -> int:
    """Environment steps that made the run's starting weights: its own imitation's, or those that the
    policy file named by ``init`` records (``environment_steps``; 0 where it records none)."""
    if config.get("init"):
        meta, _ = read_policy_file(Path(config["init"]), str(config["init"]))
        return int(meta.get("environment_steps", 0))
    return imitation_steps(config)


def load_start(config: Mapping[str, Any], actor: Any) -> None:
    """Load the actor weights of the policy file named by ``init`` into ``actor`` (a one-line error when
    the file's model is not the config's)."""
    meta, state = read_policy_file(Path(config["init"]), str(config["init"]))
    try:
        actor.load_state_dict(state)
    except RuntimeError as exc:
        first = str(exc).splitlines()[1].strip() if len(str(exc).splitlines()) > 1 else str(exc)
        raise ValueError(f"init = {config['init']!r}: its actor does not fit this config's [actor] ({first})") from None

