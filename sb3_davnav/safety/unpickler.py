"""The restricted unpickler: pickles others wrote (SoundSpaces' ``graph.pkl`` and rendered
observations, a run's VecNormalize statistics with the globals its caller allows) read
without running their code.

``graph.pkl`` and the observation pickles are loaded with a restricted unpickler
(:func:`load_pickle_restricted`) that admits only networkx graph and view classes, numpy
arrays, dtypes and scalars, and builtin container and number types: a pickle naming any other
global (``os.system``, ``builtins.eval``, ...) is refused with a ValueError naming the file
and the global, before anything runs. networkx is needed for ``graph.pkl`` only and imported
when a scene is first read.

Data files are someone else's: a plain ``pickle.load`` of one would run whatever code it
names, so these are read with :func:`load_pickle_restricted` only. The allowed callables are
guarded too, so that a few bytes cannot make gigabytes: containers are built only from
containers the pickle holds (``list(range(10**9))`` is refused), ``bytes``/``bytearray``
never from a size, numpy arrays never from a shape or a sub-array dtype alone (an empty
array of at most 4 kB, then exactly the data its shape and dtype declare: an array's state
must hold ``shape x itemsize`` bytes, or as many objects), numpy scalars only from their
own bytes, ``_codecs.encode`` only to latin-1; the classes a caller allows (and networkx's)
are rebuilt from their state only, never called with arguments (``RunningMeanStd(shape=...)``
would allocate any shape), and the functions it allows get no callables; files over
:data:`MAX_PICKLE_BYTES` are refused unread. Every refusal and every
failure to read is a :class:`~sb3_davnav.common.errors.DataError` (a ValueError) naming the file.
"""

from __future__ import annotations

import copyreg
import importlib
import math
import os
import pickle
from pathlib import Path
from typing import Any

from sb3_davnav.common.errors import DataError

__all__ = ["MAX_PICKLE_BYTES", "load_pickle_restricted"]

# The largest data pickle read (SoundSpaces' rendered observations of a scene are the big ones).
MAX_PICKLE_BYTES = 8 * 1024**3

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


class _Refused(pickle.UnpicklingError):
    """A call the guarded callables refuse (it would build something the file does not hold)."""


# What a container may be built from: containers the pickle already holds.
_MATERIAL = (list, tuple, set, frozenset, dict, str, bytes, bytearray)
_CONTAINERS = {"list": list, "tuple": tuple, "set": set, "frozenset": frozenset, "dict": dict}


class _Guarded:
    """An allowed type that pickles call (REDUCE), with its arguments checked; given as an
    argument (``copyreg._reconstructor``'s base, numpy's subtype) it stands for the type."""

    def __init__(self, kind: type, check: Any) -> None:
        self.kind = kind
        self.check = check

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        self.check(self.kind, args, kwargs)
        return self.kind(*args, **kwargs)


def _check_container(kind: type, args: tuple, kwargs: dict) -> None:
    if kwargs or len(args) > 1 or (args and not isinstance(args[0], _MATERIAL)):
        found = type(args[0]).__name__ if args else "keywords"
        raise _Refused(f"{kind.__name__}() of a {found} (only of the containers the pickle holds)")


def _check_bytes(kind: type, args: tuple, kwargs: dict) -> None:
    if not args and not kwargs:
        return  # b"": numpy's pickles of empty arrays
    if kwargs or not isinstance(args[0], (bytes, bytearray, str, list, tuple)):
        raise _Refused(f"{kind.__name__}() of a size or a {type(args[0]).__name__ if args else 'nothing'}")


def _never_called(kind: type, args: tuple, kwargs: dict) -> None:
    raise _Refused(f"calling {kind.__name__}() (numpy pickles never do; it would allocate an array of any shape)")


def _no_arguments(kind: type, args: tuple, kwargs: dict) -> None:
    if args or kwargs:
        raise _Refused(
            f"{kind.__module__}.{kind.__qualname__}() with arguments (an allowed class is rebuilt from its state, "
            "never built from arguments: a shape alone would allocate memory the file does not hold)"
        )


def _plain_arguments(function: Any, args: tuple, kwargs: dict) -> None:
    """An allow-listed function (numpy's bit-generator constructors) gets data, not callables:
    ``__generator_ctor(name, ctor)`` would call any allowed class with the pickle's arguments.
    Two take an allowed class and make it without arguments: ``__bit_generator_ctor(cls)``
    and Cython's ``__pyx_unpickle_<Class>(cls, checksum, state)``."""
    name = getattr(function, "__name__", "")
    for index, value in enumerate((*args, *kwargs.values())):
        if not callable(value):
            continue
        allowed_class = index == 0 and isinstance(value, _Guarded) and value.check is _no_arguments
        if allowed_class and (name == "__bit_generator_ctor" or name == f"__pyx_unpickle_{value.kind.__name__}"):
            continue
        raise _Refused(f"{name}() with a callable argument ({getattr(_real(value), '__name__', value)!r})")


class _GuardedFunction:
    """An allow-listed function that pickles call (REDUCE), with its arguments checked and
    the guarded classes among them unwrapped."""

    def __init__(self, function: Any) -> None:
        self.function = function

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        _plain_arguments(self.function, args, kwargs)
        return self.function(*(_real(a) for a in args), **{k: _real(v) for k, v in kwargs.items()})


def _real(value: Any) -> Any:
    return value.kind if isinstance(value, _Guarded) else value


def _reconstructor(cls: Any, base: Any, state: Any) -> Any:
    cls, base = _real(cls), _real(base)
    if base is not object and base not in _CONTAINERS.values():  # copyreg calls base.__init__(obj, state)
        raise _Refused(f"copyreg._reconstructor with the base {getattr(base, '__name__', base)!r} "
                       "(only object or a builtin container)")
    if state is not None and base is not object:
        _check_container(base, (state,), {})
    return copyreg._reconstructor(cls, base, state)  # type: ignore[attr-defined]


# The most bytes an empty array or a scalar a pickle makes before its data may take: numpy
# pickles make a 0-element array of a one-character dtype, then set its data (BUILD).
_EMPTY_ARRAY_BYTES = 4096


def _item_bytes(dtype: Any) -> int:
    import numpy as np

    try:
        return int(np.dtype(dtype).itemsize)
    except TypeError:
        return 1  # numpy's own pickles pass the dtype as a one-character bytes code


def _numpy_reconstruct(subtype: Any, shape: Any, dtype: Any) -> Any:
    if not (isinstance(shape, tuple) and all(isinstance(n, int) and n >= 0 for n in shape)):
        raise _Refused(f"numpy _reconstruct of shape {shape!r} (numpy pickles make an empty array, then its data)")
    count = math.prod(shape)
    if count > 1 or count * _item_bytes(dtype) > _EMPTY_ARRAY_BYTES:
        raise _Refused(
            f"numpy _reconstruct of shape {shape!r} and dtype {dtype!r} (numpy pickles make an empty array, then "
            "its data: a shape or a sub-array dtype alone would allocate memory the file does not hold)"
        )
    from numpy._core.multiarray import _reconstruct

    return _reconstruct(_real(subtype), shape, dtype)


def _numpy_scalar(dtype: Any, *args: Any) -> Any:
    import numpy as np

    if isinstance(dtype, np.dtype) and dtype.kind != "O":
        data = args[0] if args else b""
        if not isinstance(data, (bytes, bytearray)) or len(data) != dtype.itemsize:
            raise _Refused(f"numpy scalar of dtype {dtype} from {len(data) if isinstance(data, bytes) else '?'} bytes")
    from numpy._core.multiarray import scalar

    return scalar(dtype, *args)


def _check_array_state(state: Any) -> None:
    """The state an ndarray's ``__setstate__`` gets (BUILD) must hold the data its shape and
    dtype declare, so that setting it allocates only what the file holds (numpy itself
    crashes on an object array whose list is shorter than its shape)."""
    import numpy as np

    if not isinstance(state, tuple) or len(state) not in (4, 5):
        raise _Refused(f"numpy array state of a {type(state).__name__} (not numpy's 4- or 5-tuple)")
    shape, dtype, _fortran, data = state[-4:]
    if not (isinstance(shape, tuple) and all(isinstance(n, int) and n >= 0 for n in shape)):
        raise _Refused(f"numpy array state of shape {shape!r}")
    if not isinstance(dtype, np.dtype):
        raise _Refused(f"numpy array state with a dtype of type {type(dtype).__name__}")
    count = math.prod(shape)
    if dtype.hasobject:
        if not (isinstance(data, list) and len(data) == count) or dtype.kind != "O":
            raise _Refused(f"numpy object array state of shape {shape!r} whose list does not hold {count:,} items")
    elif not isinstance(data, (bytes, bytearray, str)) or len(data) != count * dtype.itemsize:
        size = len(data) if isinstance(data, (bytes, bytearray, str)) else type(data).__name__
        raise _Refused(
            f"numpy array state of shape {shape!r} and dtype {dtype} ({count * dtype.itemsize:,} bytes) from {size} "
            "bytes of data"
        )


def _codecs_encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    import codecs

    if not isinstance(obj, str) or str(encoding).replace("_", "-").lower() not in ("latin1", "latin-1"):
        raise _Refused(f"_codecs.encode of a {type(obj).__name__} to {encoding!r} (protocol 2 bytes are latin-1 str)")
    return codecs.encode(obj, "latin-1", errors)


def _guarded_global(module: str, name: str, obj: Any, allowed: bool = False) -> Any:
    """The object a pickle gets for an allowed global: guarded where calling it could make
    something far larger than the file. A class of ``allow`` (``allowed``) or of networkx is
    only rebuilt from its state (``cls.__new__(cls)``, then its state set), never called with
    arguments; a function of ``allow`` gets plain data."""
    if module == "builtins" and name in _CONTAINERS:
        return _Guarded(obj, _check_container)
    if module == "builtins" and name in ("bytes", "bytearray"):
        return _Guarded(obj, _check_bytes)
    if (module, name) == ("numpy", "ndarray"):
        return _Guarded(obj, _never_called)
    if (module, name) == ("copyreg", "_reconstructor"):
        return _reconstructor
    if (module, name) == ("numpy._core.multiarray", "_reconstruct"):
        return _numpy_reconstruct
    if (module, name) == ("_codecs", "encode"):
        return _codecs_encode
    if (module, name) == ("numpy._core.multiarray", "scalar"):
        return _numpy_scalar
    if allowed and isinstance(obj, type):
        return _Guarded(obj, _no_arguments)
    if allowed and callable(obj):
        return _GuardedFunction(obj)
    return obj


class _RestrictedUnpickler(pickle._Unpickler):
    """An unpickler that resolves only allowlisted globals and checks the state an array is
    given; see :func:`load_pickle_restricted`. It is pickle's Python unpickler (the C one
    gives no hook on BUILD): about as fast on data files, whose time goes into large byte
    strings, not opcodes."""

    allowed: frozenset[tuple[str, str]] = frozenset()
    dispatch = dict(pickle._Unpickler.dispatch)  # noqa: RUF012  # pickle's own table, copied per class

    def load_build(self) -> None:
        import numpy as np

        stack = self.stack  # type: ignore[attr-defined]  # pickle's Python unpickler, not in typeshed
        if len(stack) >= 2 and isinstance(stack[-2], np.ndarray):
            _check_array_state(stack[-1])
        super().load_build()  # type: ignore[misc]

    dispatch[pickle.BUILD[0]] = load_build  # type: ignore[assignment]

    def _new_object(self, cls: Any, args: Any, kwargs: Any) -> None:
        """NEWOBJ / NEWOBJ_EX: ``cls.__new__(cls, *args, **kwargs)``, for the classes that
        are rebuilt from their state only, without arguments (``ndarray.__new__(ndarray,
        shape)`` would allocate any shape)."""
        if not (isinstance(cls, _Guarded) and cls.check is _no_arguments):
            raise _Refused(f"{getattr(_real(cls), '__name__', cls)}.__new__ (only allowed classes are made so)")
        _no_arguments(cls.kind, tuple(args), dict(kwargs))
        kind: Any = cls.kind
        self.append(kind.__new__(kind))  # type: ignore[attr-defined]  # pickle's Python unpickler

    def load_newobj(self) -> None:
        stack = self.stack  # type: ignore[attr-defined]
        args = stack.pop()
        self._new_object(stack.pop(), args, {})

    def load_newobj_ex(self) -> None:
        stack = self.stack  # type: ignore[attr-defined]
        kwargs = stack.pop()
        args = stack.pop()
        self._new_object(stack.pop(), args, kwargs)

    dispatch[pickle.NEWOBJ[0]] = load_newobj  # type: ignore[assignment]
    dispatch[pickle.NEWOBJ_EX[0]] = load_newobj_ex  # type: ignore[assignment]

    def find_class(self, module: str, name: str) -> Any:
        module = {"__builtin__": "builtins", "copy_reg": "copyreg"}.get(module, module)
        if module.startswith("numpy.core."):  # numpy 1.x module paths, renamed in numpy 2
            module = "numpy._core." + module[len("numpy.core."):]
        if module == "builtins" and name in _BUILTIN_TYPES:
            return _guarded_global(module, name, super().find_class(module, name))
        if (module, name) in _OTHER_GLOBALS:
            return _guarded_global(module, name, super().find_class(module, name))
        if (module, name) in self.allowed:
            return _guarded_global(module, name, super().find_class(module, name), allowed=True)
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
                return _Guarded(obj, _no_arguments)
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
        size = path.stat().st_size
    except FileNotFoundError:
        raise DataError(f"{path} does not exist") from None
    except OSError as err:
        raise DataError(f"{path} cannot be read: {err.strerror or err}") from None
    if size > MAX_PICKLE_BYTES:
        raise DataError(f"{path}: refusing to unpickle {size:,} bytes (at most {MAX_PICKLE_BYTES:,})")
    try:
        with open(path, "rb") as f:
            unpickler = _RestrictedUnpickler(f, encoding="latin1")
            unpickler.allowed = frozenset(allow)
            return unpickler.load()
    except _Refused as err:
        raise DataError(f"{path}: refusing to unpickle: it calls {err}") from None
    except _ForbiddenGlobal as err:
        raise DataError(
            f"{path}: refusing to unpickle: it names the global {err.qualified!r}, which is not a "
            "networkx graph class, a numpy array type, a builtin type or one of the types this file "
            "may hold (loading it could run arbitrary code)"
        ) from None
    except FileNotFoundError:
        raise DataError(f"{path} does not exist") from None
    except ImportError:  # networkx missing: the message says what to install
        raise
    except Exception as err:  # OverflowError, LookupError, MemoryError...: all mean "not readable"
        raise DataError(f"{path} is not a readable pickle: {type(err).__name__}: {err}") from None
