"""The package's import structure (docs/architecture.md): `inference/` needs nothing of the simulator, and no
two modules of `src/dirigent` import each other, directly or round a circle (lazy imports inside functions
count too: they are the same dependency, only later)."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in SRC.rglob("*.py")}


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    return skip


def imports_of(name: str) -> set[str]:
    """The `dirigent` modules that module `name` imports anywhere in its body (not under TYPE_CHECKING).
    `from pkg import x` counts as importing `pkg.x` when that is a module, else `pkg`."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _type_checking_nodes(tree)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in MODULES else base)
    return {m for m in found if m in MODULES and m != name}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        cycles.append(sorted(comp))
    return cycles


def test_inference_imports_nothing_from_sim():
    offenders = {
        name: sorted(m for m in imports_of(name) if m == "dirigent.sim" or m.startswith("dirigent.sim."))
        for name in MODULES
        if name.startswith("dirigent.inference")
    }
    offenders = {k: v for k, v in offenders.items() if v}
    assert not offenders, (
        f"inference/ must not import the simulator (move shared code to robots/): {offenders}"
    )


# Cycles allowed for now (each entry fails the test below once it is gone, so the list cannot go stale).
# The last, sim.parallel <-> sim.recorder, went when one recording's simulation moved to sim.recording.
KNOWN_CYCLES: list[list[str]] = []


def test_no_import_cycles_in_src():
    graph = {name: imports_of(name) for name in MODULES}
    cycles = import_cycles(graph)
    assert [c for c in cycles if c not in KNOWN_CYCLES] == [], cycles
    assert [c for c in KNOWN_CYCLES if c not in cycles] == [], "a known cycle is gone: drop it from the list"


def test_the_cycle_check_finds_a_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert import_cycles(graph) == [["a", "b", "c"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


def test_relative_and_lazy_imports_are_seen():
    # sim.emil imports `.recorder` at module level; models/__init__ imports its submodules.
    assert "dirigent.sim.recorder" in imports_of("dirigent.sim.emil")
    assert "dirigent.models.policy" in imports_of("dirigent.models")
    assert "dirigent.robots.ik" in imports_of("dirigent.inference.retarget")  # inside functions
