"""The package's floors, read from its import graph (`ast`, every module under
`jaxcontinuum/`, relative and absolute imports, also those inside functions): the library
never imports the command line, presets are robot data only, and the engine imports no
model family."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "jaxcontinuum"
MODEL_FAMILIES = ("rod", "lumped", "arc", "vertebra")
# What presets (numbers with sources, builders) must not need.
NOT_FOR_PRESETS = ("cli", "_sweep", "_batch", "_scheduling", "_calibrate", "plot")
ALLOWED: set = set()
# Private parts of the I/O floor (`jaxcontinuum.io`): the robot-description format.
IO_FLOOR = ("_description",)


def _module_name(path: Path) -> str:
    parts = ["jaxcontinuum", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, source: str | None = None) -> set[str]:
    """Every module `path` imports (absolute names), wherever the import statement is;
    for `from X import name`, both `X` and `X.name` (the name may be a submodule)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text() if source is None else source, str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            out.add(module)
            out.update(f"{module}.{alias.name}" for alias in node.names)
    return {m for m in out if m == "jaxcontinuum" or m.startswith("jaxcontinuum.")}


def _under(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def violations(modules: dict[str, set[str]]) -> list[str]:
    """The imports that break a floor, as `importer -> imported: why`."""
    bad = []
    for importer, targets in sorted(modules.items()):
        parts = importer.split(".")
        in_cli = _under(importer, "jaxcontinuum.cli")
        in_presets = _under(importer, "jaxcontinuum.presets")
        # The engine: the package's private top-level modules and subpackages
        # (`_model`, `_solve`, `_solver/`, `_batch`, ...), except those of the I/O floor
        # beside `io.py`, which reads and writes every family's robots.
        in_engine = len(parts) >= 2 and parts[1].startswith("_") and parts[1] not in ("__init__", *IO_FLOOR)
        for target in sorted(targets):
            if any((importer, t) in ALLOWED for t in _prefixes(target)):
                continue
            if not in_cli and _under(target, "jaxcontinuum.cli"):
                bad.append(f"{importer} -> {target}: the library imports the command line")
            if in_presets and any(_under(target, f"jaxcontinuum.{m}") for m in NOT_FOR_PRESETS):
                bad.append(f"{importer} -> {target}: presets are robot data only")
            if in_engine and any(_under(target, f"jaxcontinuum.{m}") for m in (*MODEL_FAMILIES, "presets")):
                bad.append(f"{importer} -> {target}: the engine imports a model or preset")
    return bad


def _prefixes(target: str):
    """`target` and its parent modules (`a.b.c` -> `a.b.c`, `a.b`, `a`)."""
    parts = target.split(".")
    return [".".join(parts[:k]) for k in range(len(parts), 0, -1)]


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): imports_of(p) for p in sorted(ROOT.rglob("*.py"))}


def test_every_module_is_read():
    graph = _graph()
    assert "jaxcontinuum.cli" in graph and "jaxcontinuum._batch" in graph
    assert "jaxcontinuum.cli._adapters._rod" in graph
    # The command line's own imports are found, relative ones included.
    assert "jaxcontinuum._batch" in graph["jaxcontinuum.cli.solve"]


def test_no_import_runs_up_a_floor():
    assert violations(_graph()) == []


@pytest.mark.parametrize(
    "importer, source, why",
    [
        ("_batch.py", "def f():\n    from .cli import _cache\n", "the library imports the command line"),
        ("io.py", "import jaxcontinuum.cli.solve\n", "the library imports the command line"),
        ("presets/_rao2021.py", "from .._sweep import sample_tensions\n", "presets are robot data only"),
        ("presets/_snake.py", "from ..plot import draw_robots\n", "presets are robot data only"),
        ("_jacobian.py", "from .rod import TendonRobot\n", "the engine imports a model or preset"),
        ("_solve.py", "from . import presets\n", "the engine imports a model or preset"),
    ],
)
def test_a_bad_import_is_caught(importer, source, why):
    """Each floor fails on an import that breaks it (inside a function too)."""
    path = ROOT / importer
    graph = _graph()
    graph[_module_name(path)] = imports_of(path, source)
    assert any(why in v for v in violations(graph))
