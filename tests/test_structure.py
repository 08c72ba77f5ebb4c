"""The package's shape, checked over its source so that it stays true: no import cycle (type-only
and function-local imports included), and no library module imports a command-line module."""

import ast
from pathlib import Path

import pytest

SOURCE = Path(__file__).parents[1] / "src"


def module_name(path: Path) -> str:
    parts = path.relative_to(SOURCE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in sorted((SOURCE / "skydodge").rglob("*.py"))}


def is_cli(module: str) -> bool:
    """A command-line module: the root ``cli.py`` and every ``cli.py`` or ``*_cli.py``."""
    last = module.rsplit(".", 1)[-1]
    return last == "cli" or last.endswith("_cli")


def imports(module: str) -> set[str]:
    """The skydodge modules ``module`` imports anywhere in its source."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            # ``from package import submodule`` imports the submodule
            names = [
                f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base
                for alias in node.names
            ]
        else:
            continue
        found |= {name for name in names if name in MODULES and name != module}
    return found


GRAPH = {module: imports(module) for module in MODULES}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as a list of modules (first = last), or None."""
    state: dict[str, str] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        stack.append(node)
        for neighbour in sorted(graph[node]):
            if state.get(neighbour) == "open":
                return [*stack[stack.index(neighbour) :], neighbour]
            if neighbour not in state and (cycle := visit(neighbour)):
                return cycle
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_import_graph_has_no_cycle():
    assert find_cycle(GRAPH) is None, " → ".join(find_cycle(GRAPH))


def test_no_library_module_imports_a_command_line_module():
    offenders = {
        module: sorted(filter(is_cli, imported))
        for module, imported in GRAPH.items()
        if not is_cli(module) and any(map(is_cli, imported))
    }
    assert offenders == {}


@pytest.mark.parametrize(
    ("graph", "cycle"),
    [
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, ["a", "b", "c", "a"]),
        ({"a": {"b"}, "b": set(), "c": {"b"}}, None),
    ],
)
def test_the_cycle_finder_finds_cycles_and_only_cycles(graph, cycle):
    assert find_cycle(graph) == cycle


def test_the_graph_sees_every_kind_of_import():
    """Type-only, function-local and package imports all count (a check that read only the
    top of each file would miss the cycles it is here to catch)."""
    assert "skydodge.rollout" in GRAPH["skydodge.eval.runner"]  # top of the file
    assert "skydodge.eval.demo" in GRAPH["skydodge.cli"]  # inside a command
    assert "skydodge.perception.saliency" in GRAPH["skydodge.pipeline"]  # a package
