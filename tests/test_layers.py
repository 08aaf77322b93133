"""The package's imports run one way, down the pipeline's layers, and never in a cycle.

Every import in every module is read from its source (ast), those inside functions included: a lazy
import is still a dependency. Only imports under `if TYPE_CHECKING:` are left out: they never run, so they
make no cycle and no module loads another through them (they name a type for annotations).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "hybridplan"

# Bottom to top: a module may import from its own layer and the layers below it, never from one above.
# A layer is a list of modules or packages (a package stands for every module in it).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("hybridplan._version", "hybridplan.errors", "hybridplan.progress"),  # leaves every layer may use
    ("hybridplan.model",),  # grid, clearance, curves, the cell walk, objectives, metrics
    ("hybridplan.io",),  # files: maps, frames, shapes, the scenario, exports
    ("hybridplan.search",),  # NSGA-II
    ("hybridplan.seeding",),  # OMPL, the lattice, homotopy classes, sizing
    ("hybridplan.refine",),  # exact-gradient descent, CasADi/IPOPT
    ("hybridplan.report",),  # figures, front.html, the PDF reports
    ("hybridplan.front",),  # the result: Front, front.json and every file of a run
    ("hybridplan.pipeline",),  # seed -> search -> refine -> front
    ("hybridplan.replanning", "hybridplan.replan_ahead", "hybridplan.pick", "hybridplan.planner"),  # from a front
    ("hybridplan.study",),  # ablations of many pipelines, their store and statistics
    ("hybridplan.api",),
    ("hybridplan.warmup",),  # runs command lines through the entry point the command line hands it
    ("hybridplan.cli", "hybridplan.__main__"),
    ("hybridplan",),  # the package's __init__: it loads the API on first use
)


def module_files(package: Path) -> dict[str, Path]:
    """Module name -> file, for every .py file under `package` (a package's __init__ is the package)."""
    root = package.parent
    modules = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _type_checking_only(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and (
        (isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING")
        or (isinstance(node.test, ast.Attribute) and node.test.attr == "TYPE_CHECKING"))


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that module `name` imports, anywhere in its source but under TYPE_CHECKING."""
    top = name.split(".")[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if _type_checking_only(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the importing module's package
                package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            for alias in node.names:  # `from a import b` imports module a.b when there is one, else a
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), str(path)))
    return {m for m in found if (m == top or m.startswith(top + ".")) and m != name and m in modules}


def import_graph(package: Path) -> dict[str, set[str]]:
    modules = module_files(package)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def layer_of(module: str, layers: tuple[tuple[str, ...], ...]) -> int | None:
    """The index of the layer whose most specific entry holds `module`; None if none does."""
    best, best_length = None, -1
    for index, layer in enumerate(layers):
        for entry in layer:
            if (module == entry or module.startswith(entry + ".")) and len(entry) > best_length:
                best, best_length = index, len(entry)
    return best


def upward_imports(graph: dict[str, set[str]], layers) -> list[str]:
    return sorted(f"{a} imports {b} (layer {layer_of(a, layers)} < {layer_of(b, layers)})"
                  for a, targets in graph.items() for b in targets if layer_of(b, layers) > layer_of(a, layers))


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles: every strongly connected set of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


def test_every_module_belongs_to_a_declared_layer():
    unplaced = [m for m in module_files(PACKAGE) if layer_of(m, LAYERS) is None
                and not m.startswith(("hybridplan._scenarios", "hybridplan._pipelines"))]
    assert not unplaced, f"add these modules to a layer in LAYERS: {unplaced}"


def test_no_module_imports_from_a_layer_above_its_own():
    assert upward_imports(import_graph(PACKAGE), LAYERS) == []


def test_no_import_cycles():
    assert cycles(import_graph(PACKAGE)) == []


def test_the_stages_do_not_reach_the_reports_or_the_commands():
    """The case the layers were made for: no stage depends on the reports, and the front's files do not
    reach up to the API (both happened before the packages: refine chose members through the PDF
    report's module, and Front.write called api.write_front_files)."""
    graph = import_graph(PACKAGE)
    stages = [m for m in graph if m.startswith(("hybridplan.seeding", "hybridplan.refine", "hybridplan.search"))]
    assert stages and not [(m, t) for m in stages for t in graph[m] if t.startswith("hybridplan.report")]
    assert not {"hybridplan.api", "hybridplan.cli"} & graph["hybridplan.front"]


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / "pkg" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path / "pkg"


@pytest.mark.parametrize("lazy", [False, True])
def test_the_check_finds_an_upward_import_and_a_cycle(tmp_path, lazy):
    """The checks can fail: on a small package whose bottom module imports the top one, at module level or
    inside a function."""
    statement = "def f():\n    from pkg.top import g\n" if lazy else "from pkg.top import g\n"
    pkg = _package(tmp_path, {"__init__.py": "", "low/__init__.py": "", "low/a.py": statement,
                              "top.py": "from pkg.low import a\n\ndef g():\n    pass\n"})
    graph = import_graph(pkg)
    layers = (("pkg.low",), ("pkg.top",), ("pkg",))
    assert graph["pkg.low.a"] == {"pkg.top"}
    assert upward_imports(graph, layers) == ["pkg.low.a imports pkg.top (layer 0 < 1)"]
    assert cycles(graph) == [["pkg.low.a", "pkg.top"]]


def test_the_check_skips_type_checking_imports_only(tmp_path):
    pkg = _package(tmp_path, {"__init__.py": "", "low.py": (
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.top import g\nelse:\n    import pkg.mid\n"),
        "mid.py": "", "top.py": "import pkg.low\n"})
    assert import_graph(pkg)["pkg.low"] == {"pkg.mid"}


def test_hybridplan_list_loads_no_numerical_code():
    """`hybridplan list` names the built-in scenarios without loading numpy, numba or the planners (it used to
    import the scenario module and with it every kernel: seconds before the first line)."""
    import subprocess
    import sys

    code = ("import sys\nfrom hybridplan.cli import main\nstatus = main(['list'])\n"
            "print(sorted(m for m in ('numpy', 'numba', 'scipy', 'matplotlib', 'ompl', 'pymoo') if m in sys.modules))\n"
            "sys.exit(status)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    names, loaded = proc.stdout.splitlines()[:-1], proc.stdout.splitlines()[-1]
    assert "case_e" in names and "warehouse" in names
    assert loaded == "[]"
