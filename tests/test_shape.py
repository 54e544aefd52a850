"""The shape of the code (issue: one front door): no function in pqcad/ over 120 lines or with
more than 10 parameters (solver settings go in options objects), and only pqcad/cad imports OCP."""
from __future__ import annotations

import ast

from conftest import ROOT  # noqa: E402  (shared test paths)

MAX_LINES, MAX_PARAMS = 120, 10


def _functions():
    for path in sorted((ROOT / "pqcad").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
                if a.args and a.args[0].arg in ("self", "cls"):
                    n -= 1
                yield path.relative_to(ROOT), node, node.end_lineno - node.lineno + 1, n


def test_no_function_over_120_lines_or_10_parameters():
    over = [f"{p}:{f.lineno} {f.name}: {lines} lines, {n} parameters" for p, f, lines, n in _functions()
            if lines > MAX_LINES or n > MAX_PARAMS]
    assert not over, "\n".join(over)


def test_only_the_kernel_wall_imports_ocp():
    bad = []
    for path in sorted((ROOT / "pqcad").rglob("*.py")):
        if path.parent.name == "cad":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            bad += [f"{path.relative_to(ROOT)}:{node.lineno} {m}" for m in names if m.split(".")[0] == "OCP"]
    assert not bad, "\n".join(bad)
