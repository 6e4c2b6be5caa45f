"""A restricted unpickler for the pickles of the SoundSpaces data (``graph.pkl``, the
rendered observations).

``graph.pkl`` and the observation pickles are loaded with a restricted unpickler
(:func:`load_pickle_restricted`) that admits only networkx graph and view classes, numpy
arrays, dtypes and scalars, and builtin container and number types: a pickle naming any other
global (``os.system``, ``builtins.eval``, ...) is refused with a ValueError naming the file
and the global, before anything runs. networkx is needed for ``graph.pkl`` only and imported
when a scene is first read.

Data files are someone else's: a plain ``pickle.load`` of one would run whatever code it
names, so these are read with :func:`load_pickle_restricted` only.
"""

from __future__ import annotations

import importlib
import os
import pickle
from pathlib import Path
from typing import Any

from sb3_davnav.errors import DataError

__all__ = ["load_pickle_restricted"]

_BUILTIN_TYPES = frozenset(
    {"object", "dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "bool",
     "str", "bytes", "bytearray", "slice", "range"}
)
_OTHER_GLOBALS = frozenset(
    {
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy._core.numeric", "_frombuffer"),
        # Python 2 style object pickles; the classes they build must pass this list too.
        ("copyreg", "_reconstructor"),
        # Protocol 2 pickles store bytes as latin-1 text plus this call.
        ("_codecs", "encode"),
    }
)
_NETWORKX_MODULES = frozenset(
    {
        "networkx.classes.graph",
        "networkx.classes.digraph",
        "networkx.classes.multigraph",
        "networkx.classes.multidigraph",
        # Graph pickles of networkx 2.x and 3.x carry their cached node/edge/adjacency views.
        "networkx.classes.reportviews",
        "networkx.classes.coreviews",
    }
)


class _ForbiddenGlobal(pickle.UnpicklingError):
    def __init__(self, qualified: str) -> None:
        super().__init__(qualified)
        self.qualified = qualified


class _RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only allowlisted globals; see :func:`load_pickle_restricted`."""

    allowed: frozenset[tuple[str, str]] = frozenset()

    def find_class(self, module: str, name: str) -> Any:
        module = {"__builtin__": "builtins", "copy_reg": "copyreg"}.get(module, module)
        if module.startswith("numpy.core."):  # numpy 1.x module paths, renamed in numpy 2
            module = "numpy._core." + module[len("numpy.core."):]
        if module == "builtins" and name in _BUILTIN_TYPES:
            return super().find_class(module, name)
        if (module, name) in _OTHER_GLOBALS or (module, name) in self.allowed:
            return super().find_class(module, name)
        if module in _NETWORKX_MODULES:
            try:
                obj = getattr(importlib.import_module(module), name)
            except ImportError as err:
                raise ImportError(
                    "reading SoundSpaces graph.pkl files needs networkx (pip install networkx)"
                ) from err
            except AttributeError:
                obj = None
            if isinstance(obj, type):  # classes only: their functions stay out
                return obj
        raise _ForbiddenGlobal(f"{module}.{name}")


def load_pickle_restricted(path: str | os.PathLike, allow: frozenset[tuple[str, str]] = frozenset()) -> Any:
    """Unpickle ``path`` admitting only networkx graph/view classes, numpy arrays, dtypes and
    scalars, builtin container and number types, and the ``(module, name)`` globals of
    ``allow``; no other code can run.

    :raises DataError: (a ValueError) naming the file when it is missing, not a pickle, or
        names any other global (the message names that global).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            unpickler = _RestrictedUnpickler(f, encoding="latin1")
            unpickler.allowed = frozenset(allow)
            return unpickler.load()
    except _ForbiddenGlobal as err:
        raise DataError(
            f"{path}: refusing to unpickle: it names the global {err.qualified!r}, which is not a "
            "networkx graph class, a numpy array type, a builtin type or one of the types this file "
            "may hold (loading it could run arbitrary code)"
        ) from None
    except FileNotFoundError:
        raise DataError(f"{path} does not exist") from None
    except (pickle.UnpicklingError, EOFError, OSError, AttributeError, TypeError, ValueError,
            IndexError, KeyError, MemoryError, UnicodeDecodeError) as err:
        raise DataError(f"{path} is not a readable pickle: {type(err).__name__}: {err}") from err
