"""``marl-evo study``: the compute-matched curriculum study (train, validate, test, report); resumable."""

from __future__ import annotations

import argparse

from marl_evo.commands.common import add_executor_arguments, check_executor_arguments


def cmd_study(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.study import load_study, run_study

    check_executor_arguments(args)
    study = load_study(args.config)
    if args.quick:
        study = study.quick()
    run_study(study, args.out, executor=args.executor, workers=args.workers, address=args.address,
              quiet=args.no_progress)
    if args.ship:
        from marl_evo.study.ship import ship

        for path in ship(args.out, args.ship).values():
            print(f"shipped {path}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "study",
        help="train every curriculum of a study on the same learner and budget, choose checkpoints on a "
        "validation set, report on held-out test sets",
        description="Run the study of a study TOML (curricula/study.toml): (1) train each (method, seed) "
        "for the study's environment-step budget, one task per run on the local pool or Ray, into "
        "OUT/runs/METHOD/seedS; (2) evaluate the checkpoints at every validate_every steps on the "
        "validation set and keep each run's best; (3) evaluate the kept checkpoints and the baselines on "
        "the held-out test sets; then write OUT/curriculum.md, OUT/study.json and OUT/curves.png. Every "
        "stage resumes from OUT after a kill: rerun the same command.",
    )
    p.add_argument("--config", default="curricula/study.toml", help="study TOML (default: curricula/study.toml)")
    p.add_argument("--out", required=True, help="output folder (rerun with the same folder to resume)")
    p.add_argument("--quick", action="store_true",
                   help="the same study at a test size: two methods, two seeds, a few iterations, small sets")
    p.add_argument("--ship", default=None, metavar="DIR",
                   help="afterwards, export the best curriculum run (chosen on validation) and the uniform run of "
                   "the same seed as DIR/ppo_rooms_curriculum.pt and DIR/ppo_rooms_dr.pt, with model cards")
    add_executor_arguments(
        p, workers=2, why="not the CPU count: each worker trains a whole run on one thread, and the study was "
        "sized for two runs at a time on a 2-core machine")
    p.set_defaults(func=cmd_study)
    return p
