"""The errors this package raises on purpose, in one hierarchy (as Gymnasium's ``error.py``).

::

    DAVNavError                      every error raised here on purpose
    ├── InputError (ValueError)      a bad value: an argument, a flag, a config field
    │   ├── ModelFileError           a model file that is missing, unreadable or of the wrong kind
    │   │   └── UntrustedModelFileError  one that only unpickling could load (which can run code)
    │   └── DataError                a data file or folder that is missing or malformed
    └── InputTypeError (TypeError)   an argument of the wrong type

They subclass the builtin exceptions, so library callers catch ``ValueError`` or ``TypeError``
as usual.
The command line prints any :class:`DAVNavError` as one line and exits with code 2.
"""

from __future__ import annotations

__all__ = [
    "DAVNavError",
    "DataError",
    "InputError",
    "InputTypeError",
    "ModelFileError",
    "UntrustedModelFileError",
    "first_line",
]


class DAVNavError(Exception):
    """The base of every error sb3-davnav raises on purpose (not of its bugs)."""


class InputError(DAVNavError, ValueError):
    """A bad value given to sb3-davnav (an argument, a command-line flag, a config field):
    a ValueError for library callers, one line and exit code 2 on the command line."""


class InputTypeError(DAVNavError, TypeError):
    """An argument of the wrong type (a TypeError for library callers)."""


class ModelFileError(InputError):
    """A model file that is missing, unreadable, or of a kind that cannot act in the env."""


class UntrustedModelFileError(ModelFileError):
    """A model file that could be loaded only by unpickling some of it, which can run any
    code: refused unless the user trusts the file (``--trust-model-file``)."""


class DataError(InputError):
    """A data file or folder (scenes, episodes, sounds) that is missing or malformed; the
    message names the file."""


def first_line(error: BaseException) -> str:
    """The first line of ``error``'s message (its type's name when it has none), for the
    one-line reports of errors that wrap it."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
