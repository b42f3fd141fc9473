"""The package's layers: dependencies point one way and no module imports itself back.

The import graph is read from the source (``ast``), every ``import`` and ``from ... import`` of
an ``offer`` module anywhere in a module (inside functions too, and under ``TYPE_CHECKING``),
so a lazy import cannot hide an upward dependency.
"""

import ast
from pathlib import Path

import pytest

import offer

ROOT = Path(offer.__file__).parent


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, modules: set[str]) -> set[str]:
    """The offer modules a file imports (``from pkg import mod`` counts as ``pkg.mod``)."""
    found = set()
    package = (
        module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    )
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "offer"}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + [base]
                ).strip(".")
            if base.split(".")[0] != "offer":
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in modules else base)
    return found - {module_name(path)}


MODULES = {module_name(p): p for p in ROOT.rglob("*.py")}
GRAPH = {m: imports_of(p, set(MODULES)) for m, p in MODULES.items()}


def layer_of(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_the_graph_was_read():
    """The walker sees the imports it must (a broken walker would pass every test below)."""
    assert "offer.core.algorithm" in GRAPH["offer.core.train"]
    assert "offer.core.secondary" in GRAPH["offer.algos.offer"]
    assert "offer.experiment.run" in GRAPH["offer.cli.run"]
    assert {"offer.core", "offer.tasks", "offer.experiment", "offer.cli"} <= {
        layer_of(m) for m in MODULES
    }


ABOVE_CORE = (
    "offer.algos",
    "offer.learners",
    "offer.tasks",
    "offer.envs",
    "offer.adapters",
    "offer.experiment",
)
TOP = ("offer.studies", "offer.cli")
REST = ("offer.experiment", *TOP)
FORBIDDEN = {
    "offer.errors": ("offer.",),
    "offer.features": ("offer.core", *ABOVE_CORE, *TOP),
    "offer.envvars": ("offer.core", *ABOVE_CORE, *TOP),
    "offer.policies": ("offer.core", *ABOVE_CORE, *TOP),
    "offer.core": (*ABOVE_CORE, *TOP),
    "offer.envs": ("offer.algos", "offer.tasks", "offer.adapters", "offer.experiment", *TOP),
    "offer.algos": ("offer.learners", "offer.tasks", "offer.envs", "offer.adapters", *REST),
    "offer.learners": ("offer.algos", "offer.tasks", "offer.envs", "offer.adapters", *REST),
    "offer.tasks": ("offer.adapters", "offer.experiment", *TOP),
    "offer.adapters": ("offer.experiment", *TOP),
    "offer.experiment": TOP,
    "offer.studies": ("offer.cli",),
}


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_a_layer_imports_nothing_above_it(layer):
    bad = {
        (m, dep)
        for m, deps in GRAPH.items()
        if layer_of(m) == layer
        for dep in deps
        if dep.startswith(FORBIDDEN[layer]) or dep == "offer"  # the package pulls in every layer
    }
    assert not bad, f"{layer} imports from above it: {sorted(bad)}"


def test_no_module_imports_itself_back():
    """No cycle among the modules: a depth-first walk finds no back edge."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for dep in sorted(GRAPH.get(m, ())):
            if dep not in GRAPH:
                continue
            if state.get(dep) == 1:
                cycle = path[path.index(dep) :] + [dep] if dep in path else [m, dep]
                pytest.fail(f"import cycle: {' -> '.join(cycle)}")
            if dep not in state:
                visit(dep, [*path, dep])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])


def test_the_cycle_check_finds_a_cycle(monkeypatch):
    """Power: a cycle put into the graph is found."""
    monkeypatch.setitem(GRAPH, "offer.core.task", GRAPH["offer.core.task"] | {"offer.core.train"})
    with pytest.raises(pytest.fail.Exception, match="import cycle"):
        test_no_module_imports_itself_back()


def calls_in(path: Path) -> set[str]:
    """Dotted names of everything a module calls (``matplotlib.use``, ``os.environ.get``)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            names.add(ast.unparse(node.func))
    return names


def test_shipped_modules_set_no_plotting_backend_and_read_no_test_hooks():
    """Importing offer changes no matplotlib state, and shipped code reads no test-only switch
    from the environment (``os.environ`` is only checked for XLA_FLAGS, before JAX starts)."""
    setters = {
        m for m, p in MODULES.items() if {"matplotlib.use", "plt.switch_backend"} & calls_in(p)
    }
    assert not setters, setters
    readers = {m for m, p in MODULES.items() if {"os.environ.get", "os.getenv"} & calls_in(p)}
    assert not readers, readers
    assert "os.environ.get" in calls_in(Path(__file__).with_name("fault_task.py"))  # power
