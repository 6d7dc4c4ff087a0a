"""The package's layers hold: no module imports a higher layer, and no two modules import each
other, even through others (docs/ARCHITECTURE.md); and no module is over 500 lines.

Three checks of the imports. No cycle among the files: every import counts, in functions and under
`TYPE_CHECKING` too (a type-only cycle is still two modules that cannot be read apart). Statically, every `import` of a pst module anywhere in a file (functions
included, `if TYPE_CHECKING:` blocks excepted: type-only references run nothing) names the
same or a lower layer. Dynamically, each layer's modules import in a fresh interpreter in
which every higher layer is blocked, so an import the static scan cannot see (one built at
run time, or through a third-party module) is caught too.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pst

# Lowest first. A module may import its own layer and the layers below it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("pst", "pst._native", "pst._archive_commit", "pst.fileio", "pst.device", "pst.provenance"),
    ("pst.transforms",),
    ("pst.envs",),
    ("pst.data",),
    ("pst.tasks",),
    ("pst.policies",),
    ("pst.train",),
    ("pst.eval",),
    ("pst.run", "pst.teleop", "pst.deploy"),
    ("pst.cli", "pst.__main__"),
)
_LEVEL = {name: i for i, layer in enumerate(LAYERS) for name in layer}
PACKAGE = Path(pst.__file__).parent
ARCHITECTURE = Path(__file__).resolve().parents[1] / "docs" / "ARCHITECTURE.md"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    rel = PACKAGE.parent.joinpath(*name.split("."))
    return rel.is_dir() or rel.with_suffix(".py").exists() or any(rel.parent.glob(rel.name + ".*.so"))


def _level(name: str) -> int:
    """The layer of module `name`: that of its top-level pst module (`pst.X`)."""
    key = ".".join(name.split(".")[:2])
    if key not in _LEVEL:
        raise KeyError(f"{key} is in no layer: add it to LAYERS in {__file__}")
    return _LEVEL[key]


def _imports(tree: ast.Module, *, type_only: bool = False) -> list[tuple[str, int]]:
    """`(module, line)` of each runtime import of a pst module in `tree`; with `type_only`, the
    imports under `if TYPE_CHECKING:` too."""
    found: list[tuple[str, int]] = []

    def visit(node: ast.AST) -> None:
        if not type_only and isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.extend((alias.name, node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.module, node.lineno))
            # `from pst import _native` imports a module; `from pst.train import Agent` a name.
            found.extend(
                (f"{node.module}.{alias.name}", node.lineno)
                for alias in node.names
                if _is_module(f"{node.module}.{alias.name}")
            )
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return [(name, line) for name, line in found if name == "pst" or name.startswith("pst.")]


SOURCES = sorted(PACKAGE.rglob("*.py"))


MAX_LINES = 500
"""No module of the package is longer (docs/ARCHITECTURE.md): a longer one is split by concern."""


def test_no_module_is_over_500_lines():
    files = [*SOURCES, *PACKAGE.rglob("*.pyi")]
    sizes = {str(p.relative_to(PACKAGE.parent)): len(p.read_text().splitlines()) for p in files}
    over = {path: n for path, n in sizes.items() if n > MAX_LINES}
    assert not over, f"modules over {MAX_LINES} lines (split them by concern): {over}"
    assert len(sizes) > 50 and "pst/_native.pyi" in sizes, f"the scan found too few modules: {sorted(sizes)}"


def test_every_module_has_a_layer():
    missing = {".".join(_module_name(p).split(".")[:2]) for p in SOURCES} - set(_LEVEL)
    assert not missing, f"modules in no layer: {sorted(missing)}; add them to LAYERS"


def test_the_layers_are_those_docs_architecture_md_lists():
    text = ARCHITECTURE.read_text()
    found = re.search(r"The Python packages are layers, lowest first: (.*?) at the top\.", text, re.S)
    assert found, f"{ARCHITECTURE} no longer lists the layers in the sentence this test reads"
    listed = [re.findall(r"`([^`]+)`", layer) for layer in found.group(1).split(";")]
    named = [{"pst" if name == "pst" else f"pst.{name}" for name in layer} for layer in listed]
    assert named == [set(layer) for layer in LAYERS]


def test_no_module_imports_a_higher_layer():
    violations = []
    for path in SOURCES:
        module = _module_name(path)
        for name, line in _imports(ast.parse(path.read_text(), str(path))):
            if _level(name) > _level(module):
                violations.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {module} imports {name}")
    assert not violations, "imports of a higher layer:\n" + "\n".join(violations)


def _file(name: str) -> str | None:
    """The module of SOURCES that `name` (a module, or a name in one) lives in."""
    modules = {_module_name(p) for p in SOURCES}
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle_between_modules():
    graph: dict[str, set[str]] = {}
    for path in SOURCES:
        module = _module_name(path)
        tree = ast.parse(path.read_text(), str(path))
        graph[module] = {f for name, _ in _imports(tree, type_only=True) if (f := _file(name)) not in (None, module)}
    assert not _cycles(graph), f"modules importing each other (through any chain): {_cycles(graph)}"


def test_the_cycle_check_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


# The child imports the layers bottom-up in one fresh interpreter: layer i's modules are imported
# while every layer above i is blocked (a meta-path finder raising ImportError), then layer i+1
# is unblocked. No module of layer i can have been imported earlier (the layers below had it
# blocked), so this is the same check as one interpreter per layer, at the cost of one import
# of torch and diffusers instead of one per layer.
_CHILD = """
import importlib, json, pkgutil, sys, traceback

layers = json.loads(sys.argv[1])
blocked = set()

class Block:
    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") for b in blocked):
            raise ImportError(f"{name} is a higher layer (blocked)")
        return None

sys.meta_path.insert(0, Block())
for i, layer in enumerate(layers):
    blocked = {name for higher in layers[i + 1 :] for name in higher}
    for top in layer:
        try:
            module = importlib.import_module(top)
            if top != "pst":  # the root package's submodules are the other layers
                for info in pkgutil.walk_packages(getattr(module, "__path__", []), top + "."):
                    importlib.import_module(info.name)
        except ImportError:
            sys.exit(f"{top} (layer {i}) imports a higher layer:\\n{traceback.format_exc()}")
"""


def _import_bottom_up(layers: list[list[str]]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(layers)], capture_output=True, text=True, timeout=600
    )


def test_each_layer_imports_with_the_higher_layers_blocked():
    # The top layer is left out: nothing is above it, and pst.__main__ would run the CLI.
    layers = [[name for name in layer if _is_module(name)] for layer in LAYERS[:-1]]
    result = _import_bottom_up(layers)
    assert result.returncode == 0, result.stderr[-4000:]


def test_blocking_is_effective():
    """The check above can fail: pst.data imports pst.transforms, so with pst.data below it fails."""
    result = _import_bottom_up([["pst"], ["pst.data"], ["pst.transforms"]])
    assert result.returncode != 0
    assert "pst.transforms is a higher layer (blocked)" in result.stderr
