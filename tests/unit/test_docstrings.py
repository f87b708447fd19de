"""docs/contributing.md's docstring rule, checked: every module of the package, and every
public (not underscored) function and class at a module's top level, has a docstring."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "pipeline"


def undocumented(path: Path, root: Path) -> list[str]:
    """The module (if it has no docstring) and its public top-level functions and
    classes without one, as ``path[:line] name`` relative to ``root``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    where = str(path.relative_to(root))
    missing = [] if ast.get_docstring(tree) else [f"{where}: the module"]
    for node in tree.body:
        public = isinstance(node, ast.FunctionDef | ast.ClassDef) and not node.name.startswith("_")
        if public and not ast.get_docstring(node):
            missing.append(f"{where}:{node.lineno} {node.name}")
    return missing


def test_public_functions_classes_and_modules_have_docstrings() -> None:
    missing = [m for p in sorted(PACKAGE.rglob("*.py")) for m in undocumented(p, PACKAGE.parent)]
    assert missing == []


def test_the_check_finds_what_is_missing(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text(
        "def shown():\n    '''Shown.'''\n\n\ndef _private():\n    pass\n\n\n"
        "class Bare:\n    x: int\n\n\ndef bare():\n    return 1\n",
        encoding="utf-8",
    )
    assert undocumented(tmp_path / "a.py", tmp_path) == [
        "a.py: the module",
        "a.py:9 Bare",
        "a.py:13 bare",
    ]
