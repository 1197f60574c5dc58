"""The package reads as docs/architecture.md's module table says: every module has its row, every row a
module; the README is a front door whose first commands are set-up, the main job and the tests."""

import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
PACKAGE = ROOT / "src" / "morphgen"


def _module_table() -> dict[str, str]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text.split("| module | its one job |\n|---|---|\n", 1)[1].split("\n\n", 1)[0]
    rows = [re.fullmatch(r"\| `([^`]+)` \| (.*) \|", line) for line in table.splitlines()]
    assert all(rows), "every row of the module table is | `name` | its job |"
    return {row[1]: row[2] for row in rows}


def test_every_module_is_in_the_architecture_module_table_and_every_row_is_a_module():
    table = _module_table()
    missing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.name == "__init__.py" or rel.parts[0] == "presets":
            continue
        if len(rel.parts) == 1:
            found = rel.name in table
        else:
            job = table.get(f"{rel.parts[0]}/", "")
            found = f"`{rel.name}`" in job or f"`{rel.stem}`" in job or f"{rel.name} " in job
        if not found:
            missing.append(str(rel))
    assert not missing, f"modules without a row (or a mention in their package's row): {missing}"
    for name in table:
        assert (PACKAGE / name).exists() or (ROOT / name).exists(), f"the table names {name}, which is not there"


def test_the_readmes_first_commands_set_up_run_the_main_job_and_test_and_its_links_lead_somewhere():
    text = (ROOT / "README.md").read_text()
    first = text.split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [line.split("#", 1)[0].strip() for line in first.splitlines()]
    assert commands == [
        "pip install -e '.[dev,video]'",
        "morphgen experiment run --preset quick --out runs/quick",
        "pytest",
    ]
    assert text.index("```") == text.index("```bash\n"), "no other code block comes before the three commands"
    ci = (ROOT / ".ci" / "run").read_text()
    assert "-e '.[dev,video]'" in ci and ci.strip().endswith("pytest"), (
        "CI installs as the README says and runs its tests"
    )
    links = re.findall(r"\]\(([^)#]+)\)", text)
    assert links and all((ROOT / link).exists() for link in links if "://" not in link), links
    for page in (ROOT / "docs").glob("*.md"):
        for link in re.findall(r"\]\(([^)#]+)\)", page.read_text()):
            assert "://" in link or (page.parent / link).exists(), f"{page.name} links to {link}, which is not there"
