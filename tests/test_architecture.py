"""The layout's rules: no import circles, no viser in solvers/, no numerics libraries in studio/."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("solvers", "studio")
# What "numerics" means for the rule that studio/ only calls solvers/ and draws what comes back.
NUMERICS = ("scipy", "pinocchio", "placo", "mujoco")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """Modules a file imports (absolute names; relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = _module_name(path).rsplit(".", 1)[0] if path.name != "__init__.py" else _module_name(path)
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([base] if base else []))
            found.add(base)
            found |= {f"{base}.{alias.name}" for alias in node.names}
        elif top_level_only and isinstance(node, (ast.If, ast.Try)):
            # Imports guarded at module level still run at import time.
            for sub in ast.walk(node):
                if isinstance(sub, (ast.Import, ast.ImportFrom)):
                    found |= _imports_of_node(sub, package)
    return found


def _imports_of_node(node: ast.AST, package: str) -> set[str]:
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    assert isinstance(node, ast.ImportFrom)
    base = node.module or ""
    return {base} | {f"{base}.{alias.name}" for alias in node.names}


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


def test_no_import_circles_at_module_level():
    modules = _modules()
    graph = {name: {m for m in _imports(path, top_level_only=True) if m in modules and m != name}
             for name, path in modules.items()}
    circle = find_circle(graph)
    assert circle is None, "import circle: " + " -> ".join(circle or [])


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
