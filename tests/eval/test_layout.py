"""pst.eval is split by concern: no import cycle among its modules, type-only imports (`if
TYPE_CHECKING:`) and imports inside functions included, and claims does not import report. (No
module over 500 lines: tests/test_layers.py checks that over the whole package.)"""

from __future__ import annotations

import ast
from pathlib import Path

import pst.eval

EVAL = Path(pst.eval.__file__).parent


def _imports() -> dict[str, set[str]]:
    """Each eval module to the eval modules it imports anywhere in its file."""
    graph: dict[str, set[str]] = {}
    for path in EVAL.glob("*.py"):
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pst.eval."):
                found.add(node.module.split(".")[2])
            elif isinstance(node, ast.Import):
                found |= {a.name.split(".")[2] for a in node.names if a.name.startswith("pst.eval.")}
        graph[path.stem] = found
    return graph


def test_eval_modules_import_each_other_without_a_cycle():
    graph = _imports()
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, f"import cycle: {' -> '.join((*path, module))}"
        if module in done:
            return
        for dep in graph.get(module, ()):
            visit(dep, (*path, module))
        done.add(module)

    for module in graph:
        visit(module, ())
    assert "claims" in graph["report"] and "report" not in graph["claims"]
