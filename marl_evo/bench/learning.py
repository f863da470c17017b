"""Learning speed: PPO end to end on `CrowdVecEnv` (collection + update), and the learner alone.

Both use the from-scratch model on the "full" observation of the GA3C-CADRL home setting
(`envs/ga3c_open_arena.toml` values) and the default PPO settings of ``policies/ppo_open_arena.toml``;
"learner alone" times ``PPO.update`` on the very batch the end-to-end run collected, so the
difference between the two is the environment side (stepping, observing, resetting episodes, acting),
shown as its own rate: the environment costs less than the learner when that rate is the higher one.
The end-to-end run is timed with scenarios prefetched in a worker process (what ``marl-evo train``
does) and without.

Feature-cache rows (`feature_cache_rows`): the learner alone (``PPO.update`` on one collected batch) of
the shipped model, the actor and critic tables of ``policies/ppo_open_arena.toml`` (lidar sectors,
closest approaches and the velocity-obstacle map) on its env and PPO settings, with the model's fixed
features cached in the batch's observations (`marl_evo.training.features.FeatureCache`, what training
does) and computed in every forward pass; the two alternate on the same batch, and their ratio.

As-trained rows (`as_trained_rows`, in the full run): the shipped navigator's PPO phase exactly as
``marl-evo train policies/ppo_rooms.toml`` runs it (its uniform curriculum: a new config and map almost
every episode; the navigator's waypoints), end to end over its learner alone, with the upcoming
scenarios drawn in the prefetcher's worker and in the loop.

Curriculum rows (`curriculum_rows`, in the full run): the same PPO loop as ``marl-evo train`` with each
shipped curriculum (curricula/NAME.toml, unchanged) on the paper's training ranges (their fixed
parameters: rooms, 28 m arena, 360-beam lidar), against plain training on the ranges' moderate config
at the same settings (scenarios drawn in the loop, as with a curriculum), and, for a curriculum that ran
one config throughout (fixed_hardest; ECT before its first step), against plain training on that
config, the like-for-like comparison. For each: end-to-end
samples/s (training samples over the timed iterations' wall time, scoring included), the curriculum's
own cost (propose, observe, update and the policy copy, scoring episodes excluded) as a share of that
time, and the scoring episodes' environment steps (the first update's and the timed iterations'),
reported apart.
"""

from __future__ import annotations

import contextlib
import io
import time
from pathlib import Path

import torch

from marl_evo.config import EnvConfig, paper_ranges
from marl_evo.training import (
    default_models,
    load_training_config,
    policy_meta,
    resolve_training_config,
    runner_class,
    train_cfg,
)
from marl_evo.training.curriculum import CurriculumTraining
from marl_evo.training.features import FeatureCache
from marl_evo.training.run import build_env
from marl_evo.vec_env import CrowdVecEnv

Row = tuple[str, float, str]

ARENA = EnvConfig(
    map_family="empty", arena_size=12.0, room_number=0, pedestrian_number=10, pedestrian_speed=1.0,
    pedestrian_speed_spread=0.0, pedestrian_policy=0.0, goal_distance_min=8.0, goal_distance_max=10.0,
    reward={"progress_weight": 0.2},
)


def ppo_runner(num_envs: int, steps: int, observation: str = "full", actions: str = "continuous", checkpoint=None,
            prefetch: bool = True):
    from rsl_rl.runners import OnPolicyRunner

    env = CrowdVecEnv(ARENA, num_envs, seed=0, observation=observation, actions=actions, map_pool=8, prefetch=prefetch)
    actor, critic = default_models(observation, actions)
    if checkpoint is not None:
        actor["checkpoint"] = critic["checkpoint"] = checkpoint
    cfg = {
        "num_steps_per_env": steps,
        "save_interval": 1000,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 5, "num_mini_batches": 4},
        "actor": actor,
        "critic": critic,
    }
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    return runner


def time_learn(runner, iterations: int) -> float:
    """Seconds for ``iterations`` of ``runner.learn`` after a warm-up iteration; an overlapped runner's
    update in flight (`marl_evo.training.overlap`) is waited for at both ends."""
    wait = getattr(runner, "wait_update", lambda: 0.0)
    with contextlib.redirect_stdout(io.StringIO()):
        runner.learn(1)  # warm-up: map building, first allocations
        if runner.env.prefetcher is not None:  # and the worker started (in a long run it is ahead all along)
            runner.env.prefetcher.wait(timeout=60)
        wait()
        t0 = time.perf_counter()
        runner.learn(iterations)
        wait()
    return time.perf_counter() - t0


def _time_update(runner, repeats: int) -> float:
    alg = runner.alg
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        alg.update()  # the storage keeps the last rollout: every update sees the same batch
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


class _Timed:
    """Wraps a callable (or a scorer) and adds the seconds spent in it to ``self.seconds``."""

    def __init__(self, fn, keep: bool = False) -> None:
        self.fn = fn
        self.seconds = 0.0
        self.keep = keep
        self.results: list = []  # what the calls returned, flattened (with ``keep``)

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            out = self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0
        if self.keep:
            self.results.extend(out)
        return out

    def set_policy(self, policy) -> None:
        self.fn.set_policy(policy)


def curriculum_run(curriculum: str | None, env: dict, num_envs: int, steps: int, iterations: int) -> dict:
    """One timed run of the training loop (a warm-up iteration first, the curriculum's first update
    before it); the seconds of the timed iterations, the curriculum's own and the scoring ones."""
    import tempfile

    cfg = {
        "seed": 0, "num_envs": num_envs, "iterations": iterations + 1, "map_pool": 8, "prefetch": False,
        "env": env, "runner": {"num_steps_per_env": steps, "save_interval": 1000},
        "algorithm": {"num_learning_epochs": 5, "num_mini_batches": 4},
    }
    if curriculum is not None:
        cfg["curriculum"] = curriculum
    resolved = resolve_training_config(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        course = CurriculumTraining(resolved, Path(tmp)) if curriculum is not None else None
        timers = []
        if course is not None:
            cur = course.curriculum
            for name in ("propose", "observe"):
                timers.append(_Timed(getattr(cur, name), keep=name == "propose"))
                setattr(cur, name, timers[-1])
            timers.append(_Timed(course._update))
            course._update = timers[-1]
            course.scorer = scorer = _Timed(course.scorer)
        torch.manual_seed(0)
        venv = build_env(resolved, course.curriculum if course else None)
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                runner = runner_class()(venv, train_cfg(resolved), log_dir=None, device="cpu")
                runner.policy = policy_meta(resolved, venv)
                if course is not None:
                    course.start(runner, venv, 0)
                    runner.iteration_callbacks.append(course.after_iteration)
                runner.learn(1)
                first_scoring = course.scoring_steps if course else 0
                for t in timers:
                    t.seconds = 0.0
                if course is not None:
                    scorer.seconds = 0.0
                t0 = time.perf_counter()
                runner.learn(iterations)
                elapsed = time.perf_counter() - t0
        finally:
            venv.close()
    own = sum(t.seconds for t in timers) - (scorer.seconds if course else 0.0)
    proposed = {p.config for t in timers[:1] for p in t.results} if course else set()
    return {"elapsed": elapsed, "samples": iterations * num_envs * steps, "own": own,
            "scoring_s": scorer.seconds if course else 0.0, "first_scoring": first_scoring,
            "scoring": (course.scoring_steps if course else 0), "configs": proposed}


def curriculum_rows(quick: bool = False, *, curricula: dict[str, str] | None = None, env: dict | None = None,
                    num_envs: int | None = None, steps: int | None = None, iterations: int | None = None) -> list[Row]:
    """The curriculum rows (module docstring). ``curricula`` (name -> curriculum TOML; default: the
    shipped files), ``env`` (the fixed parameters; default: the paper ranges') and the sizes may be
    given, e.g. to test the rows at tiny sizes."""
    root = Path(__file__).resolve().parents[2] / "curricula"
    names = ("uniform", "fixed_hardest", "ect", "population", "learnability")
    curricula = curricula or {n: str(root / f"{n}.toml") for n in names}
    ranges = paper_ranges()
    fixed = env if env is not None else ranges.base.to_dict()
    plain_env = {**fixed, **ranges.moderate().variables()}
    num_envs = num_envs or (16 if quick else 64)
    steps = steps or (16 if quick else 32)
    iterations = iterations or (2 if quick else 5)
    size = f"{num_envs} envs x {steps} steps"
    plain = curriculum_run(None, plain_env, num_envs, steps, iterations)
    plain_rate = plain["samples"] / plain["elapsed"]
    out: list[Row] = [(f"PPO end to end, paper ranges' moderate config, no curriculum, {size}, scenarios in the loop",
                       plain_rate, "samples/s")]
    for name, path in curricula.items():
        r = curriculum_run(path, fixed, num_envs, steps, iterations)
        rate = r["samples"] / r["elapsed"]
        versus = f"{rate / plain_rate:.0%} of plain on the moderate config"
        if len(r["configs"]) == 1:  # one config throughout (fixed_hardest; ECT's first stage): plain on it too
            config = next(iter(r["configs"]))
            same = curriculum_run(None, {**fixed, **config.variables()}, num_envs, steps, iterations)
            same_rate = same["samples"] / same["elapsed"]
            out.append((f"PPO end to end, no curriculum, {name}'s one config, {size}", same_rate, "samples/s"))
            versus = f"{rate / same_rate:.0%} of plain on the same config"
        out.append((f"PPO end to end, curriculum {name}, paper ranges, {size} ({versus})", rate, "samples/s"))
        out.append((f"curriculum {name}: own cost (propose, observe, update; scoring apart)",
                    100 * r["own"] / r["elapsed"], "% of time"))
        scoring = (f"curriculum {name}: scoring episodes (first update {r['first_scoring']:,} steps; "
                   f"{r['scoring_s']:.1f} s in the timed iterations)")
        out.append((scoring, float(r["scoring"]), "steps"))
    return out


SHIPPED_CONFIG = Path(__file__).resolve().parents[2] / "policies" / "ppo_open_arena.toml"


def feature_cache_rows(quick: bool = False, *, config: str | Path = SHIPPED_CONFIG, num_envs: int | None = None,
                       steps: int | None = None, repeats: int | None = None) -> list[Row]:
    """The feature-cache rows (module docstring): a training config's learner alone with its model's fixed
    features cached per sample and computed in every pass (median of ``repeats`` updates each)."""
    num_envs = num_envs or (16 if quick else 64)
    steps = steps or (16 if quick else 32)
    repeats = repeats or (2 if quick else 5)
    resolved = load_training_config(config)
    resolved.update(num_envs=num_envs, map_pool=8, prefetch=False)
    resolved["runner"] = {**resolved["runner"], "num_steps_per_env": steps, "save_interval": 1000}
    torch.manual_seed(0)
    env = build_env(resolved)
    try:
        learner_env = FeatureCache.wrap(env, resolved)
        if not isinstance(learner_env, FeatureCache):
            raise ValueError(f"{config}: its models declare no fixed features to cache")  # noqa: TRY004
        with contextlib.redirect_stdout(io.StringIO()):
            runner = runner_class()(learner_env, train_cfg(resolved), log_dir=None, device="cpu")
            runner.learn(1)  # one batch collected (features kept with each sample) and a warm-up update
    finally:
        env.close()
    storage = runner.alg.storage
    cached = storage.observations
    computed = cached.exclude(*learner_env.featurizers)  # the same batch without the features
    times: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(repeats):
        for cache in (True, False):  # alternating: both see the same machine load
            storage.observations = cached if cache else computed
            t0 = time.perf_counter()
            runner.alg.update()
            times[cache].append(time.perf_counter() - t0)
    storage.observations = cached
    batch = num_envs * steps
    rate = {cache: batch / sorted(t)[len(t) // 2] for cache, t in times.items()}
    name = f"PPO learner alone, shipped model ({Path(config).name}), {batch}-sample batch"
    return [
        (f"{name}, fixed features cached per sample", rate[True], "samples/s"),
        (f"{name}, fixed features computed in every pass", rate[False], "samples/s"),
        ("shipped model's learner: features cached / computed in every pass", rate[True] / rate[False], "x"),
    ]


def _alternating_rates(runners: dict, iterations: int, batch: int, quick: bool) -> dict:
    """Per runner, (end-to-end samples/s, learner-alone samples/s), the best of a few rounds in which the
    runners take turns (so every one sees the same machine load)."""
    e2e: dict = {key: [] for key in runners}
    learner: dict = {key: [] for key in runners}
    for _ in range(2 if quick else 3):
        for key, runner in runners.items():
            e2e[key].append(time_learn(runner, iterations) / (iterations * batch))
            learner[key].append(_time_update(runner, 1 if quick else 3) / batch)
    return {key: (1 / min(e2e[key]), 1 / min(learner[key])) for key in runners}


def end_to_end_rows(quick: bool = False, *, config: str | Path = SHIPPED_CONFIG) -> list[Row]:
    """The shipped model's training end to end (collection + update, as ``marl-evo train`` runs it) over
    its learner alone, with the fixed features computed once per observation (the actor's ``policy`` and
    the critic's ``critic`` groups are the same observation) and once per group (the earlier way); the
    two alternate in one run."""
    num_envs, steps = (16, 16) if quick else (64, 32)
    iterations = 1 if quick else 3
    resolved = load_training_config(config)
    resolved.update(num_envs=num_envs, map_pool=8, prefetch=True)
    resolved["runner"] = {**resolved["runner"], "num_steps_per_env": steps, "save_interval": 100000}
    runners = {}
    for share in (True, False):
        torch.manual_seed(0)
        env = build_env(resolved)
        with contextlib.redirect_stdout(io.StringIO()):
            runners[share] = runner_class()(FeatureCache.wrap(env, resolved, share=share), train_cfg(resolved),
                                            log_dir=None, device="cpu")
    try:
        rates = _alternating_rates(runners, iterations, num_envs * steps, quick)
    finally:
        for runner in runners.values():
            runner.env.close()
    out: list[Row] = []
    for share in (True, False):
        how = "features once per observation" if share else "features once per group (before)"
        rate, alone = rates[share]
        out.append((f"PPO end to end, shipped model, {num_envs} envs x {steps} steps, {how}", rate, "samples/s"))
        out.append((f"shipped model: end to end / learner alone, {how}", rate / alone, "x"))
    return out


def overlap_rows(quick: bool = False, *, config: str | Path = SHIPPED_CONFIG) -> list[Row]:
    """The shipped model's training end to end with the update in a learner process, overlapped with the
    next rollout's collection (``overlap = true``, `marl_evo.training.overlap`), beside the serial loop
    (features once per observation in both, the config's torch threads) and over the serial runner's
    learner alone; the two loops alternate in one run."""
    from marl_evo.threads import current_threads, limit_threads, restore_threads
    from marl_evo.training.overlap import overlap_runner_class

    num_envs, steps = (16, 16) if quick else (64, 32)
    iterations = 2 if quick else 6
    resolved = load_training_config(config)
    resolved.update(num_envs=num_envs, map_pool=8, prefetch=True)
    resolved["runner"] = {**resolved["runner"], "num_steps_per_env": steps, "save_interval": 100000}
    before = current_threads()
    limit_threads(resolved["threads"])  # as `marl-evo train` runs it (the learner process: one thread too)
    runners = {}
    for overlap in (False, True):
        torch.manual_seed(0)
        env = build_env(resolved)
        cls = overlap_runner_class() if overlap else runner_class()
        with contextlib.redirect_stdout(io.StringIO()):
            runners[overlap] = cls(FeatureCache.wrap(env, resolved, share=True), train_cfg(resolved), log_dir=None,
                                   device="cpu")
    batch = num_envs * steps
    e2e: dict = {key: [] for key in runners}
    alone = []
    try:
        for _ in range(1 if quick else 3):
            for key, runner in runners.items():
                e2e[key].append(time_learn(runner, iterations) / (iterations * batch))
            alone.append(_time_update(runners[False], 1 if quick else 3) / batch)
    finally:
        runners[True].close_learner()
        for runner in runners.values():
            runner.env.close()
        restore_threads(before)
    learner = 1 / min(alone)
    serial, overlapped = 1 / min(e2e[False]), 1 / min(e2e[True])
    name = f"shipped model, {num_envs} envs x {steps} steps"
    return [
        (f"PPO end to end, {name}, serial loop (same run)", serial, "samples/s"),
        (f"PPO end to end, {name}, update overlapped in a learner process (overlap = true)", overlapped, "samples/s"),
        ("shipped model: end to end / learner alone, serial loop (same run)", serial / learner, "x"),
        ("shipped model: end to end / learner alone, update overlapped", overlapped / learner, "x"),
    ]


NAVIGATOR_CONFIG = Path(__file__).resolve().parents[2] / "policies" / "ppo_rooms.toml"
NAVIGATOR_POLICY = NAVIGATOR_CONFIG.with_suffix(".pt")


def as_trained_rows(quick: bool = False, *, config: str | Path = NAVIGATOR_CONFIG,
                    policy: str | Path | None = NAVIGATOR_POLICY) -> list[Row]:
    """The shipped navigator's PPO phase as ``marl-evo train`` runs it (``policies/ppo_rooms.toml``: its
    uniform curriculum, so a new config and map almost every episode, the navigator's waypoints in the
    observations, the config's threads), from the shipped policy's weights (so episodes last as long as
    they do late in the run), timed end to end with the upcoming episodes' scenarios drawn in the
    prefetcher's worker and in the loop (the two alternate in one run), each over its learner alone."""
    import tempfile

    from marl_evo.threads import current_threads, limit_threads, restore_threads
    from marl_evo.training.imitation import load_start

    num_envs, steps = (16, 16) if quick else (64, 32)
    iterations = 1 if quick else 3
    resolved = load_training_config(config)
    resolved.update(num_envs=num_envs)
    resolved["runner"] = {**resolved["runner"], "num_steps_per_env": steps, "save_interval": 100000}
    if policy is not None and Path(policy).is_file():
        resolved["init"] = str(policy)
    before = current_threads()
    limit_threads(resolved["threads"])
    runners, courses = {}, {}
    tmp = tempfile.TemporaryDirectory()
    try:
        for prefetch in (True, False):
            cfg = {**resolved, "prefetch": prefetch}
            courses[prefetch] = course = CurriculumTraining(cfg, Path(tmp.name) / str(prefetch))
            torch.manual_seed(0)
            env = build_env(cfg, course.curriculum)
            with contextlib.redirect_stdout(io.StringIO()):
                runner = runner_class()(FeatureCache.wrap(env, cfg, share=True), train_cfg(cfg), log_dir=None,
                                        device="cpu")
                runner.policy = policy_meta(cfg, env)
                if cfg.get("init"):
                    load_start(cfg, runner.alg.actor)
                course.start(runner, env, 0)
                runner.iteration_callbacks.append(course.after_iteration)
            runners[prefetch] = runner
        rates = _alternating_rates(runners, iterations, num_envs * steps, quick)
    finally:
        for runner in runners.values():
            runner.env.close()
        tmp.cleanup()
        restore_threads(before)
    out: list[Row] = []
    name = f"shipped navigator's training as run ({Path(config).name}: curriculum, waypoints), {num_envs} envs x {steps} steps"
    for prefetch in (True, False):
        how = "scenarios drawn in the worker" if prefetch else "scenarios drawn in the loop (before)"
        rate, alone = rates[prefetch]
        out.append((f"PPO end to end, {name}, {how}", rate, "samples/s"))
        out.append((f"{name}: end to end / learner alone, {how}", rate / alone, "x"))
    return out


def rows(quick: bool = False) -> list[Row]:
    num_envs, steps = (16, 16) if quick else (64, 32)
    iterations = 2 if quick else 5
    batch = num_envs * steps
    out: list[Row] = []
    per_sample = {}
    for prefetch in (True, False):
        torch.manual_seed(0)
        runner = ppo_runner(num_envs, steps, prefetch=prefetch)
        try:
            elapsed = time_learn(runner, iterations)
            if not prefetch:
                update = _time_update(runner, 2 if quick else 5)
        finally:
            runner.env.close()
        per_sample[prefetch] = elapsed / (iterations * batch)
        how = "scenarios prefetched in a worker" if prefetch else "scenarios drawn in the loop"
        out.append((f"PPO end to end, full obs, {num_envs} envs x {steps} steps, {how}", 1 / per_sample[prefetch], "samples/s"))
    learner = update / batch
    out.append((f"PPO learner alone (5 epochs x 4 minibatches), same {batch}-sample batch", 1 / learner, "samples/s"))
    for prefetch in (True, False):
        env_cost = per_sample[prefetch] - learner  # collection: stepping, observing, resets, acting
        label = "prefetched" if prefetch else "in the loop"
        out.append((f"environment side alone (end to end minus learner), scenarios {label}",
                    1 / env_cost if env_cost > 0 else float("inf"), "samples/s"))
    out.extend(feature_cache_rows(quick))
    out.extend(end_to_end_rows(quick))
    out.extend(overlap_rows(quick))
    if not quick:  # each curriculum's first update scores configs: tens of seconds, not a quick figure
        out.extend(as_trained_rows())  # (its 360-beam rooms and first update take seconds too)
        out.extend(curriculum_rows())
    return out


if __name__ == "__main__":  # pragma: no cover
    for name, value, unit in rows(quick=True):
        print(f"{name}: {value:,.0f} {unit}")
