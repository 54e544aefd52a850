"""The layers contract (issue 28): every package of pqcad imports only packages of its own or
a lower layer, and no two packages import each other, counting every import (inside
functions too: a lazy import is still a dependency). The checker itself is tested on a
package written for it with a wrong import."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from conftest import ROOT  # noqa: E402  (shared test paths)

#: lowest first; a package may import its own layer and those below
LAYERS = [
    {"errors", "units", "run_state", "defaults"},
    {"io_util", "geometry"},
    {"mesh"},
    {"cad"},                       # the kernel wall: the only importer of OCP
    {"sketch", "subdivision", "report"},
    {"planarize", "topology", "fabricate"},
    {"job", "pipeline"},
    {"study", "api", "cli", "commands", "thesis_meshes", "__init__"},
]


def _module_name(path: Path, root: Path, package: str) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = (package, *rel.parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(tree: ast.AST, modules: set, package: str):
    """The pqcad modules a module imports (``from pqcad import x`` is ``pqcad.x`` where x is a module;
    the version constant is no dependency); ``if TYPE_CHECKING:`` blocks skipped."""
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING"
            for n in ast.walk(node)}
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == package or a.name.startswith(package + "."):
                    yield a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                node.module == package or node.module.startswith(package + ".")):
            for a in node.names:
                full = f"{node.module}.{a.name}"
                if full in modules:
                    yield full
                elif a.name != "__version__":
                    yield node.module


def import_graph(root: Path, package: str = "pqcad") -> dict:
    """``{module: {modules it imports}}`` over the package at ``root``."""
    files = sorted(root.rglob("*.py"))
    modules = {_module_name(p, root, package) for p in files}
    return {_module_name(p, root, package): set(_imports(ast.parse(p.read_text()), modules, package)) - {
        _module_name(p, root, package)} for p in files}


def _top(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def contract_breaches(graph: dict, layers=LAYERS) -> list:
    """Imports of a higher layer, packages that import each other, and packages in no layer."""
    level = {p: i for i, layer in enumerate(layers) for p in layer}
    out, pkg_edges = [], {}
    for mod, deps in graph.items():
        a = _top(mod)
        if a not in level:
            out.append(f"{mod}: package {a!r} is in no layer")
            continue
        for d in deps:
            b = _top(d)
            if b == a:
                continue
            pkg_edges.setdefault(a, set()).add(b)
            if b in level and level[b] > level[a]:
                out.append(f"{mod} imports {d}: layer {level[b]} ({b}) above layer {level[a]} ({a})")
    for a, bs in pkg_edges.items():
        for b in bs:
            if a < b and a in pkg_edges.get(b, set()):
                out.append(f"packages {a} and {b} import each other")
    return out


def module_cycles(graph: dict) -> list:
    """Pairs of modules that import each other."""
    return sorted({tuple(sorted((a, b))) for a, deps in graph.items() for b in deps if a in graph.get(b, set())})


def test_pqcad_keeps_its_layers():
    breaches = contract_breaches(import_graph(ROOT / "pqcad"))
    assert not breaches, "\n".join(breaches)


def test_no_two_modules_import_each_other():
    cycles = module_cycles(import_graph(ROOT / "pqcad"))
    assert not cycles, cycles


@pytest.mark.parametrize("wrong", ["from pqcad.cli import main", "import pqcad.fabricate.panels",
                                   "from pqcad import fabricate"])
def test_the_contract_fails_on_a_wrong_import(tmp_path, wrong):
    """A package tree like pqcad's where the kernel layer imports a higher one, inside a function."""
    pkg = tmp_path / "pqcad"
    for sub in ("cad", "fabricate", "cli"):
        (pkg / sub).mkdir(parents=True) if sub != "cli" else None
    (pkg / "__init__.py").write_text("")
    (pkg / "cli.py").write_text("def main():\n    pass\n")
    (pkg / "fabricate" / "__init__.py").write_text("from pqcad.cad import io\n")
    (pkg / "fabricate" / "panels.py").write_text("X = 1\n")
    (pkg / "cad" / "__init__.py").write_text("")
    (pkg / "cad" / "io.py").write_text(f"def read():\n    {wrong}\n")
    graph = import_graph(pkg)
    breaches = contract_breaches(graph)
    assert any(b.startswith("pqcad.cad.io imports") for b in breaches), breaches
    (pkg / "cad" / "io.py").write_text("def read():\n    return 1\n")
    assert not contract_breaches(import_graph(pkg))


def private_imports(root: Path, package: str = "pqcad") -> list:
    """``module: name`` for every private name (``_x``) a module imports from another top-level
    package of ``package`` (a package's private names are its own)."""
    out = []
    for p in sorted(root.rglob("*.py")):
        mod = _module_name(p, root, package)
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and \
                    node.module.startswith(package + ".") and _top(node.module) != _top(mod):
                out += [f"{mod}: {node.module}.{a.name}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    return out


def test_no_private_name_crosses_a_package():
    assert private_imports(ROOT / "pqcad") == []


def test_the_private_check_fails_on_a_private_import(tmp_path):
    pkg = tmp_path / "pqcad"
    (pkg / "mesh").mkdir(parents=True)
    (pkg / "fabricate").mkdir()
    for f in ("__init__.py", "mesh/__init__.py", "fabricate/__init__.py"):
        (pkg / f).write_text("")
    (pkg / "fabricate" / "panels.py").write_text("def f():\n    from pqcad.mesh import _faces, edges\n")
    (pkg / "mesh" / "io.py").write_text("from pqcad.mesh import _faces\n")  # its own package: allowed
    assert private_imports(pkg) == ["pqcad.fabricate.panels: pqcad.mesh._faces"]


def init_breaches(root: Path, max_lines: int = 60) -> list:
    """The subpackage ``__init__.py`` files under ``root`` that do more than re-export: over
    ``max_lines`` lines, or a statement other than the docstring, imports and ``__all__``
    (``root``'s own, the top-level API with the lazy door to the kernel, is not counted)."""
    out = []
    for path in sorted(root.glob("*/**/__init__.py")):
        text = path.read_text()
        if text.count("\n") > max_lines:
            out.append(f"{path.relative_to(root)}: {text.count(chr(10))} lines")
        tree = ast.parse(text)
        for i, node in enumerate(tree.body):
            doc = i == 0 and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
            all_ = isinstance(node, ast.Assign) and [getattr(t, "id", "") for t in node.targets] == ["__all__"]
            if not (doc or all_ or isinstance(node, (ast.Import, ast.ImportFrom))):
                out.append(f"{path.relative_to(root)}:{node.lineno}: {type(node).__name__}")
    return out


def test_package_inits_only_re_export():
    """Every package's ``__init__.py`` only re-exports (issue 28): the logic lives in modules."""
    assert init_breaches(ROOT / "pqcad") == []


def test_the_init_check_fails_on_logic(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""A package."""\nfrom os import path\n\n__all__ = ["path"]\n')
    assert init_breaches(tmp_path) == []
    (pkg / "__init__.py").write_text('"""A package."""\nfrom os import path\n\n\ndef f():\n    return path\n')
    assert init_breaches(tmp_path) == ["pkg/__init__.py:5: FunctionDef"]
    (pkg / "__init__.py").write_text('"""A package."""\n' + "\n" * 70)
    assert init_breaches(tmp_path) == ["pkg/__init__.py: 71 lines"]
