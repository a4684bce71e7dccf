"""The house rules, read from the source: every trihex import goes down the layers, none loops.

Layers, bottom to top: base (errors, resources, fileio, llvm, cache, memory) -> table format -> runtime ->
analysis -> sampling API -> Mitsuba plugins -> studies -> CLI. The builder (trihex_builder)
may import the base, the format, the runtime and the analysis, never the sampling API, the
plugins, the studies, the CLI or matplotlib. ``python tests/test_layers.py`` prints the graph.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"trihex": ROOT / "plugin" / "trihex", "trihex_builder": ROOT / "builder" / "trihex_builder"}
LAYERS = {
    "trihex.errors": 0, "trihex.resources": 0, "trihex.fileio": 0, "trihex.llvm": 0,
    "trihex.cache": 0, "trihex.memory": 0,
    "trihex.tablefile": 1,
    "trihex.runtime": 2,
    "trihex.analysis": 3,
    "trihex.sampling": 4,
    "trihex.plugins": 5,
    "trihex.studies": 6,
    "trihex.cli": 7,
    "trihex_builder": 3.5,   # above the analysis, beside the sampling API; imported by the CLI
    "trihex": 8,             # the package facade (trihex.sample, trihex.register)
}
BUILDER_FORBIDDEN = ("matplotlib", "trihex.sampling", "trihex.plugins", "trihex.studies",
                     "trihex.cli")


def modules() -> dict[str, Path]:
    """Module name -> file, for every module of both packages (found by walking the folders)."""
    out = {}
    for pkg, folder in SOURCES.items():
        for f in sorted(folder.rglob("*.py")):
            parts = [pkg, *f.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


def imports(path: Path, known: dict) -> set[str]:
    """Every module imported by a file (module-level and inside functions), resolved to the
    known modules where it names one, else its top-level package."""
    def resolve(name: str) -> str:
        while name not in known and "." in name:
            name = name.rsplit(".", 1)[0]
        return name

    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(resolve(a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # "from a.b import c": the module a.b.c where c is one, else a.b itself
            found.update(f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in known
                         else resolve(node.module) for a in node.names)
    return found


def layer(module: str) -> float | None:
    best = None
    for prefix, value in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, value)
    return None if best is None else best[1]


def graph() -> dict[str, set[str]]:
    known = modules()
    g = {}
    for name, path in known.items():
        g[name] = imports(path, known) - {name}
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in g:
                continue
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


def test01_every_module_has_a_layer():
    assert [m for m in modules() if layer(m) is None] == []


def test02_no_import_loop():
    assert cycles(graph()) == []


def test03_imports_only_go_down():
    g = graph()
    up = [(a, b) for a, deps in g.items() for b in deps
          if b in g and a != "trihex" and b != "trihex" and layer(b) > layer(a)]
    facade = [(a, b) for a, deps in g.items() for b in deps
              if b == "trihex" and not a.startswith("trihex.cli")]
    assert up == [] and facade == []


def test04_builder_imports_no_study_cli_or_matplotlib():
    g = graph()
    bad = [(a, b) for a, deps in g.items() if a.startswith("trihex_builder")
           for b in deps if b.startswith(BUILDER_FORBIDDEN)]
    assert bad == []


def test05_graph_is_not_empty():
    """The resolver sees the package's real imports (so the checks above can fail)."""
    g = graph()
    assert "trihex.runtime.tiling" in g["trihex.runtime.lut"]
    assert "trihex.runtime.hexlattice" in g["trihex_builder.build"]
    assert sum(len(d & set(g)) for d in g.values()) > 100


if __name__ == "__main__":
    g = graph()
    for name in sorted(g, key=lambda m: (layer(m), m)):
        inner = sorted(d for d in g[name] if d in g)
        print(f"[{layer(name)}] {name} -> {', '.join(inner) or '-'}")
    print(f"{sum(len(d & set(g)) for d in g.values())} edges, loops: {cycles(g) or 'none'}")
