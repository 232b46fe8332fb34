"""The package's layering, read from the source with ``ast``:

    flagenv.physics  <-  flagenv.fidelity  <-  flagenv.envs  <-  agents  <-  CLI

A module may import from its own layer or any layer below it, never above,
and the import graph (module-level and function-level imports alike, since a
lazy import is still a dependency) has no circle.  ``flagenv/__init__.py``
is the one exception by design: it registers the environments on import.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"flagenv.physics": 0, "flagenv.fidelity": 1, "flagenv.envs": 2, "agents": 3, "flagenv.cli": 4}
TOP_PACKAGES = ("flagenv", "agents")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(module: str) -> int | None:
    best = None
    for prefix, level in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            best = level
    return best


def imports_of(path: Path) -> set[str]:
    """Absolute names of the in-package modules that ``path`` imports."""
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            # "from pkg import sub" may import a submodule: record both
            names = [stem] + [f"{stem}.{a.name}" for a in node.names]
        else:
            continue
        out.update(n for n in names if n.split(".")[0] in TOP_PACKAGES)
    return out


def source_files():
    for pkg in TOP_PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in source_files()}
    g = {}
    for mod, path in files.items():
        deps = set()
        for name in imports_of(path):
            # the longest prefix that is a module of ours
            while name and name not in files:
                name = name.rpartition(".")[0]
            if name and name != mod:
                deps.add(name)
        g[mod] = deps
    return g


def upward_imports(g) -> list[str]:
    bad = []
    for mod, deps in g.items():
        if mod == "flagenv":
            continue  # the package root registers the environments (by design)
        mine = layer_of(mod)
        for dep in deps:
            theirs = layer_of(dep)
            if dep == "flagenv":
                theirs = 0  # the package root holds only __version__ and registration
            if mine is None or theirs is None:
                bad.append(f"{mod} -> {dep}: module outside the declared layers {list(LAYERS)}")
            elif theirs > mine:
                bad.append(f"{mod} (layer {mine}) imports {dep} (layer {theirs})")
    return bad


def circles(g) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    return out


def test_no_upward_import():
    bad = upward_imports(graph())
    assert not bad, "\n".join(bad)


def test_no_import_circle():
    g = {m: {d for d in deps if d != "flagenv"} for m, deps in graph().items()}
    assert circles(g) == []


def test_physics_imports_nothing_outside_physics():
    g = graph()
    leaks = [f"{m} -> {d}" for m, deps in g.items() if m.startswith("flagenv.physics")
             for d in deps if not d.startswith("flagenv.physics")]
    assert leaks == []


def test_the_rung_registry_points_at_the_lower_layers():
    """``make_solver`` imports its rungs by name (importlib): those names obey the layering too."""
    from flagenv.fidelity import solve

    for fidelity, (module, _cls) in solve._REGISTRY.items():
        assert layer_of(module) in (0, 1), f"{fidelity}: {module}"


# -- the checker itself can fail ----------------------------------------------
def test_checker_catches_an_upward_import_and_a_circle():
    g = {"flagenv.physics.bem": {"flagenv.envs.base"}, "flagenv.envs.base": {"flagenv.physics.bem"}}
    assert upward_imports(g) == ["flagenv.physics.bem (layer 0) imports flagenv.envs.base (layer 2)"]
    assert circles(g) == [["flagenv.envs.base", "flagenv.physics.bem"]]


@pytest.mark.parametrize("src, want", [
    ("from ..fidelity.solve import make_solver", "flagenv.fidelity.solve"),
    ("from . import bem", "flagenv.physics.bem"),
    ("import agents.train", "agents.train"),
])
def test_relative_imports_resolve(tmp_path, monkeypatch, src, want):
    path = ROOT / "flagenv" / "physics" / "_layering_probe.py"
    monkeypatch.setattr(Path, "read_text", lambda self, *a, **k: src)
    assert want in imports_of(path)
