"""The compute-matched curriculum study: every curriculum trains the same learner for the same steps
and seeds; checkpoints are chosen on a validation set and reported on held-out test sets.

* `config`: the study TOML (``curricula/study.toml``) as a frozen `StudyConfig`;
* `sets`: the validation set and the three test sets, drawn once from their seeds;
* `run`: the three resumable stages (training, validation, test) on any executor;
* `report`: the figures (mean over seeds with 95% intervals), ``curriculum.md``, ``study.json`` and
  ``curves.png``.
"""

from marl_evo.study.config import Method, SetSpec, StudyConfig, load_study
from marl_evo.study.run import run_study

__all__ = ["Method", "SetSpec", "StudyConfig", "load_study", "run_study"]
