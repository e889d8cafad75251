"""The rooms' order (README, "Layout"): native/ (the C library and its ctypes
binding) knows nothing of Python's other rooms; hrir/ (the method on arrays)
reads native/ and never bpy; operators/ (Blender's side) reads hrir/; panels/
(the UI) reads operators/ and hrir/; the package's __init__ and __main__ read
them all. Nothing imports against that order, and inside hrir/ no module
reaches, even from inside a function, one that reaches it back."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROOMS = ("native", "hrir", "operators", "panels")  # bottom to top: each may read those below it
NEVER = {"native": {"bpy", "hrir", "satf_hair"}, "hrir": {"bpy", "mathutils", "satf_hair"}}


def _files(room: str):
    return sorted(p for p in (ROOT / room).rglob("*.py") if "tests" not in p.relative_to(ROOT).parts)


def _imports(path: Path):
    """(room or top-level module, line) of every import in `path`, at any depth:
    relative ones resolved against the package's rooms."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    here = path.relative_to(ROOT).parts[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                yield (node.module or "").split(".")[0], node.lineno, node.module
                continue
            base = here[: len(here) - (node.level - 1)] if node.level > 1 else here
            parts = [*base, *(node.module.split(".") if node.module else [])]
            targets = [parts] if node.module else [[*parts, alias.name] for alias in node.names]
            for target in targets:
                yield (target[0] if target else "satf_hair"), node.lineno, ".".join(target)


def _room_of(name: str) -> str | None:
    return name if name in ROOMS else None


@pytest.mark.parametrize("room", ROOMS)
def test_no_room_imports_a_room_above_it_or_what_it_must_not_know(room):
    above = set(ROOMS[ROOMS.index(room) + 1 :]) | {"__main__"}
    wrong = [
        f"{path.relative_to(ROOT)}:{line} imports {name}"
        for path in _files(room)
        for first, line, name in _imports(path)
        if first in above or first in NEVER.get(room, ())
    ]
    assert not wrong, "\n".join(wrong)


def _hrir_graph() -> dict:
    """hrir module -> the hrir modules it imports anywhere in its file."""
    graph = {}
    for path in _files("hrir"):
        me = path.stem
        graph[me] = set()
        for first, _, name in _imports(path):
            parts = name.split(".") if name else []
            if first == "hrir" and len(parts) > 1 and parts[1] != me:
                graph[me].add(parts[1])
    return graph


def _circle(graph: dict) -> list | None:
    """A circle of the graph (a list of its nodes), or None."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_hrir_modules_import_each_other_in_one_order():
    graph = _hrir_graph()
    assert {"satf", "global_shadow", "composite", "maps", "sectors"} <= set(graph)
    circle = _circle(graph)
    assert circle is None, " -> ".join(circle)


def test_the_circle_finder_finds_a_circle():
    assert _circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _circle({"a": {"b"}, "b": set()}) is None
