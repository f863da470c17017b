"""The ``marl-evo`` command line: maps, episodes, benchmarks (and, as they land, training and evaluation)."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from marl_evo.bench import format_table, run
from marl_evo.commands.common import FILE_OPTIONS, FILE_OUTPUTS, check_output_path
from marl_evo.config import EnvConfig, VariableRanges, load_toml, paper_ranges
from marl_evo.controllers import make_controller
from marl_evo.maps import generate_map
from marl_evo.render.episode import EpisodeRecorder
from marl_evo.render.maps import save_gallery, save_map_png
from marl_evo.simulation import CrowdSimulation
from marl_evo.threads import limit_threads


def _config(path: str | None) -> EnvConfig:
    """An EnvConfig TOML, or a ranges TOML (whose moderate config is used)."""
    if path is None:
        return EnvConfig()

    if "ranges" in load_toml(path):
        print(f"{path} holds variable ranges: using their moderate config", file=sys.stderr)
        return VariableRanges.from_toml(path).moderate()
    return EnvConfig.from_toml(path)


def cmd_maps(args: argparse.Namespace) -> int:
    ranges = paper_ranges() if args.ranges is None else VariableRanges.from_toml(args.ranges)
    out = save_gallery(args.out, ranges, seed=args.seed, n=args.n)
    print(f"wrote {out}")
    return 0


def cmd_map(args: argparse.Namespace) -> int:
    config = _config(args.config)
    world_map = generate_map(config, args.seed)
    title = f"{config.map_family}, seed {args.seed}: " + ", ".join(f"{k}={v}" for k, v in list(config.variables().items())[:4])
    out = save_map_png(world_map, args.out, title=title)
    print(f"wrote {out} ({len(world_map.walls)} wall segments)")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    config = _config(args.config).replace(end_on_collision=False)  # as in evaluation: collisions go on
    if args.robot == "random":
        sim = CrowdSimulation(config)
    else:
        sim = CrowdSimulation(config, controllers={args.robot: make_controller(args.robot)}, robot_controller=args.robot)
    sim.reset([args.seed])
    recorder = EpisodeRecorder(sim, size=args.size)
    rng = np.random.default_rng(args.seed)
    steps = min(args.steps, config.max_steps)
    for _ in range(steps):
        actions = np.zeros((1, sim.num_agents, 2))
        if args.robot == "random":
            actions[0, 0] = [rng.uniform(0, config.robot_speed), rng.uniform(-config.robot_max_turn, config.robot_max_turn)]
        result = sim.step(actions)
        recorder.record()
        if result.done[0, 0]:
            break
    out = recorder.save_gif(args.out, fps=round(1 / config.dt))
    print(f"wrote {out} ({len(recorder.frames)} frames)")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    sections = None if args.only is None else [s.strip() for s in args.only.split(",") if s.strip()]
    if args.threads > 0:
        limit_threads(args.threads)
    rows = run(sections, quick=args.quick)
    print(format_table(rows))
    return 0


COMMAND_MODULES = (
    "marl_evo.commands.train",
    "marl_evo.commands.evaluate",
    "marl_evo.commands.ceiling",
    "marl_evo.commands.compare",
    "marl_evo.commands.breakdown",
    "marl_evo.commands.sensitivity",
    "marl_evo.commands.matrix",
    "marl_evo.commands.demo",
    "marl_evo.commands.curriculum_plot",
    "marl_evo.commands.experiment",
    "marl_evo.commands.study",
)
"""Sub-commands that live in modules of their own (each exposes ``add_parser(subparsers)``)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="marl-evo",
        description="Crowd-navigation environments, PerfScore evaluation and evolutionary curriculum training "
        "(after 'Evolutionary Curriculum Training for DRL-Based Navigation Systems').",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("maps", help="write a gallery of generated maps: each map variable swept over its range",
                       description="Write the paper's map-comparison figure: one row per map variable (room number, "
                       "room size, corridor width, convexity) swept over its training range, the others moderate.")
    p.add_argument("--out", default="gallery.png", help="PNG file to write (default: gallery.png)")
    p.add_argument("--ranges", default=None, help="ranges TOML (default: the paper's training ranges)")
    p.add_argument("--seed", type=int, default=0, help="map seed shared by every panel (default: 0)")
    p.add_argument("-n", type=int, default=5, help="values per variable (default: 5)")
    p.set_defaults(func=cmd_maps)

    p = sub.add_parser("map", help="draw one generated map", description="Generate one map from a config and draw it.")
    p.add_argument("--config", default=None, help="EnvConfig TOML (default: the built-in defaults)")
    p.add_argument("--seed", type=int, default=0, help="map seed (default: 0)")
    p.add_argument("--out", default="map.png", help="PNG file to write (default: map.png)")
    p.set_defaults(func=cmd_map)

    p = sub.add_parser("render", help="write an animation of one episode",
                       description="Run one seeded episode and write it as an animated GIF: walls, agents and "
                       "headings, the robot's lidar, goal and trail. As in evaluation, a collision does not "
                       "end the episode; it ends at the goal or the time limit.")
    p.add_argument("--config", default=None, help="EnvConfig TOML (default: the built-in defaults)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    p.add_argument("--out", default="episode.gif", help="GIF file to write (default: episode.gif)")
    p.add_argument("--robot", default="straight", help="robot controller: 'random' or a registered controller "
                   "name such as 'straight' (default: straight)")
    p.add_argument("--steps", type=int, default=150, help="most steps to record (default: 150)")
    p.add_argument("--size", type=int, default=480, help="frame side in pixels (default: 480)")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("bench", help="measure the speed of maps, geometry and simulation, print a table",
                       description="Measure on this machine: maps per second, lidar and clearance kernels, "
                       "PettingZoo and batched env-steps per second, PPO training and its learner, evaluation, the "
                       "solvability oracle, and training beside busy processes. Prints a Markdown table.")
    p.add_argument("--quick", action="store_true", help="fewer repeats (a rough figure in seconds)")
    p.add_argument("--only", default=None,
                   help="comma-separated sections: maps, geometry, simulation, learning, evaluation, oracle, load "
                   "(training alone and beside one busy loop per core)")
    p.add_argument("--threads", type=int, default=1,
                   help="numba and torch threads (default: 1, which is faster on a busy 2-core machine; "
                   "0 leaves the libraries' defaults)")
    p.set_defaults(func=cmd_bench)

    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and name.startswith(exc.name):  # a command this version does not ship
                continue
            raise
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    except BrokenPipeError:
        # stdout was closed early (marl-evo ... | head): end quietly. Point stdout at devnull so the
        # interpreter's final flush does not raise again, and exit 141 (128 + SIGPIPE), as a shell tool would.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    try:
        if getattr(args, "out", None) is not None:
            check_output_path(args.command, "--out", args.out, "file" if args.command in FILE_OUTPUTS else "folder")
        for option in FILE_OPTIONS:
            check_output_path(args.command, f"--{option}", getattr(args, option, None), "file")
        return args.func(args)
    except (ValueError, FileExistsError, NotADirectoryError, IsADirectoryError, PermissionError) as exc:
        # bad input, or an output path that cannot be written: a clear message, no traceback
        print(f"marl-evo {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
