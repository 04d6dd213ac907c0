"""The docs stay true to the tree: architecture.md's module tables list every module."""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARCHITECTURE = ROOT / "docs" / "architecture.md"
README = ROOT / "README.md"
TABLE_ROW = re.compile(r"^\| `((?:solvers|studio)/[\w/]+\.py)` \|", re.MULTILINE)


def modules_on_disk() -> set[str]:
    """Every .py module under solvers/ and studio/, but for empty ``__init__.py`` package markers."""
    found = set()
    for pkg in ("solvers", "studio"):
        for path in (ROOT / pkg).rglob("*.py"):
            if path.name == "__init__.py" and not ast.parse(path.read_text()).body:
                continue
            found.add(path.relative_to(ROOT).as_posix())
    return found


def modules_in_table(text: str) -> list[str]:
    return TABLE_ROW.findall(text)


def test_the_architecture_table_lists_every_module_and_only_those():
    listed = modules_in_table(ARCHITECTURE.read_text())
    on_disk = modules_on_disk()
    missing = sorted(on_disk - set(listed))
    extra = sorted(set(listed) - on_disk)
    assert not missing, f"docs/architecture.md lists no row for {missing}"
    assert not extra, f"docs/architecture.md lists modules that do not exist: {extra}"
    twice = sorted({m for m in listed if listed.count(m) > 1})
    assert not twice, f"listed more than once: {twice}"


def test_the_table_check_sees_a_missing_and_an_invented_module():
    text = ARCHITECTURE.read_text()
    without = text.replace("| `solvers/quat.py` |", "| quat |", 1)
    assert "solvers/quat.py" not in modules_in_table(without)
    invented = text + "\n| `solvers/no_such_module.py` | nothing |\n"
    assert "solvers/no_such_module.py" in set(modules_in_table(invented)) - modules_on_disk()
