"""The package's floors point down only: its own import graph, read from the source, has no
circle, and no module imports the package's own modules inside a function (which would hide
a circle from this check)."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "fibre_dolfinx"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def own_imports(path: Path) -> tuple[set[str], list[int]]:
    """(modules of the package this file imports at module level, line numbers of imports of
    the package inside functions or classes)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top, nested = set(), []

    def targets(node) -> set[str]:
        if isinstance(node, ast.Import):
            return {a.name for a in node.names if a.name.startswith("fibre_dolfinx")}
        if node.level:                                    # relative: from .x import y
            base = package.split(".")[: len(package.split(".")) - node.level + 1]
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ""
        if not module.startswith("fibre_dolfinx"):
            return set()
        # `from . import a, b` imports submodules a and b
        found = set()
        for alias in node.names:
            candidate = f"{module}.{alias.name}"
            if (PACKAGE.parent / (candidate.replace(".", "/") + ".py")).exists() or (
                    PACKAGE.parent / candidate.replace(".", "/")).is_dir():
                found.add(candidate)
            else:
                found.add(module)
        return found

    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            top |= targets(node)
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            for inner in ast.walk(node):
                if isinstance(inner, (ast.Import, ast.ImportFrom)) and targets(inner):
                    nested.append(inner.lineno)
    return top - {name}, nested


def import_graph() -> tuple[dict[str, set[str]], dict[str, list[int]]]:
    graph, nested = {}, {}
    for path in sorted(PACKAGE.rglob("*.py")):
        imports, late = own_imports(path)
        graph[module_name(path)] = imports
        if late:
            nested[module_name(path)] = late
    return graph, nested


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every import circle, found by depth-first search (a package imports its __init__'s
    imports too, so a submodule importing its own package is not followed back up)."""
    found, state, stack = [], {}, []

    def visit(node: str) -> None:
        state[node] = "open"
        stack.append(node)
        for target in sorted(graph.get(node, ())):
            if node.startswith(target + "."):             # a module and its own package
                continue
            if state.get(target) == "open":
                found.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return found


def test_import_graph_has_no_circle():
    graph, _ = import_graph()
    assert len(graph) > 30, sorted(graph)           # the walk found the package's modules
    assert cycles(graph) == []


def test_no_function_level_imports_of_the_package():
    _, nested = import_graph()
    assert nested == {}


def test_the_cycle_finder_finds_a_planted_circle():
    """The check itself: a circle a → b → c → a and a module's own package are told apart."""
    graph = {"p.a": {"p.b"}, "p.b": {"p.c"}, "p.c": {"p.a", "p"}, "p": {"p.a"}}
    assert cycles(graph) == [["p.a", "p.b", "p.c", "p.a"]]


def test_every_module_is_on_the_architecture_page():
    """docs/architecture.md names every module of the package (so the page stays true)."""
    page = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    graph, _ = import_graph()
    missing = [name for name in graph
               if f"`{name.rpartition('.')[2]}.py`" not in page
               and not (name.endswith("materials") and "`materials/`" in page)
               and not (name.startswith("fibre_dolfinx.materials.")
                        and name.rpartition(".")[2] in page)
               and name != "fibre_dolfinx"]
    assert missing == []
