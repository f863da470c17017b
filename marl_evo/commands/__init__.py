"""Sub-commands of ``marl-evo``; each module exposes ``add_parser(subparsers)``."""
