"""The package's shape: layers without import cycles, one home per constant, no links
outside the repository."""

from __future__ import annotations

import ast
import subprocess
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "dreamplan"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(path: Path, modules: set[str]) -> set[str]:
    """dreamplan modules imported anywhere in ``path`` (also inside functions), except
    under ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skip |= {id(n) for n in ast.walk(node)}
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for n in names:
            while n and n not in modules:
                n = n.rpartition(".")[0]
            if n and n != "dreamplan":
                out.add(n)
    return out


def _graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    modules = set(files)
    graph = {}
    for name, path in files.items():
        deps = _imports(path, modules)
        # importing a.b.c runs a/__init__ and a/b/__init__ too; those are not cycles of ours
        graph[name] = {d for d in deps if d != name and not name.startswith(d + ".")}
    return graph


def test_no_import_cycles():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_cycle_check_finds_a_cycle(tmp_path):
    """The checker itself: two modules importing each other are reported."""
    (tmp_path / "a.py").write_text("from dreamplan.b import x\n")
    (tmp_path / "b.py").write_text("def f():\n    from dreamplan.a import y\n")
    mods = {"dreamplan.a", "dreamplan.b"}
    assert _imports(tmp_path / "a.py", mods) == {"dreamplan.b"}
    assert _imports(tmp_path / "b.py", mods) == {"dreamplan.a"}


def test_each_constant_has_one_home():
    """A module-level UPPER_CASE constant is assigned in one module only (others import it)."""
    homes: dict[str, list[str]] = defaultdict(list)
    for path in PKG.rglob("*.py"):
        for node in ast.parse(path.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else (
                [node.target] if isinstance(node, ast.AnnAssign) else [])
            value = getattr(node, "value", None)
            if isinstance(value, ast.Call) and getattr(value.func, "id", getattr(value.func, "attr", "")) == "TypeVar":
                continue  # type variables are per module, not constants
            for t in targets:
                if isinstance(t, ast.Name) and t.id.isupper() and not t.id.startswith("_"):
                    homes[t.id].append(_module_name(path))
    twice = {k: v for k, v in homes.items() if len(v) > 1}
    assert not twice, f"constants defined in several modules: {twice}"


def test_nothing_links_outside_the_repository():
    out = subprocess.run(["git", "grep", "-n", "shared/", "--", ".", ":!tests/test_architecture.py"],
                         cwd=ROOT, capture_output=True, text=True)
    if out.returncode == 128:  # not a git checkout (e.g. an unpacked sdist): scan the files
        hits = [str(p) for p in ROOT.rglob("*") if p.suffix in (".py", ".md", ".toml") and p.is_file()
                and ".venv" not in p.parts and p.name != "test_architecture.py" and "shared/" in p.read_text()]
        assert not hits, hits
    else:
        assert out.stdout == "", "links outside the repository:\n" + out.stdout
