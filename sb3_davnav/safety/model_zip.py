"""The model-zip checks: reading an SB3 model file's zip without unpickling anything. The
file and each entry are bounded before they are read (a zip bomb is refused unread), the JSON
entries parsed as JSON only, and the classes SB3 pickled into its ``data`` entry read from
the pickle's opcodes (:func:`pickled_class`), never by unpickling, and checked against the
allow-list of :func:`~sb3_davnav.safety.classes.known_policies` (:func:`policy_class_of`).
Problems raise :class:`~sb3_davnav.common.errors.ModelFileError` naming the file.
"""

from __future__ import annotations

import base64
import importlib
import io
import json
import os
import pickletools
import zipfile
from pathlib import Path
from typing import Any

from sb3_davnav.common.errors import ModelFileError, UntrustedModelFileError
from sb3_davnav.common.files import zip_size_problem
from sb3_davnav.safety.classes import known_policies

__all__ = [
    "MAX_JSON_ENTRY_BYTES",
    "MAX_MODEL_ENTRY_BYTES",
    "MAX_MODEL_FILE_BYTES",
    "MAX_MODEL_TOTAL_BYTES",
    "METADATA_ENTRY",
    "TRUST_HINT",
    "is_pickled",
    "open_model_zip",
    "pickled_class",
    "policy_class_of",
    "read_data",
    "read_entry",
    "read_file",
    "read_metadata",
]

METADATA_ENTRY = "sb3_davnav.json"
TRUST_HINT = "pass --trust-model-file (trust=True) only if you trust the file: unpickling it can run any code"
# Bounds on what reading a model file may allocate, checked before reading: the file (read
# whole, once), each entry as its zip declares it (the JSON ones smaller), all of them: far
# above the largest model the package makes (the full DAV-Nav; its size is in docs/design.md).
MAX_MODEL_FILE_BYTES = 2 * 1024**3
MAX_MODEL_ENTRY_BYTES = 2 * 1024**3
MAX_MODEL_TOTAL_BYTES = 4 * 1024**3
MAX_JSON_ENTRY_BYTES = 64 * 1024**2
_JSON_ENTRIES = ("data", METADATA_ENTRY, "_stable_baselines3_version", "system_info.txt")


def read_file(path: Path) -> bytes:
    if not path.is_file():
        raise ModelFileError(f"model file {str(path)!r} does not exist")
    try:
        size = path.stat().st_size
        if size > MAX_MODEL_FILE_BYTES:
            raise ModelFileError(f"{path} is {size:,} bytes, over the {MAX_MODEL_FILE_BYTES:,} a model file may be")
        return path.read_bytes()
    except OSError as error:
        raise ModelFileError(f"{path} cannot be read ({error.strerror or error})") from None


def open_model_zip(path: Path, content: bytes | None = None) -> zipfile.ZipFile:
    """The zip of a model file (of ``content``, the file's bytes, when given)."""
    source: Any = io.BytesIO(read_file(path) if content is None else content)
    try:
        archive = zipfile.ZipFile(source)
        names = archive.namelist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as error:
        problem = f"not a readable zip archive: {error}"
        raise ModelFileError(f"{path} is not a Stable-Baselines3 model file ({problem})") from None
    if "data" not in names:
        archive.close()
        raise ModelFileError(f"{path} is not a Stable-Baselines3 model file (it has no 'data' entry)")
    size_problem = zip_size_problem(
        archive, MAX_MODEL_ENTRY_BYTES, MAX_MODEL_TOTAL_BYTES, dict.fromkeys(_JSON_ENTRIES, MAX_JSON_ENTRY_BYTES)
    )
    if size_problem is not None:
        archive.close()
        raise ModelFileError(f"{path} is refused unread: {size_problem}")
    return archive


def read_entry(archive: zipfile.ZipFile, name: str, path: Path) -> bytes:
    try:
        return archive.read(name)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, RuntimeError) as error:  # truncated, bad CRC
        raise ModelFileError(f"{path}: its {name!r} entry cannot be read ({error}); the file is damaged") from None


def read_metadata(path: str | os.PathLike, content: bytes | None = None) -> dict | None:
    """The ``sb3_davnav.json`` entry of a model file, or None when it has none."""
    with open_model_zip(Path(path), content) as archive:
        if METADATA_ENTRY not in archive.namelist():
            return None
        try:
            metadata = json.loads(read_entry(archive, METADATA_ENTRY, Path(path)))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ModelFileError(f"{path}: its {METADATA_ENTRY} is not valid JSON ({error})") from None
    if not isinstance(metadata, dict):
        raise ModelFileError(f"{path}: its {METADATA_ENTRY} must hold a JSON object, got {type(metadata).__name__}")
    return metadata


def pickled_class(b64: str) -> tuple[str, str] | None:
    """(module, name) of a class pickled by reference, read without unpickling."""
    try:
        data = base64.b64decode(b64)
        strings: list[str] = []
        for op, arg, _ in pickletools.genops(data):
            if op.name == "GLOBAL":
                module, name = str(arg).split(" ", 1)
                return module, name
            if op.name in ("SHORT_BINUNICODE", "BINUNICODE", "UNICODE", "BINUNICODE8"):
                strings.append(str(arg))
            elif op.name == "STACK_GLOBAL" and len(strings) >= 2:
                return strings[-2], strings[-1]
    except Exception:  # a corrupt or unusual pickle: the caller reports it
        return None
    return None


def read_data(path: Path, content: bytes) -> dict:
    with open_model_zip(path, content) as archive:
        raw = read_entry(archive, "data", path)
    try:
        data = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ModelFileError(f"{path}: its 'data' entry is not valid JSON ({error})") from None
    if not isinstance(data, dict):
        raise ModelFileError(f"{path}: its 'data' entry must hold a JSON object, got {type(data).__name__}")
    return data


def is_pickled(value: Any) -> bool:
    return isinstance(value, dict) and ":serialized:" in value


def policy_class_of(path: Path, content: bytes | None = None, trust: bool = False) -> tuple[str, str, dict, type]:
    """(module, class name, data dict, class) of the policy in a model file; checks that it
    is a recurrent actor-critic policy. Untrusted, the class must be one of
    :func:`_known_policies` (compared by name: nothing the file names is imported)."""
    content = read_file(path) if content is None else content
    data = read_data(path, content)
    entry: Any = data.get("policy_class")
    found = pickled_class(entry.get(":serialized:", "")) if is_pickled(entry) else None
    if found is None:
        raise ModelFileError(f"{path}: cannot tell which policy class it holds (no importable policy_class)")
    module, name = found
    wrong_kind = (
        f"{path} holds a {module}.{name} policy, not a recurrent navigation policy: sb3-davnav needs a "
        "RecurrentPPO / DAVNavPPO model with a recurrent policy (e.g. DAVNavPolicy)"
    )
    cls = known_policies().get((module, name))
    if cls is None and not trust:
        raise UntrustedModelFileError(f"{wrong_kind}; if it is a recurrent policy of another package, {TRUST_HINT}")
    if cls is None:
        try:
            cls = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError) as error:
            raise ModelFileError(f"{path} holds a policy {module}.{name} that cannot be imported ({error})") from None
        from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

        if not (isinstance(cls, type) and issubclass(cls, RecurrentActorCriticPolicy)):
            raise ModelFileError(wrong_kind)
    return module, name, data, cls
