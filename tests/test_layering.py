"""The import rules of docs/architecture.md, held on the import graph of the source (read by AST).

Every ``import`` and ``from ... import`` counts wherever it stands (inside functions, under
``TYPE_CHECKING``): a rule that holds only at module level would let a lazy import close a circle.
The checker is tested on a synthetic package first, so that a rule that passes here can fail.
"""

from __future__ import annotations

import ast
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: Source folders and the package name each is imported as (kernels/ is installed as particledyn.kernels).
SOURCES = {ROOT / "particledyn": "particledyn", ROOT / "kernels": "particledyn.kernels"}
#: Third-party packages that ``import particledyn`` and a simulation must not import (recorders, peers,
#: plots and the multigrid preconditioner import them when used).
HEAVY = ("rerun", "scipy", "matplotlib", "pyamg", "ray")


# --- the checker ------------------------------------------------------------------------------------


def module_files(sources: dict) -> dict[str, pathlib.Path]:
    """Module name -> file, for every .py file under the source folders (``pkg/__init__.py`` as ``pkg``)."""
    out = {}
    for folder, package in sources.items():
        for path in sorted(folder.rglob("*.py")):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join((package, *parts))] = path
    return out


def _imports(tree: ast.AST, module: str, is_package: bool, *, top_level_only: bool = False):
    """(absolute name, the names it imports) of each import in a module: ``import a.b`` -> (a.b, ());
    ``from .m import n`` -> (pkg.m, (pkg.m.n,)), the latter where n is a submodule (the caller decides)."""
    nodes = tree.body if top_level_only else ast.walk(tree)
    for node in nodes:
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            yield target, tuple(f"{target}.{alias.name}" for alias in node.names)


def import_graph(files: dict[str, pathlib.Path], *, top_level_only: bool = False) -> dict[str, set[str]]:
    """Module -> the modules it imports: those among ``files`` (``from p import m`` names the submodule
    p.m where there is one, else p) and, as their top-level names, the others."""
    graph = {}
    for module, path in files.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        edges = set()
        for target, names in _imports(tree, module, path.name == "__init__.py", top_level_only=top_level_only):
            submodules = [n for n in names if n in files]
            if submodules:
                edges.update(submodules)
            if len(submodules) < len(names) or not names:
                if target in files:
                    edges.add(target)
                elif target.split(".")[0] != "particledyn":
                    edges.add(target.split(".")[0])  # a third-party or standard module
        edges.discard(module)
        graph[module] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of imports among the graph's own modules (a list that starts and ends with the
    same module), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str):
        state[m] = 1
        path.append(m)
        for n in sorted(graph.get(m, ())):
            if n not in graph:
                continue
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def in_package(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def violations(graph: dict[str, set[str]], sources: tuple[str, ...], targets: tuple[str, ...]) -> list[str]:
    """The imports from a module in one of the packages ``sources`` of a module in one of ``targets``."""
    return sorted(f"{m} -> {n}" for m, edges in graph.items() for n in edges
                  if any(in_package(m, s) for s in sources) and any(in_package(n, t) for t in targets))


@pytest.fixture(scope="module")
def files():
    return module_files(SOURCES)


@pytest.fixture(scope="module")
def graph(files):
    return import_graph(files)


# --- the checker on a synthetic package (it can fail) -------------------------------------------------


def write_package(root: pathlib.Path, modules: dict[str, str]) -> dict:
    for name, text in modules.items():
        path = root.joinpath(*name.split("/"))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return {root / "pkg": "pkg"}


def test_checker_finds_a_cycle_closed_by_an_import_inside_a_function(tmp_path):
    sources = write_package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/system.py": "from . import kernels\n\ndef run():\n    from .stepper import Stepper\n",
        "pkg/stepper.py": "import warp\nfrom .system import helper\n",
        "pkg/kernels.py": "import warp\n",
    })
    graph = import_graph(module_files(sources))
    assert graph["pkg.system"] == {"pkg.kernels", "pkg.stepper"}
    assert graph["pkg.stepper"] == {"warp", "pkg.system"}
    cycle = find_cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1] and set(cycle) == {"pkg.system", "pkg.stepper"}
    # the same package with the helper moved out: no circle
    (tmp_path / "pkg" / "stepper.py").write_text("import warp\nfrom .watchdog import helper\n")
    (tmp_path / "pkg" / "watchdog.py").write_text("from . import kernels\n")
    assert find_cycle(import_graph(module_files(sources))) is None


def test_checker_resolves_relative_imports_and_finds_a_forbidden_edge(tmp_path):
    sources = write_package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/kernels/__init__.py": "",
        "pkg/kernels/solvers/__init__.py": "",
        "pkg/kernels/solvers/rk.py": "from .. import fused\n\ndef late():\n    from ...system import System\n",
        "pkg/kernels/fused.py": "",
        "pkg/system.py": "",
    })
    graph = import_graph(module_files(sources))
    assert graph["pkg.kernels.solvers.rk"] == {"pkg.kernels.fused", "pkg.system"}
    assert violations(graph, ("pkg.kernels",), ("pkg.system",)) == ["pkg.kernels.solvers.rk -> pkg.system"]
    assert find_cycle(graph) is None


def test_checker_finds_a_cycle_injected_into_the_real_graph(graph):
    injected = {m: set(e) for m, e in graph.items()}
    injected["particledyn.kernels.system"].add("particledyn.system")  # kernels importing the driver back
    cycle = find_cycle(injected)
    assert cycle is not None and "particledyn.system" in cycle and "particledyn.kernels.system" in cycle


# --- the rules of docs/architecture.md ----------------------------------------------------------------


def test_the_graph_covers_the_tree(files, graph):
    for module in ("particledyn.system", "particledyn.stepper", "particledyn.watchdog", "particledyn.fused",
                   "particledyn.solvers.base", "particledyn.kernels.fused", "particledyn.kernels.watchdog",
                   "particledyn.kernels.solvers.embedded", "particledyn.forces.springs"):
        assert module in graph, module
    assert "particledyn.kernels.watchdog" in graph["particledyn.kernels.fused"]
    assert "particledyn.stepper" in graph["particledyn.system"]  # (system.run's import inside the method)


def test_no_import_cycles(graph):
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def kernel_import_violations(graph: dict[str, set[str]]) -> list[str]:
    """The imports of kernels/ modules that break its rule: only Warp and the standard library, and
    within kernels/ the shared pieces and modules of the importer's own family (its folder: a force's
    kernels may build on another force module's, a solver's on another solver's)."""
    shared = {"particledyn.kernels", "particledyn.kernels.fused", "particledyn.kernels.watchdog",
              "particledyn.kernels.modules", "particledyn.kernels.signatures", "particledyn.kernels.search"}
    # the batched kernels build on the solo solvers' pieces (the embedded pairs' generated sums) and
    # their diagnostics on the forces' potentials, the shape colliders on the planes' response, the
    # implicit matrix's assembly on the forces' Jacobians
    builds_on = {"particledyn.kernels.batch": ("particledyn.kernels.solvers", "particledyn.kernels.forces"),
                 "particledyn.kernels.batch_implicit": ("particledyn.kernels.solvers",),
                 "particledyn.kernels.shapes": ("particledyn.kernels.colliders",),
                 "particledyn.kernels.assembly": ("particledyn.kernels.forces",)}
    bad = []
    for m, edges in graph.items():
        if not in_package(m, "particledyn.kernels"):
            continue
        family = m.rsplit(".", 1)[0]
        for n in sorted(edges):
            if in_package(n, "particledyn"):
                if not in_package(n, "particledyn.kernels"):
                    bad.append(f"{m} -> {n} (the driver)")
                elif n in shared or any(in_package(n, b) for b in builds_on.get(m, ())):
                    continue
                elif family == "particledyn.kernels" or n.rsplit(".", 1)[0] != family:
                    bad.append(f"{m} -> {n} (another family's kernels)")
            elif n != "warp" and n not in sys.stdlib_module_names:
                bad.append(f"{m} -> {n} (not Warp)")
    return bad


def test_kernels_import_only_warp_and_the_shared_kernel_modules(graph):
    assert kernel_import_violations(graph) == []
    injected = {m: set(e) for m, e in graph.items()}
    injected["particledyn.kernels.forces.gravity"] |= {"particledyn.kernels.solvers.cg", "numpy",
                                                       "particledyn.kernels.forces.drag", "particledyn.validate"}
    assert kernel_import_violations(injected) == [
        "particledyn.kernels.forces.gravity -> numpy (not Warp)",
        "particledyn.kernels.forces.gravity -> particledyn.kernels.solvers.cg (another family's kernels)",
        "particledyn.kernels.forces.gravity -> particledyn.validate (the driver)"]


def test_solvers_do_not_import_forces_or_colliders_and_back(graph):
    assert violations(graph, ("particledyn.solvers", "particledyn.kernels.solvers"),
                      ("particledyn.forces", "particledyn.colliders", "particledyn.kernels.forces",
                       "particledyn.kernels.colliders")) == []
    assert violations(graph, ("particledyn.forces", "particledyn.colliders", "particledyn.kernels.forces",
                              "particledyn.kernels.colliders"),
                      ("particledyn.solvers", "particledyn.kernels.solvers")) == []


def test_the_system_imports_neither_forces_nor_solvers(graph):
    assert violations(graph, ("particledyn.system",),
                      ("particledyn.solvers", "particledyn.forces", "particledyn.kernels.solvers",
                       "particledyn.kernels.forces")) == []


def test_the_stepper_and_the_system_share_the_watchdog_not_each_other(graph):
    assert "particledyn.system" not in graph["particledyn.stepper"]
    for module in ("particledyn.stepper", "particledyn.system"):
        assert "particledyn.watchdog" in graph[module], module
    assert "particledyn.kernels.watchdog" in graph["particledyn.watchdog"]


def test_the_fast_path_modules_do_not_import_the_builder_or_the_front_ends(graph):
    front = ("particledyn.builder", "particledyn.cli", "particledyn.recorder", "particledyn.webapp",
             "particledyn.sandbox", "particledyn.bench", "particledyn.scenes", "particledyn.examples")
    assert violations(graph, ("particledyn.system", "particledyn.stepper", "particledyn.fused",
                              "particledyn.watchdog", "particledyn.solvers", "particledyn.forces",
                              "particledyn.kernels"), front) == []


def test_import_particledyn_and_a_simulation_do_not_import_heavy_packages(files):
    # the modules a simulation imports at module level (the package, the builder, forces, colliders,
    # solvers, the system, the fast path), followed through their module-level imports only
    top = import_graph(files, top_level_only=True)
    seen, todo = set(), ["particledyn", "particledyn.builder", "particledyn.forces", "particledyn.colliders",
                         "particledyn.solvers", "particledyn.system", "particledyn.stepper", "particledyn.fused"]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo += [n for n in top.get(m, ()) if n in top]
    heavy = sorted(f"{m} -> {n}" for m in seen for n in top[m] if n in HEAVY)
    assert not heavy, heavy


def test_only_the_system_touches_its_private_state(files):
    # an attribute `_name` read or written on `system` (or `stepper.system`, `st.system`) outside system.py
    bad = []
    for module, path in files.items():
        if module == "particledyn.system":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")):
                continue
            owner = node.value
            name = owner.id if isinstance(owner, ast.Name) else owner.attr if isinstance(owner, ast.Attribute) else ""
            if name == "system":
                bad.append(f"{module}:{node.lineno} system.{node.attr}")
    assert not bad, bad
