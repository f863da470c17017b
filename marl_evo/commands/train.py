"""``marl-evo train``: PPO training (or fine-tuning) from a training TOML into a run folder."""

from __future__ import annotations

import argparse


def cmd_train(args: argparse.Namespace) -> int:
    from marl_evo.training import train

    train(args.config, args.out, iterations=args.iterations, quiet=args.quiet, evaluate=not args.no_eval)
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "train",
        help="train a navigation policy with PPO (rsl-rl); rerun the same command to resume",
        description="Train a policy with PPO (rsl-rl-lib) from a training TOML (see marl_evo.training): "
        "the run folder OUT/NAME (NAME = the TOML's stem) gets the resolved config, TensorBoard logs, "
        "checkpoints, policy.pt and a final evaluation.json. Running the same command again resumes "
        "from the last checkpoint.",
    )
    p.add_argument("--config", required=True, help="training TOML, e.g. policies/NAME.toml")
    p.add_argument("--out", default="runs", help="folder that holds run folders (default: runs)")
    p.add_argument("--iterations", type=int, default=None, help="total PPO iterations (default: the config's)")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_train)
    return p
