"""The layers stay strict: no recipe imports another recipe, and the core of ``neurobody`` (all but
its experiments and analysis) imports neither ``bodies`` nor the analysis. The rooms stay small
and private: no module over 600 lines, no recipe over 80, no private name imported from another
module, and the tests mirror the package."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "recipes"
PACKAGE = ROOT / "neurobody"
#: the code of the project, all of it
SOURCES = ("neurobody", "bodies", "recipes", "benchmarks", "tests")
#: the tests' folders besides those named after a package of neurobody or bodies
TEST_FOLDERS = {"core", "bodies", "recipes", "docs", "benchmarks"}


def imported_modules(path: Path) -> set[str]:
    """The absolute names of the modules ``path`` imports (relative imports resolved against its
    package)."""
    package = list(path.relative_to(ROOT).with_suffix("").parts[:-1])
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            names.add(module)
            names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def test_imported_modules_resolves_relative_imports():
    assert "neurobody.analysis.visits" in imported_modules(PACKAGE / "analysis" / "plotting.py")
    assert "bodies.massspring.MassSpring" in imported_modules(PACKAGE / "experiments" / "massspring.py")


def test_no_recipe_imports_another_recipe():
    recipes = {p.stem for p in RECIPES.glob("*.py")}
    assert recipes, "no recipes found"
    for path in RECIPES.glob("*.py"):
        others = {m.split(".")[0] for m in imported_modules(path)} & (recipes | {"recipes"})
        assert not others, f"{path.name} imports the recipe(s) {sorted(others)}"


def test_core_imports_neither_bodies_nor_analysis():
    layers = ("experiments", "analysis")
    core = [p for p in PACKAGE.rglob("*.py") if p.relative_to(PACKAGE).parts[0] not in layers]
    assert len(core) > 10
    for path in core:
        bad = sorted(
            m
            for m in imported_modules(path)
            if m.split(".")[0] == "bodies" or m.startswith(("neurobody.analysis", "neurobody.experiments"))
        )
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_bodies_know_no_architecture():
    for path in (ROOT / "bodies").rglob("*.py"):
        bad = sorted(
            m for m in imported_modules(path) if m.startswith(("neurobody.architectures", "neurobody.experiments"))
        )
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def _python_files() -> list[Path]:
    return sorted(p for folder in SOURCES for p in (ROOT / folder).rglob("*.py"))


def test_no_module_is_over_600_lines_and_no_recipe_over_80():
    for path in _python_files():
        lines = len(path.read_text().splitlines())
        limit = 80 if path.parent == RECIPES else 600
        assert lines <= limit, f"{path.relative_to(ROOT)} has {lines} lines (at most {limit})"


def test_no_private_name_is_imported_from_another_module():
    for path in _python_files():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                private = [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
                assert not private, f"{path.relative_to(ROOT)} imports {private} from {node.module}"


def test_the_tests_mirror_the_package():
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    folders = packages | TEST_FOLDERS
    tests = ROOT / "tests"
    loose = [p.name for p in tests.glob("test_*.py") if p.name != Path(__file__).name]
    assert not loose, f"test modules outside the package's folders: {loose}"
    for path in tests.rglob("test_*.py"):
        if path.parent != tests:
            folder = path.relative_to(tests).parts[0]
            assert folder in folders, f"{path.relative_to(ROOT)}: tests/{folder} mirrors no package ({sorted(folders)})"
