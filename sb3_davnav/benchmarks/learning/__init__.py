"""The learning benchmark: how well, and how fast, the three models learn the task on a CPU.

    sb3-davnav bench learning                        # every run of the plan, then the report
    sb3-davnav bench learning --runs davnav-dynamic  # one run (resumes it if it was cut off)
    sb3-davnav bench learning --report-only          # the report from the kept summaries

The plan (budgets, seeds, models, tasks, scene families; ``learning.yml`` in this package
by default, ``--config`` for another) lists runs; each (run, seed) trains one model with its
recipe in its own folder under ``--log-root`` (``runs/learning/<run>-seed<k>``) and evaluates
it on the fixed test episodes (``split: val`` in the plan: the validation episodes, for
choosing a recipe; see docs/learning.md) with heard and unheard sounds. A run that was cut
off resumes from its newest checkpoint when the command is given again; a finished one is
not run twice. The random and oracle baselines are evaluated once per table, in the DAV-Nav
env.

At its end each (run, seed) copies its small summary (``bench.json``, ``cloning.json``, the
per-episode results, the PPO curve; no model) to ``--summaries``
(``docs/results/runs/<run>/seed<k>/`` by default), which is kept in the repository: the report
is written from there alone, so ``--report-only`` regenerates it on a fresh clone.

The report (``--output``, ``docs/results.md`` by default) holds the tables in the layout of
the thesis's (SPL, SR, SNA on the static task; DSPL, SR, DSNA on the dynamic one; heard and
unheard), one row per model (the mean over its seeds, with the 95 % interval over seeds and
episodes), the audio-ablated DAV-Nav and the baselines beside them; a table of the runs (each
seed's figures, behaviour-cloning decisions, PPO steps, wall time, steps per second, the
command); the thesis's tables for each scene family; what the benchmark says (does DAV-Nav
beat AV-WaN and AV-Nav on unheard sounds, is the heard/unheard gap the thesis's), from the
intervals; the unheard sounds class by class (which classes each model misses, and each
model's static SR with the dynamic test set's class shares, the two sets drawing the classes
in different shares); what improving on the cloned agent bought (each fine-tuned or DAgger
run paired with the run it is judged against); and the learning curves as PNG beside it
(``results/``).

The package: :mod:`~sb3_davnav.benchmarks.learning.plan` (the plan file, read and checked),
:mod:`~sb3_davnav.benchmarks.learning.runner` (its runs one after another, or on Ray:
:mod:`~sb3_davnav.benchmarks.learning.cluster`), :mod:`~sb3_davnav.benchmarks.learning.jobs`
(one (run, seed) trained and evaluated) with :mod:`~sb3_davnav.benchmarks.learning.locks`
(its folder's lock),
:mod:`~sb3_davnav.benchmarks.learning.summaries` (what a run keeps, read back),
:mod:`~sb3_davnav.benchmarks.learning.report` with :mod:`~sb3_davnav.benchmarks.learning.analysis`,
:mod:`~sb3_davnav.benchmarks.learning.pairing` and :mod:`~sb3_davnav.benchmarks.learning.plots`
(the report), :mod:`~sb3_davnav.benchmarks.learning.thesis` (the thesis's figures, data in
``thesis.yml``) and :mod:`~sb3_davnav.benchmarks.learning.command` (the command line).
"""

from __future__ import annotations

from sb3_davnav.benchmarks.learning.command import add_arguments, main
from sb3_davnav.benchmarks.learning.pairing import PairedDifference, paired_difference
from sb3_davnav.benchmarks.learning.plan import (
    DEFAULT_PLAN,
    DEFAULT_SUMMARIES,
    LearningPlan,
    RunPlan,
    default_paths,
    load_plan,
    run_config,
)
from sb3_davnav.benchmarks.learning.report import write_report
from sb3_davnav.benchmarks.learning.runner import run_plan
from sb3_davnav.benchmarks.learning.summaries import keep_summary

__all__ = [
    "DEFAULT_PLAN",
    "DEFAULT_SUMMARIES",
    "LearningPlan",
    "PairedDifference",
    "RunPlan",
    "add_arguments",
    "default_paths",
    "keep_summary",
    "load_plan",
    "main",
    "paired_difference",
    "run_config",
    "run_plan",
    "write_report",
]
