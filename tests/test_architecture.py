"""The package's structure: imports run one way, and nothing hides the graph.

Layers, lowest first (a module may import from its own layer and the layers below only):
settings and data -> physics -> certified bounds -> results -> serialisation -> methods ->
registry -> analysis -> figures -> command line. Function-level imports of the package's own
modules are not allowed (they would hide the graph), except the listed first-use imports of
the SCA and the plotting (``LAZY_INTERNAL``, each still one way down the layers); a
function-level import of a third-party module is allowed only for ``distributed`` (Dask) and
matplotlib.
"""

from __future__ import annotations

import ast
import os

import casadi_uav

PACKAGE_DIR = os.path.dirname(casadi_uav.__file__)

#: Layer of every module of the package (dotted names relative to casadi_uav).
LAYERS = {
    # the field table, the channel statistics, the model plug-ins and their registries, then
    # the scenario they make up
    "options": 0, "interrupts": 0, "output": 0, "fields": 0, "presets": 0, "statistics": 0.1,
    "plugins": 0.1, "harvesters": 0.2, "propulsions": 0.2, "scenario": 0.3,
    "model": 1, "channel": 1,
    "bounds": 2, "trajectories": 2,
    "solution": 3,
    "io": 4,
    # the joint NLP, lowest first: data and factors, the shared stage structure, the slot
    # model, the derivatives, the solver, the run flow, the package
    "joint.key": 5.0, "joint.parameters": 5.0, "joint.factor": 5.0, "joint.forms": 5.1,
    "joint.structure": 5.1,
    "joint.formulation": 5.2, "joint.derivatives": 5.2, "joint.reseed": 5.25,
    "joint.solver": 5.3, "joint.durations": 5.35, "joint.run": 5.4,
    "joint.planning": 5.4,
    "joint": 5.5, "sca_subproblems": 5.0, "sca": 5.6, "fhc": 5.0,
    "methods": 6,
    "diagnosis": 7, "records": 7, "comparison": 7, "sweep": 7, "executors": 7, "draws": 7,
    "montecarlo": 7, "duplex": 7,
    # flights without future CSI (issue 19): above the methods and analysis, below the
    # figures and the command line
    "flight.planning": 7.1, "flight.simulator": 7.2, "flight.records": 7.3,
    "flight.policies": 7.3, "flight.study": 7.4, "flight": 7.5,
    "plotting": 8, "flight.figures": 8.1,
    "cli": 9, "cli_flight": 9, "cli_types": 8.9, "__main__": 9, "launch": 9,
}
#: Third-party modules that may be imported inside a function (heavy and optional).
LAZY_ALLOWED = {"distributed", "matplotlib"}
#: Package modules imported on first use, (importer, imported): the SCA (cvxpy, about 1.4 s
#: to import) and the plotting (matplotlib, about 0.7 s), so that a process that only solves
#: the joint NLP starts in about a second; the command line by the process entry point, after
#: it installed the interrupt handlers (a Ctrl-C while NumPy and CasADi are imported is
#: handled), and for the same reason the public API by the package's ``__init__`` (PEP 562);
#: the flight figures by the flight commands.
LAZY_INTERNAL = {("", "sca"), ("methods", "sca"), ("cli", "plotting"), ("launch", "cli"),
                 ("cli_flight", "flight.figures"),
                 *(("", module) for module in ("scenario", "solution", "model", "io", "joint",
                                               "diagnosis", "methods", "options"))}


def _modules() -> dict[str, str]:
    out = {}
    for root, _, files in os.walk(PACKAGE_DIR):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(root, name)
                rel = os.path.relpath(path, PACKAGE_DIR)[:-3].replace(os.sep, ".")
                rel = rel.removesuffix(".__init__")
                out["" if rel == "__init__" else rel] = path
    return out


def _imports(module: str, path: str) -> list[tuple[str, bool, int]]:
    """(imported package module, at function level?, line) of every import of ``path``."""
    tree = ast.parse(open(path, encoding="utf-8").read())
    package = module.split(".")[:-1] if not path.endswith("__init__.py") else module.split(".")
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                       ast.Lambda))
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package[: len(package) - (child.level - 1)]
                    target = ".".join([*base, child.module] if child.module else base)
                    names = [target] if child.module else [a.name for a in child.names]
                    for name in names:
                        found.append((name.strip("."), in_function, child.lineno))
                elif child.module and child.module.startswith("casadi_uav"):
                    found.append((child.module.removeprefix("casadi_uav").strip("."),
                                  in_function, child.lineno))
                elif in_function:
                    found.append(("<external>" + child.module, True, child.lineno))
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.startswith("casadi_uav"):
                        found.append((alias.name.removeprefix("casadi_uav").strip("."),
                                      in_function, child.lineno))
                    elif in_function:
                        found.append(("<external>" + alias.name, True, child.lineno))
            visit(child, nested)

    visit(tree, False)
    return found


def test_every_module_has_a_layer():
    assert set(_modules()) - {""} == set(LAYERS)


def test_imports_point_to_the_same_or_a_lower_layer():
    bad = []
    for module, path in _modules().items():
        if module == "":
            continue  # the public API re-exports from every layer
        for target, _, line in _imports(module, path):
            if target.startswith("<external>"):
                continue
            if target not in LAYERS:  # e.g. "joint" resolving a subpackage member
                target = target.rsplit(".", 1)[0] if target.rsplit(".", 1)[0] in LAYERS \
                    else target
            if LAYERS.get(target, -1) > LAYERS[module]:
                bad.append(f"{module}:{line} imports {target} (layer {LAYERS.get(target)} > "
                           f"{LAYERS[module]})")
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    graph = {m: set() for m in _modules()}
    for module, path in _modules().items():
        for target, _, _ in _imports(module, path):
            if not target.startswith("<external>") and target in graph and target != module:
                graph[module].add(target)
    seen, stack = set(), []

    def dfs(node):
        if node in stack:
            raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(node):]
                                                                 + [node]))
        if node in seen:
            return
        stack.append(node)
        for nxt in sorted(graph[node]):
            if nxt != "" and not (node == "" or nxt.startswith(node + ".") and node == "joint"):
                dfs(nxt)
        stack.pop()
        seen.add(node)

    for node in sorted(graph):
        dfs(node)


def test_no_function_level_imports_except_heavy_optional_ones():
    bad = []
    for module, path in _modules().items():
        for target, in_function, line in _imports(module, path):
            if not in_function:
                continue
            name = target.removeprefix("<external>")
            if (module, target) in LAZY_INTERNAL:
                continue
            if not target.startswith("<external>") or name.split(".")[0] not in LAZY_ALLOWED:
                bad.append(f"{module}:{line} imports {name} inside a function")
    assert not bad, "\n".join(bad)


def test_public_api():
    assert sorted(casadi_uav.__all__) == sorted([
        "Scenario", "Solution", "evaluate", "load_scenario", "save_scenario", "load_solution",
        "save_solution", "solve_joint", "solve_sca", "solve_benchmark", "diagnose", "METHODS",
        "JointOptions", "ScaOptions"])
    for name in casadi_uav.__all__:
        assert getattr(casadi_uav, name) is not None


def test_nothing_points_outside_the_repository():
    """Docstrings, docs and notebooks (their cells and outputs) cite docs/formulation.md,
    never reading notes outside the repo."""
    root = os.path.dirname(PACKAGE_DIR)
    offenders = []
    for folder in ("casadi_uav", "tests", "examples", "benchmarks", "docs", "notebooks"):
        for base, _, files in os.walk(os.path.join(root, folder)):
            for name in files:
                if name.endswith((".py", ".md", ".ipynb")) and name != "test_architecture.py":
                    text = open(os.path.join(base, name), encoding="utf-8").read()
                    if "NOTES.md" in text or "shared/paper" in text:
                        offenders.append(os.path.relpath(os.path.join(base, name), root))
    for name in ("README.md",):
        if "NOTES.md" in open(os.path.join(root, name), encoding="utf-8").read():
            offenders.append(name)
    assert not offenders, offenders


def test_the_cli_imports_neither_cvxpy_nor_matplotlib_until_needed():
    import subprocess
    import sys

    code = ("import sys, casadi_uav, casadi_uav.cli; "
            "print(sorted(m for m in ('cvxpy', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_cited_doc_sections_exist():
    """Every 'docs/performance.md, "<heading>"' and 'docs/formulation.md, section <n>' cited
    in the package names a heading that exists in the committed docs."""
    import re

    root = os.path.dirname(PACKAGE_DIR)
    docs = {name: open(os.path.join(root, "docs", name), encoding="utf-8").read()
            for name in ("performance.md", "formulation.md")}
    headings = {name: [line.lstrip("#").strip() for line in text.splitlines()
                       if line.startswith("#")] for name, text in docs.items()}
    missing = []
    for module, path in _modules().items():
        text = " ".join(open(path, encoding="utf-8").read().replace("#:", " ").split())
        for title in re.findall(r'docs/performance\.md`?, "([^"]+)"', text):
            if title not in headings["performance.md"]:
                missing.append(f"{module}: performance.md {title!r}")
        for number in re.findall(r"docs/formulation\.md`?,? sections? (\d+(?:\.\d+)?)", text):
            if not any(h.startswith(number + ".") or h.startswith(number + " ")
                       for h in headings["formulation.md"]):
                missing.append(f"{module}: formulation.md section {number}")
    assert not missing, missing
