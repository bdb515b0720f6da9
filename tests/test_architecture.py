"""The package's shape: layers that import only downwards, no import cycles, one home
per constant, no links outside the repository, a light command line."""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "dreamplan"

#: the layers of docs/architecture.md, bottom first: a module imports only its own layer and those below.
#: Entries are subpackages or modules of dreamplan; the longest entry that contains a module names its layer.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("foundations", ("errors", "io", "outdir", "geometry", "seeds", "tasks", "_deps")),
    ("scale-out", ("backends",)),
    ("robot descriptions", ("robots",)),
    ("simulation and camera", ("sim",)),
    ("perception", ("perception",)),
    ("control and plugins", ("control", "robots.check")),
    ("pictures", ("pictures",)),
    ("language", ("language",)),
    ("data", ("data",)),
    ("planner runtime", ("planner",)),
    ("model training", ("training",)),
    ("execution", ("execution",)),
    ("evaluation", ("evaluation",)),
    ("ecosystem", ("envs",)),
    ("interfaces", ("cli", "api", "reports", "__main__")),
]
#: never loaded by ``dreamplan --help`` (nor by a command that does not need them)
HEAVY = ("mujoco", "onnxruntime", "torch", "numpy", "PIL", "ray", "ompl", "mink", "matplotlib", "lark", "gymnasium")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, modules: set[str], type_checking: bool = False) -> set[str]:
    """dreamplan modules imported anywhere in ``path`` (also inside functions); those
    under ``if TYPE_CHECKING:`` only with ``type_checking``."""
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node) and not type_checking:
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


def _graph(type_checking: bool = False) -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    modules = set(files)
    graph = {}
    for name, path in files.items():
        deps = _imports(path, modules, type_checking)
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
                cycles.append(stack[stack.index(d) :] + [d])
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
            targets = (
                node.targets
                if isinstance(node, ast.Assign)
                else ([node.target] if isinstance(node, ast.AnnAssign) else [])
            )
            value = getattr(node, "value", None)
            if isinstance(value, ast.Call) and getattr(value.func, "id", getattr(value.func, "attr", "")) == "TypeVar":
                continue  # type variables are per module, not constants
            for t in targets:
                if isinstance(t, ast.Name) and t.id.isupper() and not t.id.startswith("_"):
                    homes[t.id].append(_module_name(path))
    twice = {k: v for k, v in homes.items() if len(v) > 1}
    assert not twice, f"constants defined in several modules: {twice}"


def test_nothing_links_outside_the_repository():
    out = subprocess.run(
        ["git", "grep", "-n", "shared/", "--", ".", ":!tests/test_architecture.py"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if out.returncode == 128:  # not a git checkout (e.g. an unpacked sdist): scan the files
        hits = [
            str(p)
            for p in ROOT.rglob("*")
            if p.suffix in (".py", ".md", ".toml")
            and p.is_file()
            and ".venv" not in p.parts
            and p.name != "test_architecture.py"
            and "shared/" in p.read_text()
        ]
        assert not hits, hits
    else:
        assert out.stdout == "", "links outside the repository:\n" + out.stdout


def _layer(module: str) -> int | None:
    """The index in :data:`LAYERS` of ``module`` (``dreamplan.a.b``); None for the package
    root and for a module no entry names."""
    rest = module.partition(".")[2]
    best: tuple[int, int] | None = None
    for i, (_, entries) in enumerate(LAYERS):
        for e in entries:
            if (rest == e or rest.startswith(e + ".")) and (best is None or len(e) > best[1]):
                best = (i, len(e))
    return None if best is None else best[0]


def _upward(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a module from a higher layer, as text."""
    out = []
    for name in sorted(graph):
        here = _layer(name)
        for dep in sorted(graph[name]):
            there = _layer(dep)
            if here is not None and there is not None and there > here:
                out.append(f"{name} ({LAYERS[here][0]}) imports {dep} ({LAYERS[there][0]})")
    return out


def test_every_module_belongs_to_a_layer():
    lost = [m for m in _graph() if m != "dreamplan" and _layer(m) is None]
    assert not lost, f"modules in no layer: {lost}; add them to LAYERS here and to the table of docs/architecture.md"


def test_no_module_imports_a_layer_above_its_own():
    """The rule of docs/architecture.md, for every import: at module top, inside a
    function, and under ``if TYPE_CHECKING:`` (a type from above couples as much)."""
    up = _upward(_graph(type_checking=True))
    assert not up, "imports from a higher layer:\n" + "\n".join(up)


def test_the_layer_check_fails_on_a_planted_upward_import(tmp_path):
    """The checker itself: a simulation module that imports the planner is reported,
    also when the import hides inside a function."""
    (tmp_path / "sim_bad.py").write_text("def f():\n    from dreamplan.planner.planner import Planner\n")
    modules = {"dreamplan.sim.bad", "dreamplan.planner.planner"}
    graph = {"dreamplan.sim.bad": _imports(tmp_path / "sim_bad.py", modules), "dreamplan.planner.planner": set()}
    assert _upward(graph) == [
        "dreamplan.sim.bad (simulation and camera) imports dreamplan.planner.planner (planner runtime)"
    ]
    graph["dreamplan.sim.bad"] = set()  # and a downward import is not
    graph["dreamplan.planner.planner"] = {"dreamplan.sim.bad"}
    assert _upward(graph) == []


def test_the_documented_layers_are_the_tested_ones():
    """docs/architecture.md's table lists the layers of LAYERS, in the same order, with
    the same packages."""
    rows = []
    for line in (ROOT / "docs" / "architecture.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| ") and len(cells) >= 2 and cells[1].startswith("`"):
            names = tuple(n.strip("`/ ").replace("/", ".") for n in cells[1].split(",") if n.strip())
            rows.append((cells[0], names))
    assert rows == [(name, entries) for name, entries in LAYERS]


def test_the_help_loads_no_heavy_library():
    """``dreamplan --help`` stays instant: none of the heavy libraries is imported."""
    code = (
        "import sys\nfrom typer.testing import CliRunner\nfrom dreamplan.cli import app\n"
        "assert CliRunner().invoke(app, ['--help']).exit_code == 0\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_test_files_mirror_the_package_with_unique_names():
    """tests/<subpackage>/ holds the tests of dreamplan/<subpackage>/; pytest imports the
    test files by their names (no __init__.py, the default import mode), so two of one
    name in different folders would collide."""
    tests = ROOT / "tests"
    names = [p.name for p in tests.rglob("test_*.py")]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    folders = {p.parent.name for p in tests.rglob("test_*.py") if p.parent != tests}
    assert folders <= {p.name for p in PKG.iterdir() if (p / "__init__.py").is_file()} | {"language"}, folders


MAX_PARAMETERS = 8  #: the widest door a function of the package may have (docs/architecture.md)
#: functions still wider, each fixed by its module's owner (issue 31: plots; issue 28: the verdict); remove a
#: line once its function takes at most MAX_PARAMETERS (a line whose function is narrow already is ignored)
WIDE_STILL: dict[str, int] = {}


def _parameter_count(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Parameters of ``fn`` but ``self`` and ``cls``; ``*args`` and ``**kwargs`` count one each."""
    a = fn.args
    named = [p.arg for p in a.posonlyargs + a.args + a.kwonlyargs if p.arg not in ("self", "cls")]
    return len(named) + (a.vararg is not None) + (a.kwarg is not None)


def _wide_functions(root: Path, limit: int = MAX_PARAMETERS) -> dict[str, int]:
    """``path:name`` -> parameter count of every function under ``root`` taking more than ``limit``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _parameter_count(node) > limit:
                out[f"{path.relative_to(root.parent).as_posix()}:{node.name}"] = _parameter_count(node)
    return out


def test_no_function_takes_more_than_eight_parameters():
    """Options travel whole (RunOptions, EvalConfig, a command's parsed arguments), not as
    one parameter each; only the functions listed in WIDE_STILL may be wider, and no wider
    than they are."""
    wide = {k: n for k, n in _wide_functions(PKG).items() if n > WIDE_STILL.get(k, MAX_PARAMETERS)}
    assert not wide, f"functions with more than {MAX_PARAMETERS} parameters (pass an options object): {wide}"


def test_the_parameter_check_counts_what_a_caller_must_give(tmp_path):
    """The checker itself: self and cls are not counted, *args and **kwargs one each, and
    a method or a nested function is found as well as a module's function."""
    pkg = tmp_path / "dreamplan"
    pkg.mkdir()
    (pkg / "m.py").write_text(
        "def narrow(a, b, c, d, e, f, g, h): pass\n"
        "def wide(a, b, c, d, e, f, g, *, h, i): pass\n"
        "class C:\n    def method(self, a, b, c, d, e, f, g, *args, **kwargs): pass\n"
        "def outer():\n    def inner(a, /, b, c, d, e, f, g, h, i=1): pass\n"
    )
    assert _wide_functions(pkg) == {"dreamplan/m.py:wide": 9, "dreamplan/m.py:method": 9, "dreamplan/m.py:inner": 9}


#: function-level imports of dreamplan modules without a comment saying why, per file (a file may hold at most
#: its count): none is left; a new one needs its reason written beside it
UNEXPLAINED_LAZY_IMPORTS_STILL: dict[str, int] = {}
_PRAGMA = ("noqa", "type:", "pragma")


def _says_why(line: str) -> bool:
    """Whether ``line`` carries a comment that is more than a pragma (``# noqa: F401``)."""
    comment = line.partition("#")[2].strip()
    return bool(comment) and not (comment.startswith(_PRAGMA) and "(" not in comment and ";" not in comment)


def _unexplained_lazy_imports(path: Path) -> list[int]:
    """Lines of the imports of dreamplan modules inside a function of ``path`` that no
    comment explains: none on the import's own line, none on the line just above the run
    of imports it belongs to (one comment may explain a group)."""
    lines = path.read_text().splitlines()
    tree = ast.parse("\n".join(lines))
    out = []
    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        imports = [n for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))]
        covered = {k for n in imports for k in range(n.lineno, (n.end_lineno or n.lineno) + 1)}
        for n in imports:
            names = [a.name for a in n.names] if isinstance(n, ast.Import) else [n.module or ""]
            own = any(x == "dreamplan" or x.startswith("dreamplan.") for x in names) or (
                isinstance(n, ast.ImportFrom) and n.level > 0
            )
            if not own or _says_why(lines[n.lineno - 1]):
                continue
            above = n.lineno - 1
            while above in covered:
                above -= 1
            if not (above >= 1 and lines[above - 1].strip().startswith("#") and _says_why(lines[above - 1])):
                out.append(n.lineno)
    return sorted(set(out))


def test_own_modules_are_imported_at_the_top_or_a_comment_says_why():
    """The package's own modules are imported at module top, where a reader sees the
    graph; one imported inside a function carries a comment saying why (it would load a
    heavy library into ``dreamplan --help``, or it imports the module that imports it)."""
    over = {}
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        lines = _unexplained_lazy_imports(path)
        if len(lines) > UNEXPLAINED_LAZY_IMPORTS_STILL.get(rel, 0):
            over[rel] = lines
    assert not over, f"imports of dreamplan modules inside functions, no comment saying why (file: lines): {over}"


def test_the_lazy_import_check_wants_a_reason(tmp_path):
    """The checker itself: a bare or pragma-only function-level import is reported; one
    with its own comment, or under a comment heading its group, is not; third-party and
    module-top imports are not looked at."""
    (tmp_path / "m.py").write_text(
        "from dreamplan.errors import DreamplanError\n"
        "def f():\n"
        "    import numpy\n"
        "    from dreamplan.tasks import Goal\n"  # 4: bare
        "    from dreamplan.io import write_json  # noqa: F401\n"  # 5: a pragma only
        "    from dreamplan.sim import loader  # lazy: loads numpy\n"
        "    # lazy: these load MuJoCo\n"
        "    from dreamplan.sim.simulator import (\n"
        "        Sim,\n"
        "    )\n"
        "    from dreamplan.sim.camera import render_rgb\n"
        "def g():\n"
        "    x = 1  # a comment that is not about the import below\n"
        "    from dreamplan.tasks import Goal\n"  # 14: its line above is code
    )
    assert _unexplained_lazy_imports(tmp_path / "m.py") == [4, 5, 14]
