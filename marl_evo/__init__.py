"""marl-evo: multi-agent crowd-navigation environments, PerfScore evaluation and evolutionary curricula.

The main entry points: `EnvConfig` and `paper_ranges` (configs), `generate_map` (maps),
`parallel_env` / `env` (PettingZoo), ``gymnasium.make("marl_evo/CrowdNav-v0")`` (Gymnasium) and
`CrowdSimulation` (the batched core).
"""

from marl_evo.config import DESIGN_VARIABLES, EnvConfig, PerfScoreConfig, VariableRanges, paper_ranges
from marl_evo.crowd_env import CrowdNavParallelEnv, env, parallel_env
from marl_evo.gym_env import register as _register_gymnasium
from marl_evo.maps import Map, generate_map
from marl_evo.simulation import CrowdSimulation

__version__ = "0.1.0"

__all__ = [
    "DESIGN_VARIABLES",
    "CrowdNavParallelEnv",
    "CrowdSimulation",
    "EnvConfig",
    "Map",
    "PerfScoreConfig",
    "VariableRanges",
    "env",
    "generate_map",
    "paper_ranges",
    "parallel_env",
]

_register_gymnasium()
