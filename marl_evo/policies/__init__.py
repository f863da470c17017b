"""Navigation policies: the published GA3C-CADRL network and its TensorFlow checkpoint reader, the
rsl-rl models and distributions (`marl_evo.policies.rsl_models`), and the policy registry (`load`)."""

from marl_evo.policies.ga3c_cadrl import GA3C_ACTIONS, GA3CCADRL
from marl_evo.policies.registry import RobotPolicy, load
from marl_evo.policies.tf_checkpoint import CheckpointError, read_tf_checkpoint

__all__ = ["GA3CCADRL", "GA3C_ACTIONS", "CheckpointError", "RobotPolicy", "load", "read_tf_checkpoint"]
