"""The literal parser: rl-zoo's ``policy_kwargs`` (and ``normalize``) strings read as plain
data without eval (literals, ``dict(...)`` calls, allow-listed class names kept as dotted
names), and plain data checked as such (:func:`plain_policy_kwargs`).
"""

from __future__ import annotations

import ast
import numbers
from typing import Any, cast

from sb3_davnav.common.errors import InputError
from sb3_davnav.safety.classes import class_name, is_class_key, resolve_class

__all__ = ["NotPlain", "parse_literal", "plain_data", "plain_policy_kwargs"]

# How rl-zoo's policy_kwargs strings name modules (the names it puts in scope).
_ALIASES = {"nn": "torch.nn", "th": "torch", "torch": "torch"}


class NotPlain(Exception):
    """A part of an expression the literal parser does not admit (its text)."""


def parse_literal(text: str, where: str, what: str = "policy_kwargs") -> Any:
    """``text`` (a Python expression) as plain data, without eval: literals, lists, string-keyed
    dicts, ``dict(key=...)`` calls, and class names (``nn.ReLU``, ``th.nn.Tanh``,
    ``sb3_davnav.policies.DAVNavExtractor``,
    ``importlib.import_module('sb3_davnav.policies').DAVNavExtractor``) of the allow-list of
    :func:`~sb3_davnav.safety.classes.resolve_class`, kept as dotted names, at ``*_class`` /
    ``*_fn`` keys only.

    :raises NotPlain: naming the first part that is anything else (the caller refuses it, or
        evaluates a trusted string);
    :raises InputError: for text that is no expression, or too deep or long to read.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
        return _parse_node(tree.body, where, what, None)
    except SyntaxError as error:
        raise InputError(f"{where}: {what} is not a Python expression ({error.msg}): {text[:200]!r}") from None
    except (RecursionError, MemoryError, ValueError) as error:  # nested too deep, a number too long
        if isinstance(error, InputError):
            raise
        raise InputError(
            f"{where}: {what} is too deeply nested or too long to read ({len(text):,} characters)"
        ) from None


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` of a Name/Attribute chain, with ``importlib.import_module('m').X`` as
    ``m.X``; None for anything else."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        inner = node.value
        if (
            isinstance(inner, ast.Call)
            and _dotted(inner.func) == "importlib.import_module"
            and len(inner.args) == 1
            and not inner.keywords
            and isinstance(inner.args[0], ast.Constant)
            and isinstance(inner.args[0].value, str)
        ):
            return f"{inner.args[0].value}.{node.attr}"
        base = _dotted(inner)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _parse_node(node: ast.AST, where: str, what: str, key: Any) -> Any:
    if isinstance(node, ast.Constant) and (node.value is None or isinstance(node.value, (bool, int, float, str))):
        return node.value
    if (
        isinstance(node, ast.UnaryOp)
        and isinstance(node.op, (ast.USub, ast.UAdd))
        and isinstance(node.operand, ast.Constant)
        and type(node.operand.value) in (int, float)
    ):
        number = cast(float, node.operand.value)
        return -number if isinstance(node.op, ast.USub) else number
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_parse_node(e, where, what, key) for e in node.elts]
    if isinstance(node, ast.Dict):
        out = {}
        for k, v in zip(node.keys, node.values):
            if not (isinstance(k, ast.Constant) and isinstance(k.value, str)):
                raise NotPlain(ast.unparse(node))
            out[k.value] = _parse_node(v, where, what, k.value)
        return out
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(kw.arg is None for kw in node.keywords):
            raise NotPlain(ast.unparse(node))
        return {kw.arg: _parse_node(kw.value, where, what, kw.arg) for kw in node.keywords}
    name = _dotted(node)
    if name is not None and name not in ("True", "False", "None"):
        root, _, rest = name.partition(".")
        full = f"{_ALIASES[root]}.{rest}" if root in _ALIASES and rest else name
        try:
            resolve_class(full, "policy_kwargs class", where)
        except InputError:
            raise NotPlain(repr(ast.unparse(node))) from None
        if not is_class_key(key):
            raise InputError(f"{where}: {what}: a class ({full}) may only be the value of a *_class or *_fn key, "
                             f"not of {key!r}")
        return full
    raise NotPlain(repr(ast.unparse(node)))


def plain_policy_kwargs(value: Any, where: str, what: str = "policy_kwargs") -> dict:
    """``value`` (a mapping) as plain data: literals, lists and string-keyed dicts, each class
    (at a ``*_class`` / ``*_fn`` key) as its dotted name; anything else is refused."""
    if not isinstance(value, dict):
        raise InputError(f"{where}: {what} must be a mapping, got {type(value).__name__}")
    return plain_data(value, where, what)


def plain_data(value: Any, where: str, what: str, key: Any = None) -> Any:
    """``value`` as plain JSON data (see :func:`plain_policy_kwargs`); ``key`` is the key it
    is the value of (classes are allowed at class keys only)."""
    if isinstance(value, type) or (isinstance(value, str) and is_class_key(key)):
        if not is_class_key(key):
            shown = class_name(value) if isinstance(value, type) else value
            raise InputError(f"{where}: {what}: a class ({shown}) may only be the value of a "
                             f"*_class or *_fn key, not of {key!r}")
        return class_name(value) if isinstance(value, type) else value
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [plain_data(v, where, what, key) for v in value]
    if isinstance(value, dict):
        for k in value:
            if not isinstance(k, str):
                raise InputError(f"{where}: {what}: keys must be strings, got {k!r}")
        return {k: plain_data(v, where, what, k) for k, v in value.items()}
    raise InputError(f"{where}: {what}[{key!r}] must be a literal or a class, got a {type(value).__name__}")
