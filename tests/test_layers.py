"""The layers of the code (docs/architecture.md), read from the source with ``ast``: every import
statement of every module of ``cosim``, ``brain`` and ``plant_fmu`` — at module level and inside
functions, relative ones resolved — so that an import hidden in a function counts like any other.

* nothing under ``cosim/core`` imports ``cosim.study``, ``cosim.views``, ``cosim.cli`` or the API
  and trial layer above it (``cosim.api``, ``cosim.trial``, ``cosim.cli_options``);
* ``brain`` imports nothing of ``cosim`` but ``cosim.paths`` (standard library only: where the
  models and the numba cache live), and nothing of fmpy: the brain knows no FMI;
* ``plant_fmu`` imports nothing of ``brain`` and nothing of ``cosim`` but ``cosim.paths``;
* the import graph of the modules has no cycle.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cosim", "brain", "plant_fmu")


def modules() -> dict[str, tuple[Path, bool]]:
    """Every module of the packages: dotted name -> (file, is a package's ``__init__``)."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if any(part.startswith(".") or part == "build" for part in parts[:-1]):     # scratch folders
                continue
            is_package = parts[-1] == "__init__"
            found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


MODULES = modules()


def _known(name: str) -> str | None:
    """The module of the packages ``name`` is (or lies in), else None (a third-party module)."""
    parts = name.split(".")
    while parts and ".".join(parts) not in MODULES:
        parts = parts[:-1]
    return ".".join(parts) if parts else None


def imported_names(module: str) -> set[str]:
    """Every module ``module`` imports, as written (third-party ones too), relative imports
    resolved; ``from package import submodule`` counts as the submodule."""
    path, is_package = MODULES[module]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            submodules = [f"{source}.{alias.name}" for alias in node.names if f"{source}.{alias.name}" in MODULES]
            names.update(submodules)
            if len(submodules) < len(node.names):
                names.add(source)
    return names


IMPORTS = {module: imported_names(module) for module in MODULES}
GRAPH = {module: {_known(name) for name in names} - {None, module} for module, names in IMPORTS.items()}


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_the_walk_sees_the_packages_and_imports_inside_functions():
    assert {"cosim.core.simulation", "cosim.trial", "cosim.api", "brain.network", "plant_fmu.build"} <= set(MODULES)
    # imports made inside functions count: the trial layer imports the figures only where it draws them
    assert "cosim.views.figures" in IMPORTS["cosim.trial"]
    assert "cosim.core.trial_spec" in GRAPH["cosim.api"] and "cosim.core.plant" in GRAPH["cosim.core.loop"]


def test_the_core_imports_nothing_above_it():
    above = ("cosim.study", "cosim.views", "cosim.cli", "cosim.cli_options", "cosim.api", "cosim.trial")
    reaching_up = {module: sorted(name for name in names if _within(name, above))
                   for module, names in IMPORTS.items() if _within(module, ("cosim.core",))}
    assert {m: names for m, names in reaching_up.items() if names} == {}


def test_the_brain_knows_no_fmi_and_no_master():
    wrong = {module: sorted(name for name in names if _within(name, ("fmpy", "cosim")) and name != "cosim.paths")
             for module, names in IMPORTS.items() if _within(module, ("brain",))}
    assert {m: names for m, names in wrong.items() if names} == {}


def test_the_plant_knows_no_brain_and_no_master():
    wrong = {module: sorted(name for name in names if _within(name, ("brain", "cosim")) and name != "cosim.paths")
             for module, names in IMPORTS.items() if _within(module, ("plant_fmu",))}
    assert {m: names for m, names in wrong.items() if names} == {}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as [a, b, ..., a], or None (depth-first, iterative)."""
    state: dict[str, int] = {}          # 1: on the current path, 2: done
    for start in sorted(graph):
        if state.get(start):
            continue
        path, stack = [start], [iter(sorted(graph[start]))]
        state[start] = 1
        while stack:
            step = next(stack[-1], None)
            if step is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(step) == 1:
                return path[path.index(step):] + [step]
            elif not state.get(step):
                state[step] = 1
                path.append(step)
                stack.append(iter(sorted(graph.get(step, ()))))
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle():
    cycle = find_cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
