"""model.foreign imports only numpy/scipy/pandas/numba/stdlib and its own modules."""

import ast
import sys
from pathlib import Path

import model.foreign

PACKAGE = Path(model.foreign.__file__).parent
ALLOWED = {"numpy", "scipy", "pandas", "numba"}


def imported_roots(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, 0
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, node.module or "", node.level


def test_every_module_imports_only_allowed_packages():
    modules = sorted(PACKAGE.glob("*.py"))
    assert len(modules) >= 9
    bad = []
    for path in modules:
        for line, name, level in imported_roots(path):
            if level > 0:
                continue   # relative: inside model.foreign
            root = name.split(".")[0]
            if root in ALLOWED or root in sys.stdlib_module_names or root == "__future__":
                continue
            bad.append(f"{path.name}:{line} imports {name}")
    assert not bad, bad


def test_no_relative_import_leaves_the_package():
    for path in PACKAGE.glob("*.py"):
        for line, _name, level in imported_roots(path):
            assert level <= 1, f"{path.name}:{line} reaches above model.foreign"
