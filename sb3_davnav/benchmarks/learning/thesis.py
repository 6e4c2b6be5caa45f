"""The thesis's figures (``thesis.yml`` beside this module, data) and the tables the report
sets beside its own."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from sb3_davnav.common.errors import InputError
from sb3_davnav.envs.kinds import TASKS

__all__ = ["THESIS_FILE", "THESIS_MODELS", "Thesis", "load_thesis", "thesis_model", "thesis_tables"]

THESIS_FILE = Path(__file__).with_name("thesis.yml")
# The thesis's models, DAV-Nav first: the report asks whether it beats the other two.
THESIS_MODELS = ("DAV-Nav", "AV-WaN", "AV-Nav")


@dataclass(frozen=True)
class Thesis:
    """The thesis's figures: per scene family the dataset it stands in for and, per task, each
    model's six figures (heard SPL/DSPL, SR, SNA/DSNA, then unheard), in percent.

    :param setting: how the thesis trained them (for the tables' titles)
    :param families: scene family -> (dataset, task -> model -> figures)
    """

    setting: str
    families: dict[str, tuple[str, dict[str, dict[str, tuple[float, ...]]]]]


@functools.cache
def load_thesis(path: Path = THESIS_FILE) -> Thesis:
    """The figures of ``path``; raises InputError naming what is wrong."""
    import yaml

    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict) or not isinstance(data.get("families"), dict):
        raise InputError(f"{path}: needs 'setting' and a mapping 'families'")
    families = {}
    for family, entry in data["families"].items():
        tables = {}
        for task in TASKS:
            rows = entry.get(task) or {}
            for model, values in rows.items():
                if model not in THESIS_MODELS or not isinstance(values, list) or len(values) != 6:
                    raise InputError(f"{path}: {family} {task} {model}: six figures of one of "
                                     f"{', '.join(THESIS_MODELS)} expected, got {values!r}")
            tables[task] = {model: tuple(float(v) for v in values) for model, values in rows.items()}
        families[str(family)] = (str(entry["dataset"]), tables)
    return Thesis(str(data.get("setting", "")), families)


def thesis_model(label: str) -> str | None:
    """The thesis's model a row is (``DAV-Nav (small)``: DAV-Nav); None for the controls,
    the complex-trained models, the baselines and renamed rows."""
    if "no audio" in label:
        return None
    return next((m for m in THESIS_MODELS if label == m or (label.startswith(m + " (") and label.endswith(")"))),
                None)


def thesis_tables(families: Sequence[str], tasks: Sequence[str]) -> list[str]:
    """The thesis's tables of the scene families ``families`` and ``tasks``, as Markdown lines."""
    thesis = load_thesis()
    lines = []
    for scenes in families:
        if scenes not in thesis.families:
            continue
        dataset, figures = thesis.families[scenes]
        for task in tasks:
            path = "DSPL" if task == "dynamic" else "SPL"
            nav = "DSNA" if task == "dynamic" else "SNA"
            lines += [
                f"**The thesis, {task} AudioGoal, clean audio** - {dataset} (beside `{scenes}`), {thesis.setting}",
                "",
                f"| Model | Heard {path} | Heard SR | Heard {nav} | Unheard {path} | Unheard SR | Unheard {nav} |",
                "|:--|--:|--:|--:|--:|--:|--:|",
                *(f"| {model} | " + " | ".join(f"{v:.1f}" for v in values) + " |"
                  for model, values in figures[task].items()),
                "",
            ]
    return lines
