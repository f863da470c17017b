"""Where the files that marl-evo reads but does not ship are found: the published GA3C-CADRL network.

The checkpoint ``network_01900000`` (its ``.index`` and ``.data-00000-of-00001`` files, from
mit-acl/gym-collision-avoidance, ``gym_collision_avoidance/envs/policies/GA3C_CADRL/checkpoints/IROS18/``)
is looked for in ``$MARL_EVO_SHARED/ga3c_cadrl``, then in ``shared/ga3c_cadrl`` beside the working
directory or inside it. Plain paths only: commands, the benchmark and the tests share this lookup.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["GA3C_CHECKPOINT", "GA3C_WHERE", "find_ga3c"]

GA3C_CHECKPOINT = "network_01900000"
GA3C_WHERE = (f"get {GA3C_CHECKPOINT}.index and {GA3C_CHECKPOINT}.data-00000-of-00001 from "
              "mit-acl/gym-collision-avoidance (gym_collision_avoidance/envs/policies/GA3C_CADRL/checkpoints/IROS18/) "
              "into ../shared/ga3c_cadrl/ or $MARL_EVO_SHARED/ga3c_cadrl/, or pass --ga3c PREFIX")
"""Where to get the checkpoint and where to put it, in one line (for messages)."""


def find_ga3c(explicit: str | None = None) -> str | None:
    """The published GA3C-CADRL spec: ``explicit`` (a spec or a checkpoint prefix), else the checkpoint
    in ``$MARL_EVO_SHARED/ga3c_cadrl`` or in ``../shared/ga3c_cadrl`` next to the working directory."""
    if explicit:
        return explicit if explicit.startswith("ga3c-cadrl:") else f"ga3c-cadrl:{explicit}"
    candidates = []
    if os.environ.get("MARL_EVO_SHARED"):
        candidates.append(Path(os.environ["MARL_EVO_SHARED"]) / "ga3c_cadrl")
    candidates += [Path.cwd().parent / "shared" / "ga3c_cadrl", Path.cwd() / "shared" / "ga3c_cadrl"]
    for folder in candidates:
        prefix = folder / GA3C_CHECKPOINT
        if Path(str(prefix) + ".index").is_file():
            return f"ga3c-cadrl:{prefix}"
    return None
