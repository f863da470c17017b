"""PPO training runs with rsl-rl-lib: a training TOML -> a run folder (config, logs, checkpoints, evaluation).

A training TOML mirrors rsl-rl's runner config, plus the environment and the run's size::

    seed = 1                      # root of every random stream (models, PPO, episode seeds)
    num_envs = 64                 # simulated environments (learning agents = num_envs, or x (1 + P))
    iterations = 300              # PPO iterations in total (a resumed run goes on to this number)
    total_steps = 1000000         # optional: stop at this many environment steps, scoring steps included
    curriculum = "../curricula/ect.toml"  # optional: the curriculum that sets the design variables
    observation = "full"          # "full" (lidar, goal, self, neighbours), "full+memory" (and what the robot's
                                  # tracks remember of each neighbour: turn rate, turning points) or "ga3c"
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
Checkpoints carry the environment state, the episode seed stream and the torch RNG (and any state
object registered with ``Runner.add_state``), so running the same command again after a kill resumes
from the last checkpoint and continues exactly as the uninterrupted run would have; the same seed gives
the same weights. That state is plain data (tensors, numbers, strings: `marl_evo.training.state`) and
every checkpoint is read with ``torch.load(..., weights_only=True)``, so resuming a run folder from
elsewhere runs no code from it; a checkpoint that holds anything else is refused
(`marl_evo.training.checkpoint`).

With a curriculum, ``[env]`` gives the fixed parameters and the curriculum the seven design variables
of every episode; the run folder also gets ``curriculum.jsonl`` (one record per update) and
``curriculum.png``, and the curriculum's state is in every checkpoint (`marl_evo.training.curriculum`).
``total_steps`` counts training steps (iterations x ``num_steps_per_env`` x ``num_envs``) plus the
curriculum's scoring steps, so a curriculum that scores configs trains fewer PPO iterations on the
same budget; without ``iterations`` the cap is the budget's iterations without scoring.

The package's modules: ``config`` (resolution and validation), ``state`` (checkpoint-safe plain data),
``checkpoint`` (the runner, checkpoints, resume, ``export_policy``), ``progress`` (the terminal line),
``evaluation`` (the final evaluation), ``curriculum`` (a curriculum in the loop) and ``run`` (``train``).
"""

from marl_evo.training.checkpoint import (
    CheckpointError,
    checkpoints,
    export_policy,
    policy_meta,
    read_checkpoint,
    runner_class,
)
from marl_evo.training.config import (
    EVALUATION_KEYS,
    RUNNER_KEYS,
    TOP_LEVEL,
    default_models,
    load_training_config,
    resolve_training_config,
    train_cfg,
)
from marl_evo.training.run import build_env, train
from marl_evo.training.state import StateError, Stateful

__all__ = [
    "EVALUATION_KEYS",
    "RUNNER_KEYS",
    "TOP_LEVEL",
    "CheckpointError",
    "StateError",
    "Stateful",
    "build_env",
    "checkpoints",
    "default_models",
    "export_policy",
    "load_training_config",
    "policy_meta",
    "read_checkpoint",
    "resolve_training_config",
    "runner_class",
    "train",
    "train_cfg",
]
