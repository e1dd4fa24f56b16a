"""The layering rule of ARCHITECTURE.md: a module imports only from its own layer or the layers below.

utils < geometry < maps < data < runtime = evaluation.metrics < learning = sim < evaluation < tasks.

Every ``import src...`` / ``from src... import`` is checked, including those inside functions, so
a lazy import cannot hide an upward dependency. Entry points (train.py, ...) are only started by
``src.tasks``: no lower module runs one as a subprocess.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.helpers.paths import ROOT

SRC = ROOT / "src"

# (package prefix, rank); the longest matching prefix wins
LAYERS = [
    ("src.utils", 0),
    ("src.geometry", 1),
    ("src.maps", 2),
    ("src.data", 3),
    ("src.runtime", 4),
    ("src.evaluation.metrics", 4),
    ("src.learning", 5),
    ("src.sim", 5),
    ("src.evaluation", 6),
    ("src.tasks", 7),
]
ENTRY_POINTS = ("train.py", "simulate.py", "evaluate.py", "export.py")


def layer_of(module: str) -> tuple[str, int] | None:
    best = None
    for prefix, rank in LAYERS:
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, rank)
    return best


def module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(tree: ast.AST, package: str) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: resolve against the importing package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.append((node.lineno, name))
            # `from src.x import y` where y is a module counts as importing src.x.y
            out += [(node.lineno, f"{name}.{alias.name}") for alias in node.names]
    return [(line, name) for line, name in out if name == "src" or name.startswith("src.")]


def source_files() -> list[Path]:
    """Every module under src/ except the package root, which holds no code."""
    return sorted(p for p in SRC.rglob("*.py") if "__pycache__" not in p.parts and p != SRC / "__init__.py")


def upward_imports(path: Path, root: Path = ROOT) -> list[str]:
    module = module_name(path, root)
    own = layer_of(module)
    if own is None:
        return [f"{path.relative_to(root)}: module {module} is in no layer of LAYERS"]
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text(), filename=str(path))
    problems = []
    for line, name in imported_modules(tree, package):
        target = layer_of(name)
        if target is not None and target[1] > own[1]:
            problems.append(f"{path.relative_to(root)}:{line}: {own[0]} (layer {own[1]}) imports {name} "
                            f"({target[0]}, layer {target[1]})")
    return problems


def entry_point_launches(path: Path) -> list[str]:
    module = module_name(path)
    if module.startswith("src.tasks"):
        return []
    tree = ast.parse(path.read_text(), filename=str(path))
    return [f"{path.relative_to(ROOT)}:{node.lineno}: starts {node.value} (only src.tasks runs entry points)"
            for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
            and node.value.strip().endswith(ENTRY_POINTS) and " " not in node.value.strip()]


def test_every_source_file_is_in_a_layer():
    assert all(layer_of(module_name(p)) is not None for p in source_files())


def test_no_upward_imports():
    problems = [problem for path in source_files() for problem in upward_imports(path)]
    assert not problems, "upward imports:\n" + "\n".join(problems)


def test_only_tasks_start_entry_points():
    problems = [problem for path in source_files() for problem in entry_point_launches(path)]
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("source, expected", [
    ("import src.tasks.train\n", 1),
    ("from src.tasks import train\n", 1),
    ("def f():\n    from src.sim.lgpr import dataset\n", 1),
    ("from src.geometry.angles import wrap_angle\n", 0),
])
def test_checker_sees_upward_imports(tmp_path, source, expected):
    """The checker itself: a data-layer module importing upwards is caught, also lazily."""
    path = tmp_path / "src" / "data" / "probe.py"
    path.parent.mkdir(parents=True)
    path.write_text(source)
    assert bool(upward_imports(path, root=tmp_path)) == bool(expected)
