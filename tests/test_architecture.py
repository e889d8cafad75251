"""The rooms' order (docs/architecture.md): native/ (the C library and its
ctypes binding) knows nothing of Python's other rooms; hrir/ (the method on
arrays) reads native/ and never bpy; operators/ (Blender's side) reads hrir/;
panels/ (the UI) reads operators/ and hrir/; the package's __init__ and
__main__ read them all. Inside operators/ the same holds between its rooms:
adapters/ (Blender data in and out) <- live/ (the session) <- jobs/ (batch,
farm, demo) <- operators/' own modules (the bpy operators and its __init__).
Nothing imports against that order, and inside hrir/ no module reaches, even
from inside a function, one that reaches it back."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROOMS = ("native", "hrir", "operators", "panels")  # bottom to top: each may read those below it
NEVER = {"native": {"bpy", "hrir", "satf_hair"}, "hrir": {"bpy", "mathutils", "satf_hair"}}


OPERATOR_ROOMS = ("adapters", "live", "jobs", "")  # inside operators/, bottom to top; "": its own modules


def _files(room: str, root: Path = ROOT):
    return sorted(p for p in (root / room).rglob("*.py") if "tests" not in p.relative_to(root).parts)


def _imports(path: Path, root: Path = ROOT):
    """(room or top-level module, line, dotted name) of every import in `path`,
    at any depth: relative ones resolved against the package's rooms."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    here = path.relative_to(root).parts[:-1]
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


def _operator_room(parts) -> str | None:
    """The room of operators/ that a dotted name (or a file's path parts) inside
    operators/ lies in: "adapters", "live", "jobs", or "" for operators/' own
    modules and its package; None outside operators/."""
    parts = list(parts)
    if parts[:1] == ["satf_hair"]:
        parts = parts[1:]
    if parts[:1] != ["operators"]:
        return None
    return parts[1] if len(parts) > 1 and parts[1] in OPERATOR_ROOMS else ""


def _imports_against_the_operators_order(root: Path = ROOT) -> list:
    """`file:line imports name` for each import in operators/ of a room of
    operators/ above the importing file's own."""
    wrong = []
    for path in _files("operators", root):
        mine = _operator_room(path.relative_to(root).parts)
        above = set(OPERATOR_ROOMS[OPERATOR_ROOMS.index(mine) + 1 :])
        for _, line, name in _imports(path, root):
            if _operator_room((name or "").split(".")) in above:
                wrong.append(f"{path.relative_to(root)}:{line} imports {name}")
    return wrong


def test_the_operators_rooms_are_the_folders_there_each_saying_what_lives_in_it():
    folders = {p.name for p in (ROOT / "operators").iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders == set(OPERATOR_ROOMS) - {""}
    for room in OPERATOR_ROOMS:
        init = ROOT / "operators" / room / "__init__.py"
        assert ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))), f"{init.relative_to(ROOT)}: no docstring"


def test_no_room_of_operators_imports_one_above_it():
    """adapters/ < live/ < jobs/ < operators/' own modules, at any depth (a
    function-local import too)."""
    wrong = _imports_against_the_operators_order()
    assert not wrong, "\n".join(wrong)


def test_the_operators_order_check_finds_an_import_against_it(tmp_path):
    """An adapter that reads the session, a live module that reads a job or an
    operator, and a job that reads the operators' package: each is found; imports
    down the order (and from hrir/) are not."""
    files = {
        "operators/__init__.py": "from .live import handlers\nfrom . import build_clusters\n",
        "operators/build_clusters.py": "from .jobs import batch\nfrom .adapters.curves import read\n",
        "operators/adapters/curves.py": "from ...hrir import groom\n\n\ndef f():\n    from ..live import session\n",
        "operators/adapters/cache.py": "from . import curves\n",
        "operators/live/session.py": "from ..adapters import cache\nfrom ..jobs.farm import run\n",
        "operators/live/online.py": "from .. import build_clusters\n",
        "operators/jobs/batch.py": "from ..live import session\nfrom satf_hair.operators import refresh_maps\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text, encoding="utf-8")
    assert _imports_against_the_operators_order(tmp_path) == [
        "operators/adapters/curves.py:5 imports operators.live",
        "operators/jobs/batch.py:2 imports satf_hair.operators",
        "operators/live/online.py:1 imports operators.build_clusters",
        "operators/live/session.py:2 imports operators.jobs.farm",
    ]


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
