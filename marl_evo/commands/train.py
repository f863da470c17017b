"""``marl-evo train``: PPO training (or fine-tuning) from a training TOML into a run folder."""

from __future__ import annotations

import argparse

from marl_evo.commands.common import check_executor_arguments


def cmd_train(args: argparse.Namespace) -> int:
    # lazy: these pull in torch, which importing this module does not
    from marl_evo.training import train

    check_executor_arguments(args)
    train(args.config, args.out, iterations=args.iterations, quiet=args.quiet, evaluate=not args.no_eval,
          curriculum=args.curriculum, executor=args.executor, workers=args.workers, address=args.address,
          threads=args.threads)
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "train",
        help="train a navigation policy with PPO (rsl-rl); rerun the same command to resume",
        description="Train a policy with PPO (rsl-rl-lib) from a training TOML (see marl_evo.training): "
        "the run folder OUT/NAME (NAME = the TOML's stem) gets the resolved config, TensorBoard logs, "
        "checkpoints, policy.pt and a final evaluation.json. Running the same command again resumes "
        "from the last checkpoint. With a curriculum (curriculum = \"PATH\" in the TOML, or --curriculum), "
        "the curriculum sets each episode's design variables and the run folder also gets curriculum.jsonl "
        "and curriculum.png.",
    )
    p.add_argument("--config", required=True, help="training TOML, e.g. policies/NAME.toml")
    p.add_argument("--out", default="runs", help="folder that holds run folders (default: runs)")
    p.add_argument("--iterations", type=int, default=None, help="total PPO iterations (default: the config's)")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    p.add_argument("--curriculum", default=None,
                   help="curriculum TOML (curricula/NAME.toml); overrides the training TOML's curriculum")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="where a curriculum's scoring episodes run: this process or a local process pool "
                   "(local, by --workers), or Ray; the results are the same")
    p.add_argument("--workers", type=int, default=0,
                   help="scoring worker processes (local) or CPUs of a local Ray cluster (default: 0, in this "
                   "process, not the CPU count as in sensitivity and matrix: a stage's scoring episodes are few, and "
                   "training already keeps a core busy; the results are the same for any number)")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local cluster)")
    p.add_argument("--threads", type=int, default=None,
                   help="torch and numba threads (default: the TOML's threads, 1 if it gives none); a resumed "
                   "run may use another number")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_train)
    return p
