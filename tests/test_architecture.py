"""The layout's rules: no import circles, no viser in solvers/, no numerics libraries in studio/."""
from __future__ import annotations

import ast
import re
from collections.abc import Collection
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("solvers", "studio")
# What "numerics" means for the rule that studio/ only calls solvers/ and draws what comes back.
NUMERICS = ("scipy", "pinocchio", "placo", "mujoco")


def _module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    return {_module_name(p, root): p for pkg in packages for p in (root / pkg).rglob("*.py")}


def _import_nodes(tree: ast.Module, top_level_only: bool) -> list[ast.Import | ast.ImportFrom]:
    """The import statements of a module: all of them, or those that run when it is imported
    (its own statements, and those under a module-level ``if`` or ``try``)."""
    if not top_level_only:
        return [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    found: list[ast.Import | ast.ImportFrom] = []
    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        elif isinstance(node, (ast.If, ast.Try)):
            found += [n for n in ast.walk(node) if isinstance(n, (ast.Import, ast.ImportFrom))]
    return found


def _imported(node: ast.Import | ast.ImportFrom, package: str, modules: Collection[str]) -> set[str]:
    """The modules one import statement loads, by absolute name.

    ``import a.b`` loads ``a.b``. ``from a import b`` loads the module ``a.b`` if there is one, and
    otherwise takes the name ``b`` from ``a`` (so it loads ``a``); a package's ``__init__`` counts
    only where a name is taken from it, not as the parent of every module imported from it (a
    package that re-exports its own modules would then be a circle with each). Relative imports
    are resolved against ``package``, the package the importing file is in.
    """
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    base = node.module or ""
    if node.level:
        parent = package.split(".")[: len(package.split(".")) - node.level + 1]
        base = ".".join(parent + ([base] if base else []))
    found: set[str] = set()
    for alias in node.names:
        found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return found


def _imports(path: Path, top_level_only: bool, root: Path = ROOT, modules: Collection[str] = ()) -> set[str]:
    """Modules a file imports (absolute names; relative imports resolved; ``from package import
    module`` resolved for the package's modules listed in ``modules``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    name = _module_name(path, root)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    return {m for node in _import_nodes(tree, top_level_only) for m in _imported(node, package, modules)}


def import_graph(top_level_only: bool, root: Path = ROOT, packages: tuple[str, ...] = PACKAGES
                 ) -> dict[str, set[str]]:
    """module -> the project modules it imports, at module level or anywhere (inside functions,
    and under ``if TYPE_CHECKING:``, where a type still names the module it comes from)."""
    modules = _modules(root, packages)
    names = set(modules)
    return {name: {m for m in _imports(path, top_level_only, root, names) if m in names and m != name}
            for name, path in modules.items()}


def find_circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (module -> modules it imports), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for name in sorted(graph):
        if name not in state and (found := visit(name)):
            return found
    return None


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every set of modules that import each other round a circle: the strongly connected
    components of ``graph`` with more than one module (Tarjan), each sorted, sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for name in sorted(graph):
        if name not in index:
            visit(name)
    return sorted(found)


def circle_edges(graph: dict[str, set[str]], circle: list[str]) -> list[tuple[str, str]]:
    """The imports that run between the modules of one circle."""
    members = set(circle)
    return [(a, b) for a in circle for b in sorted(graph.get(a, ())) if b in members]


def describe(graph: dict[str, set[str]], circles: list[list[str]]) -> str:
    lines = [f"{len(circles)} import circle(s)"]
    for circle in circles:
        lines.append("  " + " <-> ".join(circle))
        lines += [f"    {a} -> {b}" for a, b in circle_edges(graph, circle)]
    return "\n".join(lines)


# Imports that close a circle through the four files being split on other branches
# (solvers/sim/playback.py, solvers/human/segment_model.py, solvers/human/readers/c3d.py and
# studio/state.py), which this branch leaves alone. Each goes when its split lands, and
# test_each_allowed_circle_edge_still_closes_a_circle makes the list shrink with them, to nothing.
# Import edges allowed to close a circle while a module is split elsewhere (none today: keep it so).
CIRCLE_EDGES_BEING_SPLIT: set[tuple[str, str]] = set()


def _without(graph: dict[str, set[str]], edges: set[tuple[str, str]]) -> dict[str, set[str]]:
    return {a: {b for b in bs if (a, b) not in edges} for a, bs in graph.items()}


def test_no_import_circles_at_module_level():
    graph = import_graph(top_level_only=True)
    circle = find_circle(graph)
    assert circle is None, "import circle: " + " -> ".join(circle or [])
    assert import_circles(graph) == []


def test_no_import_circles_counting_imports_inside_functions():
    graph = import_graph(top_level_only=False)
    print("\ncounting imports inside functions:", describe(graph, import_circles(graph)), sep="\n")
    strict = _without(graph, CIRCLE_EDGES_BEING_SPLIT)
    left = import_circles(strict)
    assert not left, ("import circles (move the shared helper down, or pass a callable in):\n"
                      + describe(strict, left))


def test_each_allowed_circle_edge_still_closes_a_circle():
    """An edge through a file being split leaves the allow-list once its split lands."""
    graph = import_graph(top_level_only=False)
    on_circles = {edge for circle in import_circles(graph) for edge in circle_edges(graph, circle)}
    gone = sorted(CIRCLE_EDGES_BEING_SPLIT - on_circles)
    assert not gone, f"no longer on a circle, remove from CIRCLE_EDGES_BEING_SPLIT: {gone}"


def test_solvers_never_import_viser():
    for name, path in _modules().items():
        if name.startswith("solvers"):
            bad = {m for m in _imports(path, top_level_only=False) if m.split(".")[0] == "viser"}
            assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_studio_holds_no_numerics():
    for name, path in _modules().items():
        if name.startswith("studio"):
            bad = {m for m in _imports(path, top_level_only=False) if m.split(".")[0] in NUMERICS}
            assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}: numerics belong in solvers/"


def test_the_circle_check_sees_a_circle():
    assert find_circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_circle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    two = {"a": {"b"}, "b": {"a", "c"}, "c": {"d"}, "d": {"e"}, "e": {"c", "f"}, "f": set()}
    assert import_circles(two) == [["a", "b"], ["c", "d", "e"]]
    assert import_circles(_without(two, {("b", "a"), ("e", "c")})) == []
    assert circle_edges(two, ["c", "d", "e"]) == [("c", "d"), ("d", "e"), ("e", "c")]


def test_the_circle_check_counts_imports_in_functions_and_resolves_them(tmp_path):
    files = {
        "pkg/__init__.py": "",
        "pkg/low.py": "def helper():\n    from . import high  # a circle hidden in a function\n",
        "pkg/high.py": "from pkg.sub import deep\nfrom pkg.sub import NAME\n",
        "pkg/sub/__init__.py": "NAME = 1\n",
        "pkg/sub/deep.py": "def f():\n    from ..low import helper\n    import pkg.sub\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    anywhere = import_graph(top_level_only=False, root=tmp_path, packages=("pkg",))
    # `from pkg.sub import deep` is the module pkg.sub.deep; `from pkg.sub import NAME` is pkg.sub.
    assert anywhere["pkg.high"] == {"pkg.sub.deep", "pkg.sub"}
    assert anywhere["pkg.low"] == {"pkg.high"} and anywhere["pkg.sub.deep"] == {"pkg.low", "pkg.sub"}
    assert import_circles(anywhere) == [["pkg.high", "pkg.low", "pkg.sub.deep"]]
    assert import_circles(import_graph(top_level_only=True, root=tmp_path, packages=("pkg",))) == []


# -- one concept per module (issue 27): no module over 500 lines, no class over 300 ---------------

MAX_MODULE_LINES = 500
MAX_CLASS_LINES = 300
# Modules allowed over a limit while another engineer splits them (issue 27): none today, keep it
# so. Remove an entry when its split lands: the list may only shrink, and a listed module back
# under the limits fails the test below.
BEING_SPLIT: frozenset[str] = frozenset()


def oversized(source: str, name: str = "<source>") -> list[str]:
    """What in ``source`` is over the limits: the module's line count, and each class's (from its
    ``class`` line to its last, nested classes included)."""
    lines = len(source.splitlines())
    found = [f"{name}: {lines} lines (over {MAX_MODULE_LINES})"] if lines > MAX_MODULE_LINES else []
    for node in ast.walk(ast.parse(source, filename=name)):
        if isinstance(node, ast.ClassDef) and (size := node.end_lineno - node.lineno + 1) > MAX_CLASS_LINES:
            found.append(f"{name}: class {node.name} has {size} lines (over {MAX_CLASS_LINES})")
    return found


def _sources() -> dict[str, str]:
    return {p.relative_to(ROOT).as_posix(): p.read_text() for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def test_no_module_over_500_lines_and_no_class_over_300():
    found = [hit for name, text in _sources().items() if name not in BEING_SPLIT for hit in oversized(text, name)]
    assert not found, "split these by concept (one concept per module, one job per class):\n" + "\n".join(found)


def test_the_size_allow_list_names_only_modules_still_over_the_limits():
    sources = _sources()
    gone = sorted(BEING_SPLIT - sources.keys())
    done = sorted(name for name in BEING_SPLIT & sources.keys() if not oversized(sources[name], name))
    assert not gone and not done, f"remove from BEING_SPLIT: {gone + done} (split, or no longer there)"


def test_the_size_check_sees_a_long_module_and_a_long_class():
    long_class = "class Big:\n" + "    x = 1\n" * MAX_CLASS_LINES
    assert oversized(long_class) == [f"<source>: class Big has {MAX_CLASS_LINES + 1} lines (over 300)"]
    assert oversized("class Small:\n" + "    x = 1\n" * (MAX_CLASS_LINES - 1)) == []
    long_module = "x = 1\n" * (MAX_MODULE_LINES + 1)
    assert oversized(long_module) == [f"<source>: {MAX_MODULE_LINES + 1} lines (over 500)"]
    assert oversized("x = 1\n" * MAX_MODULE_LINES) == []


def loaded_by(setup: str, modules: tuple[str, ...]) -> list[str]:
    """Which of ``modules`` a fresh interpreter has imported after running ``setup``."""
    import subprocess
    import sys

    code = f"import sys\n{setup}\nprint(','.join(m for m in {modules!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=60, check=True).stdout.strip()
    return [m for m in out.split(",") if m]


HEAVY = ("mujoco", "scipy", "placo", "pinocchio", "trimesh")


def test_the_cli_parser_loads_no_heavy_library():
    """`sts-studio --help` (and the parsing of every command) imports no simulator, solver or UI."""
    out = loaded_by("from studio.cli import build_parser\nbuild_parser()", HEAVY + ("viser",))
    assert out == [], f"loaded at parse time: {out}"


def test_the_cli_loads_mujoco_without_its_window_backend():
    """No command renders with MuJoCo; the CLI turns its GL backend off (unless the user chose
    one), so importing the simulator does not load GLFW, whose version probe starts a process."""
    unset = "import os\nos.environ.pop('MUJOCO_GL', None)\n"
    assert "glfw" in loaded_by(unset + "import mujoco", ("glfw",))
    # A command that fails on its input still went through main(), as every command does.
    through_cli = (unset + "import contextlib, io\nfrom studio import cli\n"
                   "with contextlib.redirect_stdout(io.StringIO()):\n    cli.main(['batch', '/nonexistent'])\n"
                   "import solvers.sim.playback\n")
    assert loaded_by(through_cli, ("mujoco", "glfw")) == ["mujoco"]


def test_the_server_opens_before_the_solvers_import():
    """`sts-studio serve` listens first (studio.server needs only viser), so a browser loads
    viser's page while the simulator, the IK and the first clip load."""
    out = loaded_by("import studio.server", HEAVY + ("studio.app", "solvers.pipeline"))
    assert out == [], f"loaded before the server listens: {out}"
    serve = (ROOT / "studio" / "commands" / "serve.py").read_text()
    assert serve.index("open_server(") < serve.index("from studio.app import Studio")


# -- the studio reads the solvers' fields, never their English (issue 27) -------------------------

# Names (variables, attributes, dict keys) that hold what a solver wrote: messages, verdicts,
# reasons, notes, warnings, outcomes and exceptions.
SOLVER_TEXT = re.compile(r"msg|message|verdict|warning|reason|note|why|summar|outcome|headline|detail|"
                         r"refus|error|^exc$|^err$", re.I)
# String methods that look into a text, and regex methods (the text is then an argument).
MATCHING = {"startswith", "endswith", "removeprefix", "removesuffix", "split", "rsplit", "partition",
            "rpartition", "find", "rfind", "search", "match", "fullmatch", "findall", "finditer", "sub"}


def _holds_solver_text(expr: ast.AST, tainted: set[str]) -> bool:
    """``expr`` names solver text: a name, attribute or key of the solver-text vocabulary, or a
    variable that was assigned (or iterated) from one."""
    for node in ast.walk(expr):
        word = node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) \
            else node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) \
            and node.value.isidentifier() else None  # a key: s.get("verdict")
        if word is not None and (word in tainted or SOLVER_TEXT.search(word)):
            return True
    return False


def _scope_nodes(scope: ast.AST) -> list[ast.AST]:
    """The nodes of one function (or the module's own statements), not of the functions inside it."""
    out: list[ast.AST] = []
    todo = list(ast.iter_child_nodes(scope))
    while todo:
        node = todo.pop()
        out.append(node)
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            todo.extend(ast.iter_child_nodes(node))
    return out


def _names(target: ast.AST) -> set[str]:
    """The variables a target binds (``self.x = ...`` and ``d[k] = ...`` bind none)."""
    if isinstance(target, ast.Name):
        return {target.id}
    if isinstance(target, (ast.Tuple, ast.List)):
        return {n for elt in target.elts for n in _names(elt)}
    if isinstance(target, ast.Starred):
        return _names(target.value)
    return set()


def _assigned(node: ast.AST, tainted: set[str]) -> set[str]:
    """The names ``node`` assigns from solver text (pairwise for ``a, b = x, y``)."""
    if isinstance(node, (ast.For, ast.AsyncFor)):
        return _names(node.target) if _holds_solver_text(node.iter, tainted) else set()
    if not isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign, ast.NamedExpr)) or node.value is None:
        return set()
    out: set[str] = set()
    for target in (node.targets if isinstance(node, ast.Assign) else [node.target]):
        if isinstance(target, ast.Tuple) and isinstance(node.value, ast.Tuple) and \
                len(target.elts) == len(node.value.elts):
            out |= {n for t, v in zip(target.elts, node.value.elts) if _holds_solver_text(v, tainted)
                    for n in _names(t)}
        elif _holds_solver_text(node.value, tainted):
            out |= _names(target)
    return out


def solver_text_parsing(source: str, filename: str = "<source>") -> list[str]:
    """Each place in ``source`` that parses solver text: a string method or regex that looks into
    it (``verdict.startswith(...)``, ``PATTERN.search(msg)``) or a literal tested ``in`` it."""
    tree = ast.parse(source, filename=filename)
    found: dict[tuple[int, str], str] = {}
    scopes = [tree] + [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    for scope in scopes:
        nodes = _scope_nodes(scope)
        tainted: set[str] = set()
        for _ in range(3):  # a name tainted late in a scope taints what is assigned from it
            for n in nodes:
                tainted |= _assigned(n, tainted)
        # A comprehension's variables live in it: taint them only inside it.
        local: dict[int, set[str]] = {}
        for n in nodes:
            if isinstance(n, (ast.ListComp, ast.SetComp, ast.GeneratorExp, ast.DictComp)):
                inner = {name for g in n.generators if _holds_solver_text(g.iter, tainted)
                         for name in _names(g.target)}
                for sub in ast.walk(n):
                    local.setdefault(id(sub), set()).update(inner)
        for n in nodes:
            looked: list[ast.AST] = []
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr in MATCHING:
                looked = [n.func.value, *n.args]
            elif isinstance(n, ast.Compare) and any(isinstance(o, (ast.In, ast.NotIn)) for o in n.ops) \
                    and isinstance(n.left, ast.Constant) and isinstance(n.left.value, str):
                looked = list(n.comparators)
            here = tainted | local.get(id(n), set())
            if any(_holds_solver_text(e, here) for e in looked):
                found[(n.lineno, ast.unparse(n))] = f"{filename}:{n.lineno}: {ast.unparse(n)}"
    return [found[k] for k in sorted(found)]


def test_the_studio_never_parses_solver_text():
    """Verdicts, frame reports, sessions and exceptions reach the page through their fields
    (``verdict_kind``, ``FrameReport.retried``, ``Session.sidecar_refused``) and the words
    solvers/ give them: no studio code looks for a phrase in what a solver wrote."""
    found = [hit for path in sorted((ROOT / "studio").rglob("*.py"))
             for hit in solver_text_parsing(path.read_text(), str(path.relative_to(ROOT)))]
    assert not found, "the studio parses solver text; read a field of the result instead:\n" + "\n".join(found)


def test_the_solver_text_check_sees_the_parsing_it_forbids():
    old = '''
def words(msg, s, session, pd_warning):
    if "retried with the COM soft" in msg:
        return 1
    verdict = str(s.get("verdict") or "")
    no_plan = verdict.startswith("no COM plan")
    head = verdict.split(" · but ")[0] if pd_warning else verdict
    refused = [w for w in session.warnings if w.startswith("sidecar")]
    reason = refused[0].removesuffix("; results will be recomputed")
    failed = _QP_WORDS.search(msg)
    ik = s.get("verdict", "").startswith("no COM plan")
'''
    found = solver_text_parsing(old)
    assert [int(f.split(":")[1]) for f in found] == [3, 6, 7, 8, 9, 10, 11], found
    own = '''
def fine(argv, name, choice, cookie_header, updates):
    argv[0].startswith("-") or name.endswith(".json") or choice.startswith("session: ")
    parts = cookie_header.split(";")
    return "value" in updates
'''
    assert solver_text_parsing(own) == []
