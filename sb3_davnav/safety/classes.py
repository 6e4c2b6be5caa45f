"""The class allow-lists: which classes a config (an rl-zoo file, a run folder's ``run.json``)
may name, which policy classes a model file may hold, which globals a VecNormalize pickle may
name. Every entry is a string, resolved only when used (so this module imports nothing above
``common``); ``trust=True`` (``--trust-model-file``) lifts the package limit.
"""

from __future__ import annotations

import importlib
from typing import Any

from sb3_davnav.common.errors import InputError

__all__ = [
    "NAME_KINDS",
    "POLICY_MODULES",
    "TRUST_CONFIG_HINT",
    "VECNORMALIZE_GLOBALS",
    "class_name",
    "import_dotted",
    "is_class_key",
    "known_policies",
    "resolve_class",
    "resolve_policy_kwargs",
]

# A config names classes by dotted paths. Untrusted, a name is resolved only to a class of
# these packages that is of the kind its entry needs: nothing else is imported, nothing the
# name points to is called. --trust-model-file (trust=True) lifts the package limit, as
# rl-zoo itself imports any name.
_POLICY_PACKAGES = ("sb3_davnav", "sb3_contrib")
_SB3_PACKAGES = ("sb3_davnav", "stable_baselines3", "sb3_contrib")
NAME_KINDS: dict[str, tuple[tuple[str, ...], str]] = {
    # what: (packages whose classes are allowed, the base class, as module:name)
    "policy": (_POLICY_PACKAGES, "sb3_contrib.common.recurrent.policies:RecurrentActorCriticPolicy"),
    "callback": (_SB3_PACKAGES, "stable_baselines3.common.callbacks:BaseCallback"),
    "env_wrapper": (("gymnasium.wrappers", *_SB3_PACKAGES), "gymnasium:Wrapper"),
    "policy_kwargs class": (("torch.nn", "torch.optim", *_SB3_PACKAGES), "torch.nn:Module|torch.optim:Optimizer"),
}
TRUST_CONFIG_HINT = "pass --trust-model-file (trust=True) only if you trust it: that imports and runs the named code"
_CLASS_KEY_SUFFIXES = ("_class", "_fn")

# The modules whose recurrent actor-critic policies a model file may hold untrusted.
POLICY_MODULES = ("sb3_contrib.common.recurrent.policies", "sb3_davnav.policies", "sb3_davnav.policies.recurrent")

# The globals a VecNormalize pickle names (SB3 2.x, numpy 2): its class, its running
# statistics, the spaces it keeps and the random generator of its spaces. The restricted
# unpickler rebuilds these classes from their state only, never calls them with arguments.
VECNORMALIZE_GLOBALS = frozenset(
    {
        ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"),
        ("stable_baselines3.common.running_mean_std", "RunningMeanStd"),
        ("collections", "OrderedDict"),
        ("gymnasium.spaces.box", "Box"),
        ("gymnasium.spaces.dict", "Dict"),
        ("gymnasium.spaces.discrete", "Discrete"),
        ("numpy.random._pcg64", "PCG64"),
        ("numpy.random._pickle", "__bit_generator_ctor"),
        ("numpy.random._pickle", "__generator_ctor"),
        ("numpy.random.bit_generator", "SeedSequence"),
        ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    }
)


def _bases(kind: str) -> tuple[type, ...]:
    out = []
    for item in NAME_KINDS[kind][1].split("|"):
        module, _, name = item.partition(":")
        out.append(getattr(importlib.import_module(module), name))
    return tuple(out)


def _within(name: str, packages: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def import_dotted(name: str, what: str, where: str) -> Any:
    """The object a dotted path names (``package.module.Name``); ``what`` and ``where``
    name it in the error when it cannot be imported."""
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as error:
        raise InputError(f"{where}: {what} {name!r} cannot be imported ({error})") from None


def resolve_class(name: Any, what: str, where: str, trust: bool = False) -> type:
    """The class a config's dotted ``name`` gives its ``what`` entry (``policy``,
    ``callback``, ``env_wrapper``, ``policy_kwargs class``). Untrusted, only a class of the
    packages :data:`NAME_KINDS` lists for ``what``, of its base class, defined there (not one
    they import), by a path with no private part; anything else is refused with an
    :class:`InputError` naming --trust-model-file, before anything is imported."""
    packages, base_text = NAME_KINDS[what]
    bases = _bases(what)
    allowed = f"a {base_text.replace('|', ' or ').replace(':', '.')} subclass of {', '.join(packages)}"
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: {what} must be a dotted class name ({allowed}), got {name!r}")
    parts = name.split(".")
    plain = len(parts) >= 2 and all(p.isidentifier() and not p.startswith("_") for p in parts)
    if not trust and not (plain and _within(name, packages)):
        raise InputError(f"{where}: {what} {name!r} is not {allowed}; {TRUST_CONFIG_HINT}")
    obj = import_dotted(name, what, where)
    if not (isinstance(obj, type) and issubclass(obj, bases)):
        raise InputError(f"{where}: {what} {name!r} is not {allowed}")
    if not trust and not _within(obj.__module__, packages):
        raise InputError(f"{where}: {what} {name!r} is defined in {obj.__module__}, not in {', '.join(packages)}; "
                         f"{TRUST_CONFIG_HINT}")
    return obj


def class_name(cls: type) -> str:
    """The dotted name a config stores for a class."""
    return f"{cls.__module__}.{cls.__qualname__}"


def is_class_key(key: Any) -> bool:
    """Whether a policy_kwargs key takes a class (``activation_fn``, ``*_class``): its value
    is stored as a dotted name."""
    return isinstance(key, str) and key.endswith(_CLASS_KEY_SUFFIXES)


def resolve_policy_kwargs(kwargs: dict, where: str, trust: bool = False) -> dict:
    """Plain policy_kwargs (:func:`sb3_davnav.safety.literals.plain_policy_kwargs`) with each
    dotted name at a class key resolved (:func:`resolve_class`)."""

    def resolve(value: Any, key: Any) -> Any:
        if isinstance(value, str) and is_class_key(key):
            return resolve_class(value, "policy_kwargs class", f"{where}: policy_kwargs {key}", trust)
        if isinstance(value, list):
            return [resolve(v, key) for v in value]
        if isinstance(value, dict):
            return {k: resolve(v, k) for k, v in value.items()}
        return value

    return resolve(dict(kwargs), None)


def known_policies() -> dict[tuple[str, str], type]:
    """The recurrent actor-critic policies of :data:`POLICY_MODULES`, by the (module,
    qualified name) a pickle names them with: the policies a model file may hold untrusted."""
    base = _bases("policy")
    found = {}
    for module_name in POLICY_MODULES:
        for value in vars(importlib.import_module(module_name)).values():
            if isinstance(value, type) and issubclass(value, base):
                found[(value.__module__, value.__qualname__)] = value
    return found
