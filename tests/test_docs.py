"""The docs stay true to the tree: architecture.md's module tables list every module, the README's
test command is the one CI runs, and the files and links the README names exist."""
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


def quick_start(readme: str) -> list[str]:
    section = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = section.split("```bash", 1)[1].split("```", 1)[0]
    return [line.split("#", 1)[0].strip() for line in block.strip().splitlines()]


def test_the_readme_quick_start_is_two_commands_and_ci_runs_the_second():
    commands = quick_start(README.read_text())
    assert len(commands) == 2, commands
    assert commands[0].startswith("pip install -e . && sts-studio")
    ci = (ROOT / ".ci" / "run").read_text()
    assert commands[1] in ci.splitlines(), f"the README's test command {commands[1]!r} is not a line of .ci/run"


def test_every_local_link_and_image_in_the_readme_exists():
    text = README.read_text()
    targets = re.findall(r"\]\(([^)#\s]+)\)", text)
    local = [t for t in targets if not re.match(r"[a-z]+://", t)]
    assert local, "the README links no docs"
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text):
        assert (ROOT / image).stat().st_size < 400_000, f"{image} is not small"


def test_the_readme_is_a_users_page_not_a_lab_notebook():
    lines = README.read_text().splitlines()
    assert len(lines) <= 160, f"README.md has {len(lines)} lines"
    dated = [line for line in lines if re.search(r"\b20\d\d-\d\d-\d\d\b", line)]
    assert not dated, f"dated runs belong in CHANGELOG.md or docs/results.md: {dated}"
