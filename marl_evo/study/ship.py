"""Ship the study's policies: the best curriculum-trained run (chosen on validation) and the uniform
(domain-randomisation) run of the same seed, each at its validation-chosen checkpoint, with a model card.

The cards' figures come from the study's test records (held-out sets): collision-free success and
reach with 95% Wilson intervals over the set's episodes, collisions per episode and PerfScore with 95%
t intervals, the worst 10% of configs.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from marl_evo.evaluation.rollout import mean_interval, wilson_interval
from marl_evo.executors import ChunkStore
from marl_evo.study.report import SET_TITLES, set_metrics
from marl_evo.training.checkpoint import export_policy

__all__ = ["UNIFORM", "choose_shipped", "ship"]

UNIFORM = "uniform"
"""The method that is domain randomisation (no curriculum): the baseline of the same seed is shipped."""

FIXED = "fixed_hardest"
"""A fixed config, not a curriculum that adapts: shipped as the curriculum policy only if the study has no other."""

NAMES = {"curriculum": "ppo_rooms_curriculum", "dr": "ppo_rooms_dr"}


def _validation_success(run: Mapping[str, Any]) -> float:
    return {it: v for _s, v, it in run["curve"]}[run["chosen_iteration"]]


def choose_shipped(data: Mapping[str, Any]) -> dict[str, str]:
    """``{"curriculum": run key, "dr": run key}``: the run of an adaptive curriculum (not uniform, not
    fixed_hardest) with the best validation success at its chosen checkpoint (ties: the earlier method and
    seed in the study's order), and the uniform run of the same seed."""
    curriculum = [k for k in data["runs"] if k.split("/")[0] not in (UNIFORM, FIXED)]
    if not curriculum:  # no adaptive curriculum in the study: the fixed one
        curriculum = [k for k in data["runs"] if k.split("/")[0] != UNIFORM]
    if not curriculum:
        raise ValueError("the study has no curriculum method besides 'uniform' to ship")
    best = max(curriculum, key=lambda k: (_validation_success(data["runs"][k]), -curriculum.index(k)))
    dr = f"{UNIFORM}/{best.split('/')[1]}"
    if dr not in data["runs"]:
        raise ValueError(f"the study has no run {dr!r} (the uniform run of the chosen seed)")
    return {"curriculum": best, "dr": dr}


def _episodes(test_records: Mapping[str, Any], key: str, set_name: str) -> list[Mapping[str, Any]]:
    return [r for recs in test_records[key][set_name].values() for r in recs]


def _figures(records: list[Mapping[str, Any]], by_config: Mapping[str, Any]) -> dict[str, Any]:
    n = len(records)
    success = sum(1 for r in records if r["reached"] and r["wall_collisions"] + r["pedestrian_collisions"] == 0)
    reached = sum(1 for r in records if r["reached"])
    collisions = mean_interval([r["wall_collisions"] + r["pedestrian_collisions"] for r in records])
    perf = mean_interval([float(r["perfscore"]) for r in records])
    return {"episodes": n, "success": (success / n, *wilson_interval(success, n)),
            "reach": (reached / n, *wilson_interval(reached, n)), "collisions": collisions, "perfscore": perf,
            "worst10": set_metrics(by_config)["worst10"], "configs": len(by_config)}


def _card(name: str, role: str, key: str, data: Mapping[str, Any], test: Mapping[str, Any], other: str,
          study_out: Path) -> str:
    st = data["study"]
    run = data["runs"][key]
    method, seed = key.split("/")
    lines = [f"# {name}: PPO from scratch in the paper's room maps, {role}", ""]
    lines.append(
        f"`{name}.pt` is run `{key}` of the curriculum study (`marl-evo study --config curricula/study.toml`): "
        f"the from-scratch lidar model of `policies/curriculum_uniform.toml` trained with the `{method}` "
        f"curriculum (`curricula/{method}.toml`), seed {seed.removeprefix('seed')}, at its checkpoint chosen on the "
        f"validation set (iteration {run['chosen_iteration']}, validation success {_validation_success(run):.2f}).")
    lines.append("")
    lines.append("## Training")
    lines.append("")
    wall = run.get("wall_s")
    lines.append(f"- Budget: {st['total_steps']:,} environment steps, scoring episodes included: "
                 f"{run.get('training_steps', 0):,} training steps and {run.get('scoring_steps', 0):,} scoring steps.")
    if wall is not None:
        lines.append(f"- Wall time of the run: {wall / 60:.1f} min on one core of the 2-core development machine "
                     "(two runs of the study side by side).")
    lines.append("- Reproduce: `marl-evo study --config curricula/study.toml --out DIR`; the run is "
                 f"`DIR/runs/{key}`, its policy `model_{run['chosen_iteration']}.pt`.")
    lines.append("")
    lines.append("## Held-out figures (test sets of the study, never used to choose)")
    lines.append("")
    lines += held_out_table(test, f"{key}@{run['chosen_iteration']}")
    lines.append("")
    lines.append(f"Its counterpart of the same budget and seed: `{other}.pt`. The method-level comparison, over "
                 "all training seeds, is in `docs/curriculum.md`.")
    lines.append("")
    return "\n".join(lines)


def held_out_table(test: Mapping[str, Any], key: str) -> list[str]:
    """Markdown rows of one evaluated policy's figures on every test set, with 95% intervals over episodes."""
    lines = ["| set | episodes | success [95%] | reach [95%] | collisions / ep. [95%] | PerfScore [95%] | worst 10% |",
             "|---|---|---|---|---|---|---|"]
    for s in test[key]:
        f = _figures(_episodes(test, key, s), test[key][s])
        lines.append(
            f"| {SET_TITLES.get(s, s)} | {f['episodes']} ({f['configs']} configs) | "
            f"{f['success'][0]:.3f} [{f['success'][1]:.3f}, {f['success'][2]:.3f}] | "
            f"{f['reach'][0]:.3f} [{f['reach'][1]:.3f}, {f['reach'][2]:.3f}] | "
            f"{f['collisions'][0]:.2f} [{f['collisions'][1]:.2f}, {f['collisions'][2]:.2f}] | "
            f"{f['perfscore'][0]:.3f} [{f['perfscore'][1]:.3f}, {f['perfscore'][2]:.3f}] | {f['worst10']:.3f} |")
    return lines


def read_test(study_out: str | Path) -> dict[str, dict[str, dict[str, list[dict[str, Any]]]]]:
    """A study folder's test records: ``{policy key: {set: {config key: [episode records]}}}`` (baselines
    under ``baseline:SPEC``)."""
    test: dict[str, Any] = {}
    for k, v in ChunkStore.read(Path(study_out) / "test.jsonl").items():
        pkey, sname, ckey = k.split("|")
        test.setdefault(pkey, {}).setdefault(sname, {})[ckey] = v
    return test


def ship(study_out: str | Path, dest: str | Path) -> dict[str, Path]:
    """Export the two policies of a finished study (its ``study.json`` and ``test.jsonl``) into ``dest``
    with their model cards; returns the written files."""
    study_out, dest = Path(study_out), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    data = json.loads((study_out / "study.json").read_text())
    test = read_test(study_out)
    picks = choose_shipped(data)
    written: dict[str, Path] = {}
    for role, key in picks.items():
        name = NAMES[role]
        other = NAMES["dr" if role == "curriculum" else "curriculum"]
        it = data["runs"][key]["chosen_iteration"]
        written[name] = export_policy(study_out / "runs" / key, iteration=it, out=dest / f"{name}.pt")
        what = ("the best curriculum-trained run (chosen on validation)" if role == "curriculum"
                else "uniform domain randomisation of the same budget and seed")
        card = dest / f"{name}.md"
        card.write_text(_card(name, what, key, data, test, other, study_out))
        written[f"{name}.md"] = card
    return written

