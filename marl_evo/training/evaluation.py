"""The final evaluation of a finished run: its ``policy.pt`` over the config's evaluation episodes, into
``evaluation.json``."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from marl_evo.config import EnvConfig
from marl_evo.evaluation.rollout import evaluate, format_summary
from marl_evo.plain_json import json_safe
from marl_evo.policies.registry import load as load_policy

__all__ = ["final_evaluation"]


def final_evaluation(run_dir: Path, config: Mapping[str, Any], stream: Any, quiet: bool) -> None:
    """Evaluate ``run_dir/policy.pt`` as ``config["evaluation"]`` says (as ``wp+`` the policy when it trained
    on waypoints); the report goes to evaluation.json."""
    ev = config["evaluation"]
    env_config = EnvConfig.from_dict(config["env"])
    # a policy trained on the navigator's waypoints is evaluated inside the navigator, as it trained
    # (and inside the guards it trained with)
    prefix = "wp+" if config.get("goal", "goal") == "waypoint" else ""
    prefix += "".join({"wall": "guard+", "crowd": "crowd+"}[g] for g in config.get("guards", ()))
    policy = load_policy(prefix + str(run_dir / "policy.pt"), env_config)
    t0 = time.perf_counter()
    report = evaluate(
        env_config,
        policy,
        ev["episodes"],
        ev["seed"],
        pedestrian_policy=ev["pedestrian_policy"] or None,
        num_envs=ev["num_envs"],
        map_pool=ev["map_pool"] or None,
    )
    report["wall_time_s"] = time.perf_counter() - t0
    report["run"] = str(run_dir)
    (run_dir / "evaluation.json").write_text(json.dumps(json_safe(report), indent=1))
    if not quiet:
        print(f"evaluation over seeds {ev['seed']}..{ev['seed'] + ev['episodes'] - 1} -> {run_dir / 'evaluation.json'}",
              file=stream, flush=True)
        print(format_summary(report["summary"]), file=stream, flush=True)


