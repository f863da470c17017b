"""``marl-evo evaluate``: batched seeded rollouts of a policy, with success, collisions and PerfScore."""

from __future__ import annotations

import argparse
import json
import time

from marl_evo.commands.common import add_executor_arguments, check_executor_arguments
from marl_evo.config import EnvConfig
from marl_evo.plain_json import json_safe
from marl_evo.threads import limit_threads


def cmd_evaluate(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.evaluation.evaluate_report import evaluation_report, report_markdown, save_trajectories
    from marl_evo.evaluation.plan import EvalPoint, Protocol, check_points, run_plan
    from marl_evo.evaluation.rollout import format_summary, run_seeds

    if args.set is not None:
        config_files, configs = _set_configs(args)
    else:
        config_files = args.config or [None]
        configs = [EnvConfig() if path is None else EnvConfig.from_toml(path) for path in config_files]
    if args.episodes < 1:
        raise ValueError(f"--episodes {args.episodes}: expected a positive integer")
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: expected a non-negative integer")
    if args.num_envs < 1:
        raise ValueError(f"--num-envs {args.num_envs}: expected a positive integer")
    if args.maps is not None and args.map_pool is not None:
        raise ValueError("give --maps (episode k on map k mod M) or --map-pool (random draws), not both")

    check_executor_arguments(args)
    if args.ceiling and args.pedestrian_policy is not None:
        raise ValueError(f"--ceiling needs the config's scripted walkers: --pedestrian-policy "
                         f"{args.pedestrian_policy} drives pedestrians that may react to the robot, so their "
                         "future and the ceiling are not fixed")
    limit_threads(args.threads)
    end_on_collision = args.episode_end == "collision"
    protocol = Protocol(episodes=args.episodes, maps=args.maps, seed=args.seed, end_on_collision=end_on_collision,
                        num_envs=args.num_envs, map_pool=args.map_pool)
    points = [EvalPoint(f"config{i}", c, args.policy, args.pedestrian_policy) for i, c in enumerate(configs)]
    check_points(points)  # bad specs fail here, before any episode runs
    t0 = time.perf_counter()
    if args.trajectories:  # recorded in this process: trajectories do not travel through the chunk store
        records = {}
        for point in points:
            seeds = list(range(args.seed, args.seed + args.episodes))
            maps = None if args.maps is None else [k % args.maps for k in range(args.episodes)]
            records[point.key] = run_seeds(
                point.config, point.robot, seeds, map_indices=maps, pedestrian_policy=point.pedestrians,
                num_envs=args.num_envs, map_pool=args.map_pool, end_on_collision=end_on_collision,
                record_trajectories=True,
            )
        save_trajectories(args.trajectories, points, records)
    else:
        records = run_plan(points, protocol, executor=args.executor, workers=args.workers, address=args.address,
                           out_dir=args.out, progress=not args.no_progress and args.episodes * len(points) >= 500)
    wall = time.perf_counter() - t0
    report, runs = evaluation_report(
        args.policy, args.pedestrian_policy, points, config_files, records, first_seed=args.seed,
        episodes=args.episodes, maps=args.maps, map_pool=args.map_pool, end_on_collision=end_on_collision,
        wall_time_s=wall, ceiling=args.ceiling, ceiling_cache=args.ceiling_cache)
    if args.set is not None:
        report["set"] = args.set
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(json_safe(report), fh, indent=1)
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(report_markdown(report, runs))
    who = f"{args.policy}" + ("" if args.pedestrian_policy is None else f" among pedestrians driven by {args.pedestrian_policy}")
    print(f"{who}: seeds {args.seed}..{args.seed + args.episodes - 1}, {len(runs)} config(s), {wall:.1f} s")
    if len(runs) > 1:
        for run in runs:
            s = run["summary"]
            print(f"  {run['config_file']}: success {100 * s['success']['rate']:.1f}%, "
                  f"PerfScore {s['perfscore']['mean']:.3f}")
        print("all configs:")
    print(format_summary(report["summary"]))
    shown = [] if not args.ceiling else (runs if len(runs) == 1 else [{"config_file": "all configs", **report}])
    for run in shown:
        c = run["ceiling"]
        print(f"ceiling ({run['config_file'] or 'built-in defaults'}): {100 * c['ceiling']:.1f}% solvable "
              f"(certified; at most {100 * c['ceiling_proven']:.1f}%); success {100 * c['success']:.1f}% = "
              f"{c['of_ceiling']:.2f} of the ceiling; {100 * c['success_on_solvable']:.1f}% of the solvable "
              "episodes solved")
    for path in (args.json, args.markdown, args.trajectories):
        if path:
            print(f"wrote {path}")
    return 0


def _set_configs(args: argparse.Namespace):
    """``--set STUDY_TOML:NAME``: the configs (named as in the study) and episode seeds of a study's set;
    they replace --config, --episodes and --seed."""
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.study.config import load_study
    from marl_evo.study.sets import evaluation_sets

    path, _, name = args.set.rpartition(":")
    if not path or not name:
        raise ValueError(f"--set {args.set}: expected STUDY_TOML:NAME, e.g. curricula/study.toml:uniform")
    if args.config:
        raise ValueError("give --set or --config, not both")
    validation, tests = evaluation_sets(load_study(path))
    sets = {s.name: s for s in (validation, *tests)}
    if name not in sets:
        raise ValueError(f"--set {args.set}: the study has no set {name!r}; expected one of {sorted(sets)}")
    chosen = sets[name]
    args.episodes, args.seed = len(chosen.seeds), chosen.seeds[0]
    return [n for n, _ in chosen.configs], [c for _, c in chosen.configs]


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "evaluate",
        help="evaluate a policy over seeded episodes (success, collisions, PerfScore, 95%% intervals)",
        description="Run the policy over episodes with seeds SEED..SEED+N-1 (batched; the results do not "
        "depend on --num-envs). Collisions are counted as events and do not end an episode (--episode-end "
        "collision ends them). A policy is a controller name (straight, mpc, predictive, oracle, ...), "
        "ga3c-cadrl:PATH_PREFIX, or a run folder / .pt checkpoint of `marl-evo train`; wp+SPEC drives any "
        "of them to the waypoints of the hierarchical navigator (e.g. wp+mpc, wp+policies/ppo_rooms.pt); "
        "wp+guard+ and wp+crowd+ add its wall guard (no step into a wall of the lidar scan) and crowd guard "
        "(an action predicted to run into another agent is replaced), e.g. wp+guard+crowd+policies/ppo_rooms.pt.",
    )
    p.add_argument("--policy", required=True,
                   help="the robot's policy spec, e.g. mpc, wp+mpc, wp+policies/ppo_rooms.pt, ga3c-cadrl:PREFIX")
    p.add_argument("--config", default=None, action="append",
                   help="EnvConfig TOML; repeat for several configs, each evaluated on the same seeds "
                   "(default: the built-in defaults)")
    p.add_argument("--episodes", type=int, default=100, help="number of episodes (default: 100)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default: 0)")
    p.add_argument("--json", default=None, help="write the full report (summary and every episode) here")
    p.add_argument("--pedestrian-policy", default=None,
                   help="drive every pedestrian with this policy spec, each walking to a goal of its own "
                   "(default: the config's scripted walkers)")
    p.add_argument("--num-envs", type=int, default=16, help="episodes run side by side (default: 16)")
    p.add_argument("--map-pool", type=int, default=None, help="draw maps from this many cached maps "
                   "(default: every episode its own map)")
    p.add_argument("--threads", type=int, default=1, help="torch and numba threads (default: 1)")
    p.add_argument("--maps", type=int, default=None,
                   help="episode k runs on map k mod MAPS of its config (default: see --map-pool)")
    p.add_argument("--episode-end", choices=("time", "collision"), default="time",
                   help="time: count collisions and go on to the goal or the time limit (default); collision: "
                   "end at the first collision, as training does")
    p.add_argument("--markdown", default=None, help="write a Markdown summary here")
    p.add_argument("--trajectories", default=None,
                   help="record every agent's trajectory and write them to this .npz (runs in this process)")
    p.add_argument("--out", default=None, help="keep finished chunks in this folder, so that a rerun resumes")
    p.add_argument("--set", default=None,
                   help="STUDY_TOML:NAME: the configs and episode seeds of one of a study's sets (validation, "
                   "uniform, hardest, out_of_range), instead of --config/--episodes/--seed")
    p.add_argument("--ceiling", action="store_true",
                   help="also decide which of the same episodes can be solved at all (as `marl-evo ceiling`): "
                   "the success rate beside the ceiling and as a fraction of it, and 'solvable' per episode")
    p.add_argument("--ceiling-cache", default=None,
                   help="folder of kept ceilings (default: as `marl-evo ceiling`)")
    add_executor_arguments(
        p, workers=0, why="not the CPU count as in sensitivity and matrix: one policy on one set is usually too few "
        "episodes to repay each worker's start (importing torch and loading the policy, a few seconds)")
    p.set_defaults(func=cmd_evaluate)
    return p
