"""Navigation policies: the published GA3C-CADRL network and its TensorFlow checkpoint reader."""

from marl_evo.policies.ga3c_cadrl import GA3C_ACTIONS, GA3CCADRL
from marl_evo.policies.tf_checkpoint import CheckpointError, read_tf_checkpoint

__all__ = ["GA3CCADRL", "GA3C_ACTIONS", "CheckpointError", "read_tf_checkpoint"]
