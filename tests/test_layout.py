"""The layout's rules, checked (not remembered): what may import what.

Read from the source with :mod:`ast`, so imports inside functions count as much as
those at the top. The rules (docs/architecture.md explains the layout):

* ``core`` never imports Qt, pyqtgraph, pyrender or OpenGL, nor ``app``, except
  through the few command-line edges listed in :data:`ALLOWED_EDGES` (``posetrace
  open`` starts the window; ``bench drag --window`` drives it; mannequin renders come
  from :mod:`app.render`).
* pyrender and OpenGL only in ``app.render``; Qt never in ``app.render``.
* the concept folders import only downward in :data:`CORE_ORDER` / :data:`APP_ORDER`
  (a folder may import itself and anything listed before it), so nothing below
  ``core.evaluation`` imports evaluation, the command line or the application;
* no cycle between folders (implied by the order, checked apart so a broken order
  says which cycle);
* no private name (``_x``) imported from another module, and no private module
  imported from outside its own folder;
* no private state of another module's objects read or written (``other._x``);
  pyrender's internals only in :data:`PYRENDER_ADAPTER`;
* no module over :data:`MAX_LINES` lines, except the few in :data:`LONG_MODULES`,
  which may only shrink.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: core's folders, lowest first: each may import only itself and those before it
#: (``core`` alone is the root modules: errors, limits, resources).
CORE_ORDER = (
    "core",
    "core.util",
    "core.geometry",
    "core.mocap",
    "core.body",
    "core.retarget",
    "core.data",
    "core.prior",
    "core.training",
    "core.solve",
    "core.photo",
    "core.annotate",
    "core.evaluation",
    "core.cli",
)
#: app's folders, lowest first (``app`` alone: the entry point and the platform check).
APP_ORDER = ("app.render", "app.workers", "app.window", "app")

#: The explicit edges from core to app: each a (importing module, imported module).
ALLOWED_EDGES = {
    ("core.cli.app", "app.render.bench"),
    ("core.cli.app", "app.window.bench"),
    ("core.cli.panel", "app.window.bench"),
    ("core.cli.detect", "app.render.sample_photo"),
}

GUI_LIBS = ("PySide6", "shiboken6", "pyqtgraph")
GL_LIBS = ("pyrender", "OpenGL", "trimesh")

MAX_LINES = 1200
#: Modules allowed over MAX_LINES, with their length when the rule was written: they
#: may only shrink (lower the number when they do).
LONG_MODULES: dict[str, int] = {
    "core.solve.solver": 1851,
    "core.annotate.posing": 1495,
    "app.window.main_window": 1566,
}


def _modules(top: str) -> dict[str, Path]:
    out = {}
    for p in sorted((ROOT / top).rglob("*.py")):
        rel = p.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        out[name] = p
    return out


MODULES = {**_modules("core"), **_modules("app")}


def _imports(name: str, path: Path, tree: ast.AST | None = None) -> list[tuple[str, str, int]]:
    """(imported module, imported name or '', line) for every import in the file."""
    tree = tree or ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    pkg = name if is_pkg else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                full = f"{mod}.{a.name}"
                if full in MODULES:  # ``from core.body import kinematics``: a module
                    out.append((full, "", node.lineno))
                else:
                    out.append((mod, a.name, node.lineno))
    return out


def _folder(module: str) -> str:
    """The concept folder a module belongs to: ``core.solve.solver`` -> ``core.solve``,
    ``core.errors`` -> ``core`` (the longest folder of the layout that contains it)."""
    best = module.split(".")[0]
    for f in CORE_ORDER + APP_ORDER:
        if (module == f or module.startswith(f + ".")) and len(f) > len(best):
            best = f
    return best


def _project_module(target: str) -> str | None:
    """The project module an import names (the longest known prefix), else None."""
    parts = target.split(".")
    for i in range(len(parts), 0, -1):
        cand = ".".join(parts[:i])
        if cand in MODULES:
            return cand
    return None


def _edges():
    """Every import between project modules: (importer, imported, name, line)."""
    out = []
    for name, path in MODULES.items():
        for target, what, line in _imports(name, path):
            mod = _project_module(target)
            if mod is not None and mod != name:
                out.append((name, mod, what, line))
    return out


EDGES = _edges()


def _rank(folder: str) -> tuple[int, int] | None:
    if folder in CORE_ORDER:
        return (0, CORE_ORDER.index(folder))
    if folder in APP_ORDER:
        return (1, APP_ORDER.index(folder))
    return None


def layout_violations(edges=None, modules=None) -> list[str]:
    """Every broken import rule, in words; empty when the layout holds."""
    edges = EDGES if edges is None else edges
    bad = []
    for src, dst, what, line in edges:
        where = f"{src} (line {line}) imports {dst}{'.' + what if what else ''}"
        fs, fd = _folder(src), _folder(dst)
        if src.startswith("core") and dst.startswith("app"):
            if (src, dst) not in ALLOWED_EDGES:
                bad.append(f"{where}: core imports app outside the listed edges")
            continue
        rs, rd = _rank(fs), _rank(fd)
        if rs is None or rd is None:
            bad.append(f"{where}: {fs if rs is None else fd} is in no folder of the layout")
            continue
        if rs[0] == rd[0] and rd[1] > rs[1]:
            bad.append(f"{where}: {fs} may not import {fd}, which is above it")
        if what.startswith("_") and not what.startswith("__"):
            bad.append(f"{where}: a private name imported from another module")
        last = dst.rpartition(".")[2]
        if last.startswith("_") and not last.startswith("__"):
            if dst.rpartition(".")[0] != src.rpartition(".")[0] and fs != fd:
                bad.append(f"{where}: a private module imported from outside its folder")
    return bad


def library_violations(modules=None) -> list[str]:
    modules = MODULES if modules is None else modules
    bad = []
    for name, path in modules.items():
        for target, _what, line in _imports(name, path):
            top = target.split(".")[0]
            where = f"{name} (line {line}) imports {target}"
            if name.startswith("core") and top in GUI_LIBS + GL_LIBS:
                bad.append(f"{where}: no Qt or OpenGL in core")
            if top in GL_LIBS and not name.startswith("app.render"):
                bad.append(f"{where}: pyrender and OpenGL only in app.render")
            if top in GUI_LIBS and name.startswith("app.render"):
                bad.append(f"{where}: no Qt in app.render")
    return bad


#: The one module allowed to touch pyrender's private state (its docstring says why).
PYRENDER_ADAPTER = "app.render.pyrender_adapter"
#: Private names of other libraries a module may use (the typing of argparse's subparsers).
FOREIGN_PRIVATE_OK = {"_SubParsersAction"}


def _own_private(tree: ast.AST) -> set[str]:
    """The private names a module owns: its ``_x`` functions and classes, what its
    classes assign as ``self._x`` or declare in their bodies, its ``_x`` globals."""
    own = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            own.add(n.name)
        elif isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store):
            if isinstance(n.value, ast.Name) and n.value.id in ("self", "cls"):
                own.add(n.attr)
        elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            own.add(n.id)
        elif isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name):
            own.add(n.target.id)
    return {o for o in own if o.startswith("_")}


def _private(attr: str) -> bool:
    return attr.startswith("_") and not attr.startswith("__")


def private_access(modules=None) -> list[str]:
    """Private state of another module's objects touched: ``other._x = ...`` (or
    ``del``) and ``other._x`` read, where ``other`` is not ``self`` / ``cls`` and no
    class of this module owns ``_x`` (a class may reach into another instance of its
    own kind, as ``copy`` does)."""
    modules = MODULES if modules is None else modules
    bad = []
    for name, path in modules.items():
        if name == PYRENDER_ADAPTER:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        own = _own_private(tree)
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and _private(node.attr)):
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            if node.attr in own or node.attr in FOREIGN_PRIVATE_OK:
                continue
            if isinstance(node.value, ast.Call) and ast.unparse(node.value.func) == "super":
                continue
            verb = "reads" if isinstance(node.ctx, ast.Load) else "writes"
            bad.append(f"{name} (line {node.lineno}): {verb} {ast.unparse(node)}")
    return bad


def folder_cycles(edges=None) -> list[list[str]]:
    edges = EDGES if edges is None else edges
    graph = defaultdict(set)
    for src, dst, _w, _l in edges:
        a, b = _folder(src), _folder(dst)
        if a != b:
            graph[a].add(b)
    cycles, state, stack = [], {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m) :] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return cycles


def long_modules(modules=None) -> list[str]:
    modules = MODULES if modules is None else modules
    bad = []
    for name, path in modules.items():
        n = len(path.read_text(encoding="utf-8").splitlines())
        cap = LONG_MODULES.get(name, MAX_LINES)
        if n > cap:
            bad.append(f"{name}: {n} lines, over {cap}")
    return bad


def test_every_module_is_in_a_folder_of_the_layout():
    for name in MODULES:
        assert _rank(_folder(name)) is not None, f"{name} is in no folder of the layout"


def test_imports_go_downward():
    assert layout_violations() == []


def test_no_gui_or_gl_where_they_do_not_belong():
    assert library_violations() == []


def test_no_cycle_between_folders():
    assert folder_cycles() == []


def test_no_private_state_of_other_modules_touched():
    assert private_access() == []


def test_no_module_over_the_line_limit():
    assert long_modules() == []
    for name in LONG_MODULES:
        assert name in MODULES, f"{name} is listed in LONG_MODULES but gone: drop it"


@pytest.mark.parametrize(
    "src, dst, what, why",
    [
        ("core.body.kinematics", "core.solve.solver", "Solver", "above it"),
        ("core.prior.mfa", "core.evaluation.evaluate", "", "above it"),
        ("core.solve.solver", "app.window.main_window", "", "outside the listed edges"),
        ("core.annotate.posing", "core.solve.solver", "_private", "a private name"),
    ],
)
def test_the_rules_catch_a_wrong_way_import(src, dst, what, why):
    """A deliberate wrong-way import is caught, with a message that says why."""
    found = layout_violations(edges=[(src, dst, what, 1)])
    assert found and why in found[0], found
