"""The import rules of the package: each layer imports only layers below it, and no module imports itself
back through others.

Every ``import`` and ``from ... import`` of every module under ``src/physaug`` counts, at module level and
inside functions and classes alike (an import moved into a function still ties the two modules together).

The layers, lowest first (a module may import its own top-level package or module, and any lower layer;
two names in one layer may not import each other):

====  =========================================  ===================================================
 0    ``errors``, ``conventions``, ``rotations``  the shared language, no physaug imports
      ``_tree_fk_kernel``
 1    ``fields``, ``tree_fk``, ``resources``      config type checks; FK on arrays; the shipped files
 2    ``types``                                   Skeleton, Motion
 3    ``physaug`` (the package ``__init__``)
 4    ``io``                                      files in and out
 5    ``kinematics``                              FK on a Skeleton, FABRIK, resampling
 6    ``augment``, ``humanoid``                   IK and CVAE augmentation; the MuJoCo humanoid
 7    ``physics``                                 simulation, correctors, PPO
 8    ``evaluate``                                plausibility, recognition, prediction
 9    ``viz``                                     pictures and animations
10    ``report``                                  HTML reports
11    ``batch``                                   the IK and CVAE batch jobs
12    ``pipeline``                                the whole chain
13    ``api``                                     the Python API (``physaug.load``, ``physaug.correct``, ...)
14    ``commands``                                one module per subcommand
15    ``cli``
16    ``__main__``
====  =========================================  ===================================================

The package ``__init__`` exports the API's names lazily (a module ``__getattr__`` imports :mod:`physaug.api` by
name on first use), so importing ``physaug`` loads nothing above it; ``tests/test_package.py`` checks that.

``physics`` sits below ``evaluate``: the simulation and the correctors track motions, and the scoring of what
they make (plausibility, recognition) is evaluation, so physics never imports evaluate; evaluate imports nothing
of physics either, so evaluation code may use the correctors' result types.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "physaug"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "conventions", "rotations", "_tree_fk_kernel"),
    ("fields", "tree_fk", "resources"),
    ("types",),
    ("",),
    ("io",),
    ("kinematics",),
    ("augment", "humanoid"),
    ("physics",),
    ("evaluate",),
    ("correction",),
    ("viz",),
    ("report",),
    ("batch",),
    ("pipeline",),
    ("api",),
    ("commands",),
    ("cli",),
    ("__main__",),
)
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}

#: imports that break the rule and are being removed elsewhere; empty: every import follows it.
KNOWN_VIOLATIONS: frozenset[tuple[str, str]] = frozenset()


def module_names(src: Path = SRC) -> dict[str, Path]:
    """``{dotted module name: file}`` of every module of the package (``physaug.io`` for io/__init__.py)."""
    out = {}
    for p in sorted(src.rglob("*.py")):
        parts = list(p.relative_to(src.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def imports_of(module: str, source: str, is_package: bool, modules: set[str]) -> set[str]:
    """The package modules that ``source`` (module ``module``) imports, anywhere in its body.

    ``from A import b`` names module ``A.b`` when that is a module, else ``A`` itself."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = {f"{target}.{a.name}" for a in node.names} & modules
            found.update(subs)
            if len(subs) < len(node.names):
                found.add(target)
    return {m for m in found if m in modules and m != module}


def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    mods = module_names(src)
    names = set(mods)
    return {m: imports_of(m, p.read_text(encoding="utf-8"), p.name == "__init__.py", names) for m, p in mods.items()}


def top_name(module: str) -> str:
    """``"io"`` for ``physaug.io.asfamc``; ``""`` for the package itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layer_violations(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    bad = set()
    for m, deps in graph.items():
        for d in deps:
            tm, td = top_name(m), top_name(d)
            if tm != td and LAYER[td] >= LAYER[tm]:
                bad.add((m, d))
    return bad


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_the_parser_sees_every_kind_of_import():
    mods = {"physaug", "physaug.a", "physaug.a.b", "physaug.a.c", "physaug.d", "physaug.e"}
    src = ("import physaug.d\n"
           "from physaug.a import b\n"
           "def f():\n    from physaug.e import thing\n"
           "class K:\n    def g(self):\n        from . import c\n")
    assert imports_of("physaug.a.x", src, False, mods) == {"physaug.d", "physaug.a.b", "physaug.e", "physaug.a.c"}
    assert imports_of("physaug.a", "from .b import y\nfrom physaug import a\n", True, mods) == {"physaug.a.b"}
    assert imports_of("physaug.d", "from physaug import __version__, e\n", False, mods) == {"physaug", "physaug.e"}


def test_cycle_finder_on_a_known_graph():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_every_module_has_a_layer(graph):
    assert len(graph) > 50
    unknown = sorted({top_name(m) for m in graph} - set(LAYER))
    assert not unknown, f"modules {unknown} have no layer: add them to LAYERS in tests/test_layers.py"


def test_no_import_cycles(graph):
    found = cycles(graph)
    assert not found, "import cycles (module-level and function-level imports): " + "; ".join(
        " <-> ".join(c) for c in found)


def test_each_layer_imports_only_lower_layers(graph):
    bad = layer_violations(graph) - KNOWN_VIOLATIONS
    assert not bad, "imports of a layer at or above the importer's: " + ", ".join(
        f"{m} -> {d}" for m, d in sorted(bad))


def test_known_violations_are_still_there(graph):
    stale = KNOWN_VIOLATIONS - layer_violations(graph)
    assert not stale, f"no longer imported, remove from KNOWN_VIOLATIONS: {sorted(stale)}"
