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
        "pip install -e '.[dev,video,warp]'",
        "morphgen experiment run --preset quick --out runs/quick",
        "pytest",
    ]
    assert text.index("```") == text.index("```bash\n"), "no other code block comes before the three commands"
    ci = (ROOT / ".ci" / "run").read_text()
    assert "-e '.[dev,video,warp]'" in ci and ci.strip().endswith("pytest"), (
        "CI installs as the README says and runs its tests"
    )
    links = re.findall(r"\]\(([^)#]+)\)", text)
    assert links and all((ROOT / link).exists() for link in links if "://" not in link), links
    for page in (ROOT / "docs").glob("*.md"):
        for link in re.findall(r"\]\(([^)#]+)\)", page.read_text()):
            assert "://" in link or (page.parent / link).exists(), f"{page.name} links to {link}, which is not there"


def _layers() -> list[list[str]]:
    """docs/architecture.md's numbered list of layers, bottom first, each "then" a layer of its own:
    the units (a root module without ``.py``, or a folder) of each."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    items = re.findall(r"^\d+\. (.*(?:\n   .*)*)", text, flags=re.MULTILINE)
    layers = []
    for item in items:
        for part in item.split(", then "):
            layers.append([name.rstrip("/").removesuffix(".py") for name in re.findall(r"`([\w/.]+)`", part)])
    return [layer for layer in layers if layer]


def _imports(path: Path) -> set[str]:
    """The morphgen units (``core``, ``config``, ...) a module imports."""
    import ast

    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "morphgen":
            names = [f"{node.module}.{a.name}" for a in node.names] if node.module == "morphgen" else [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out |= {name.split(".")[1] for name in names if name.startswith("morphgen.")}
    return out


def test_the_package_root_holds_at_most_twelve_modules_and_every_unit_is_in_one_layer():
    root = sorted(p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py")
    assert len(root) <= 12, root
    units = {p.stem for p in PACKAGE.glob("*.py")} | {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    listed = [unit for layer in _layers() for unit in layer]
    assert sorted(listed) == sorted(units - {"__init__", "presets"}), "each unit in exactly one layer"


def test_every_import_goes_to_the_same_layer_or_one_below_and_no_two_units_import_each_other():
    level = {unit: k for k, layer in enumerate(_layers()) for unit in layer}
    uses: dict[str, set[str]] = {}
    upward = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE)
        unit = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        if unit in ("__init__", "presets"):
            continue
        for used in _imports(path) - {unit, "presets"}:
            uses.setdefault(unit, set()).add(used)
            if level[used] > level[unit]:
                upward.append(f"{rel} imports {used} (layer {level[used] + 1} over {level[unit] + 1})")
    assert not upward, upward
    circles = sorted({tuple(sorted((a, b))) for a, bs in uses.items() for b in bs if a in uses.get(b, set())})
    assert not circles, circles


def test_the_version_is_written_once_and_the_citation_and_the_installed_package_say_it():
    import tomllib
    from importlib import metadata

    import morphgen

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "morphgen.__version__"}
    cited = re.search(r"^version: (\S+)$", (ROOT / "CITATION.cff").read_text(), flags=re.MULTILINE)
    assert cited and cited[1] == morphgen.__version__ == metadata.version("morphgen")


def _glossary() -> dict[str, list[str]]:
    """docs/architecture.md's glossary: word -> the code names of its last column."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text.split("| word | what it is | in the code |\n|---|---|---|\n", 1)[1].split("\n\n", 1)[0]
    rows = [line.split(" | ") for line in table.splitlines()]
    return {row[0].strip("| "): re.findall(r"`([\w.]+)`", row[-1]) for row in rows}


def _resolve(dotted: str) -> object:
    import importlib

    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_every_name_of_the_glossary_is_in_the_code():
    glossary = _glossary()
    assert {"plan", "rollout", "validation", "scoring", "mode", "stepper", "check"} <= set(glossary)
    for word, names in glossary.items():
        assert names, f"{word}: the glossary names no code"
        for name in names:
            _resolve(name)  # AttributeError or ModuleNotFoundError names what is missing


def _public_definitions() -> list[tuple[str, object]]:
    """(module:name, node) of every public function, method and class the package defines, and of
    every public module-level name it assigns; ``core/renames.py``, the edge for old names, left out."""
    import ast

    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel == Path("core/renames.py"):
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and not node.name.startswith(
                "_"
            ):
                out.append((f"{rel}:{node.name}", node))
            elif isinstance(node, ast.Assign) and node in tree.body:
                out += [(f"{rel}:{t.id}", node) for t in node.targets if isinstance(t, ast.Name) and t.id[0] != "_"]
    return out


def test_the_code_keeps_the_glossarys_rules_check_returns_nothing_and_no_name_says_evaluation_or_a_sets_grid():
    import ast

    definitions = _public_definitions()
    assert len(definitions) > 300
    answering = [
        name
        for name, node in definitions
        if isinstance(node, ast.FunctionDef)
        and (node.name == "check" or node.name.startswith("check_"))
        and not (node.returns is None or (isinstance(node.returns, ast.Constant) and node.returns.value is None))
    ]
    assert not answering, f"check functions that return something (name them is_ or has_): {answering}"
    old_words = [name for name, _ in definitions if "evaluat" in name.split(":")[1].lower()]
    assert not old_words, old_words
    set_grids = [name for name, _ in definitions if re.fullmatch(r"(validation|train|test)_grids?", name.split(":")[1])]
    assert not set_grids, f"names that call a set that may be a design a grid: {set_grids}"


def test_the_tests_mirror_the_package_a_folder_per_package():
    tests = ROOT / "tests"
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()} - {"presets"}
    folders = {p.name for p in tests.iterdir() if p.is_dir() and p.name not in ("fixtures", "__pycache__")}
    assert folders <= packages, f"test folders that are no package: {sorted(folders - packages)}"
    assert all(list(folder.glob("test_*.py")) for folder in map(tests.joinpath, folders)), "an empty test folder"
    names = [p.name for p in tests.rglob("test_*.py")]
    assert len(names) == len(set(names)), "two test files of one name (pytest would refuse the second)"
