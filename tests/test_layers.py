"""The package's layers: imports run one way (each module imports only modules of its own or
a lower layer, also inside functions), there are no import cycles, and ``import sb3_davnav``
stays light (no torch, no Stable-Baselines3)."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "sb3_davnav"

# Lowest first. A module belongs to the last (longest) prefix that names it.
LAYERS: list[tuple[str, ...]] = [
    ("sb3_davnav.common", "sb3_davnav.common.errors"),
    ("sb3_davnav.common.validation", "sb3_davnav.common.versions"),
    (
        "sb3_davnav.common.files",
        "sb3_davnav.common.caching",
        "sb3_davnav.common.threads",
        "sb3_davnav.common.progress",
        "sb3_davnav.common.statistics",
        "sb3_davnav.common.synthetic",
    ),
    ("sb3_davnav.world",),
    ("sb3_davnav.safety",),
    ("sb3_davnav.datasets",),
    ("sb3_davnav.envs",),
    # The package itself: it registers the envs and exports the names above it lazily
    # (importlib, on first use), so its eager imports stop at envs.
    ("sb3_davnav",),
    ("sb3_davnav.policies",),
    ("sb3_davnav.algorithms",),
    ("sb3_davnav.formats",),
    ("sb3_davnav.evaluation",),
    ("sb3_davnav.training",),
    ("sb3_davnav.benchmarks",),
    ("sb3_davnav.cli", "sb3_davnav.__main__"),
]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _layer(module: str) -> int:
    best, found = -1, None
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, found = len(prefix), index
    assert found is not None, f"{module} belongs to no layer: add it to LAYERS"
    return found


def _is_type_checking(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _run_nodes(tree: ast.AST):
    """Every node of ``tree`` but those under ``if TYPE_CHECKING:`` (never run)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        if _is_type_checking(node):
            stack.extend(node.orelse)  # type: ignore[attr-defined]
            continue
        stack.extend(ast.iter_child_nodes(node))


def _imports(module: str) -> set[str]:
    """The package modules ``module`` imports when it runs, anywhere in its code (functions
    included; ``if TYPE_CHECKING:`` blocks, which only type checkers read, left out)."""
    tree = ast.parse(MODULES[module].read_text(), filename=str(MODULES[module]))
    found: set[str] = set()
    for node in _run_nodes(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{module}: relative imports are not used here"
            base = node.module or ""
            # `from package import submodule` imports the submodule.
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        found.update(name for name in names if name == "sb3_davnav" or name.startswith("sb3_davnav."))
    found.discard(module)
    return found


GRAPH = {module: _imports(module) for module in MODULES}


def test_every_module_has_a_layer():
    for module in MODULES:
        _layer(module)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_module_imports_nothing_from_a_layer_above_it(module):
    upward = sorted(target for target in GRAPH[module] if _layer(target) > _layer(module))
    assert not upward, f"{module} (layer {_layer(module)}) imports {upward} from above it"


def test_there_are_no_import_cycles():
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(GRAPH.get(module, ())):
            if state.get(target) == 1:
                cycle = [*path[path.index(target):], target] if target in path else [module, target]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if target not in state:
                visit(target, [*path, target])
        state[module] = 2

    for module in sorted(GRAPH):
        if module not in state:
            visit(module, [module])


def test_the_layer_test_sees_function_level_imports():
    # evaluation imports model files at module level, the planner only inside functions.
    assert "sb3_davnav.formats.model_files" in GRAPH["sb3_davnav.evaluation.evaluate"]
    assert "sb3_davnav.envs.wrappers" in GRAPH["sb3_davnav.envs"]


def _loaded_by_import(condition: str) -> str:
    """The modules ``import sb3_davnav`` loads in a fresh interpreter for which ``condition``
    (a Python expression of ``m``, a module name) holds, as the printed sorted list."""
    code = f"import sys, sb3_davnav\nprint(sorted(m for m in sys.modules if {condition}))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_importing_the_package_loads_no_torch_or_stable_baselines3():
    assert _loaded_by_import("m.split('.')[0] in ('torch', 'stable_baselines3', 'sb3_contrib')") == "[]"


def test_every_lazily_exported_name_resolves():
    import sb3_davnav

    for name in sb3_davnav._LAZY:
        assert getattr(sb3_davnav, name) is not None, name
    assert sb3_davnav.DAVNavPPO.__module__ == "sb3_davnav.algorithms.ppo"
    assert sb3_davnav.__all__ == sorted(sb3_davnav._LAZY)
    assert "SoundBank" in dir(sb3_davnav) and "AudioGoalEnv" in sb3_davnav.__all__
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        _ = sb3_davnav.Nope


def test_the_public_names_are_written_once_in_the_stub():
    # Type checkers read __init__.pyi; the package reads the same file at import, so the two
    # cannot disagree. The module itself names no public class.
    face = MODULES["sb3_davnav"].read_text()
    assert "SoundBank" not in face and "DAVNavPPO" not in face
    import sb3_davnav

    for name, (module, attr) in sb3_davnav._LAZY.items():
        assert getattr(importlib.import_module(module), attr) is getattr(sb3_davnav, name), name


def test_the_top_level_is_a_table_of_contents():
    # The package's face, its command line and subpackages: no loose modules stacked up.
    loose = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert loose == ["__init__.py", "__main__.py", "cli.py"], loose


def test_no_module_imports_the_package_face():
    # The face exports lazily from the subpackages; importing it from inside would loop back.
    importers = sorted(m for m, targets in GRAPH.items() if "sb3_davnav" in targets and m != "sb3_davnav.__main__")
    assert not importers, importers


def test_importing_the_package_loads_neither_scipy_signal_nor_the_soundspaces_reader():
    assert _loaded_by_import(
        "m == 'scipy.signal' or m == 'sb3_davnav.datasets.export'"
        " or m.startswith('sb3_davnav.datasets.soundspaces') or m.split('.')[0] == 'networkx'"
    ) == "[]"
    # ...and they are there when used.
    lazy = "import sb3_davnav.datasets as d; print(d.SoundSpacesSource.__module__, d.export_soundspaces.__module__)"
    done = subprocess.run([sys.executable, "-c", lazy], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["sb3_davnav.datasets.soundspaces", "sb3_davnav.datasets.export"], done.stderr
