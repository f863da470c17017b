"""Curriculum training: which config each environment slot runs next, adapted to the learner.

The interface a training loop drives (all of it deterministic given the run seed)::

    curriculum = make_curriculum(load_curriculum("curricula/ect.toml"), seed=run_seed)
    log = CurriculumLog(run_dir / "curriculum.jsonl")
    scorer = PolicyScorer(current_policy, executor="local", workers=0)  # or a pool / Ray
    log.append(curriculum.update(0, scorer))          # once, before the first propose
    proposals = curriculum.propose(num_envs)          # Proposal(config, source) per slot
    ... every step: slots whose episode ended get curriculum.propose(k) in slot order, and their
    ... finished episodes go to curriculum.observe([EpisodeOutcome(config, source, ...), ...])
    log.append(curriculum.update(env_steps + curriculum.scoring_steps, scorer))  # between iterations
    checkpoint["curriculum"] = curriculum.state_dict()   # plain data; load_state_dict resumes it

* `Proposal` (frozen): the `EnvConfig` of the next episode (the ranges file's fixed parameters and
  the seven design variables) and its ``source``: the population member, buffer entry or ECT stage
  that proposed it (an int), or None for a uniform draw. The loop hands it back in the outcome.
* `EpisodeOutcome` (frozen): config, source, episode PerfScore and its goal / wall / pedestrian
  terms, success (goal reached without collision), collisions, length (steps), and ``training``
  (False for scoring episodes).
* `Curriculum`: ``propose(n) -> list[Proposal]`` (the curriculum owns its numpy Generator, seeded
  from the run seed and kept in its state, so it takes no generator argument), ``observe(outcomes)``,
  ``update(step, scorer) -> dict | None`` (the record for ``curriculum.jsonl``: step, levels or
  population, fitness, the ranking in use, training PerfScore since the last record),
  ``scoring_steps`` (environment steps of scoring episodes, to be added to the run's step total and
  logged apart), ``records`` (records returned so far: a resumed run truncates its log to this),
  ``state_dict()`` / ``load_state_dict(state)`` (dicts, lists, str, int, float, bool, None and numpy
  arrays only; the Generator state with its integers as strings).
* `Scorer`: ``scorer(configs, episodes_per_config, seed) -> list[list[EpisodeOutcome]]``;
  `PolicyScorer` runs a policy through `marl_evo.evaluation.rollout.run_seeds` on the executors
  (in-process, local pool, Ray) with the same outcomes whichever runs it.
* `register_curriculum(name)`, `make_curriculum(config, seed)`, `load_curriculum(path)`: curriculum
  TOML files (``name``, ``ranges``, options); see `marl_evo.curriculum.registry`.

Curricula: ``uniform`` and ``fixed_hardest`` (`simple`), ``ect`` (the paper's schedule, `ect`),
``population`` (`population`, genomes and mutation in `mutation`), ``learnability`` (SFL,
`learnability`). Shared parts: `ranking` (sensitivity rankings), `levels` (steps, level orders,
positions, hardness), `gate` (the rolling PerfScore gate), `log` (``curriculum.jsonl``), `plot`
(``curriculum.png``), `scorer`.
"""

from marl_evo.curriculum.base import Curriculum, EpisodeOutcome, Proposal, Scorer, check_plain
from marl_evo.curriculum.log import LOG_NAME, CurriculumLog, read_log
from marl_evo.curriculum.ranking import Ranking, measure_ranking, paper_ranking, ranking_from_file
from marl_evo.curriculum.registry import (
    CurriculumConfig,
    curriculum_names,
    load_curriculum,
    make_curriculum,
    register_curriculum,
)

__all__ = [
    "LOG_NAME",
    "Curriculum",
    "CurriculumConfig",
    "CurriculumLog",
    "EpisodeOutcome",
    "PolicyScorer",
    "Proposal",
    "Ranking",
    "Scorer",
    "check_plain",
    "curriculum_names",
    "load_curriculum",
    "make_curriculum",
    "measure_ranking",
    "paper_ranking",
    "ranking_from_file",
    "read_log",
    "register_curriculum",
]


def __getattr__(name: str):
    if name == "PolicyScorer":  # imported on first use: it brings in torch
        from marl_evo.curriculum.scorer import PolicyScorer

        return PolicyScorer
    raise AttributeError(f"module 'marl_evo.curriculum' has no attribute {name!r}")
