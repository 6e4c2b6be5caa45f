"""sb3-davnav: audio-visual navigation toward static and moving sound sources for
Stable-Baselines3, with an embedded simulator.

Importing the package registers the Gymnasium ids ``AudioGoal-v0`` and
``DynamicAudioGoal-v0``, and the ids that carry each model's env configuration
(``DAVNav-Small-Dynamic-v0``...; see :mod:`sb3_davnav.envs`).

The public names are written once, in ``__init__.pyi`` beside this file: each loads on first
use, so that env worker processes and rl-zoo's ``--gym-packages`` import stay light (the
policies, callbacks and evaluation import torch and SB3, about 2 s).
"""

import ast
import importlib
from pathlib import Path
from typing import Any

from sb3_davnav.envs import register_envs

register_envs()


def _names_in_stub() -> dict[str, tuple[str, str]]:
    """``{public name: (module, name there)}``, read from the stub's ``from ... import``s."""
    tree = ast.parse((Path(__file__).parent / "__init__.pyi").read_text())
    return {
        alias.asname or alias.name: (node.module or "", alias.name)
        for node in tree.body if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }


_LAZY = _names_in_stub()
__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    found = _LAZY.get(name)
    if found is None:
        raise AttributeError(f"module 'sb3_davnav' has no attribute {name!r}")
    value = getattr(importlib.import_module(found[0]), found[1])
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
