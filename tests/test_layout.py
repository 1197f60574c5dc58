"""The package reads as the README's module table says: every module has its row, every row a module."""

import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
PACKAGE = ROOT / "src" / "morphgen"


def _module_table() -> dict[str, str]:
    text = (ROOT / "README.md").read_text()
    table = text.split("| module | its one job |\n|---|---|\n", 1)[1].split("\n\n", 1)[0]
    rows = [re.fullmatch(r"\| `([^`]+)` \| (.*) \|", line) for line in table.splitlines()]
    assert all(rows), "every row of the module table is | `name` | its job |"
    return {row[1]: row[2] for row in rows}


def test_every_module_is_in_the_readme_module_table_and_every_row_is_a_module():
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
