"""quadftc.control is pure math: no module in it imports anything that does I/O, runs processes,
keeps threads or locks, or warns; the stateful helpers live in quadftc.codegen and are handed in."""

import ast
from pathlib import Path

import quadftc.control

FORBIDDEN = {"os", "subprocess", "threading", "tempfile", "warnings", "pathlib", "quadftc.resources", "quadftc.codegen"}


def _imports(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module
            yield from (f"{node.module}.{alias.name}" for alias in node.names)


def _forbidden(tree: ast.AST) -> set[str]:
    """The forbidden modules that `tree` imports (or imports from)."""
    return {bad for name in _imports(tree) for bad in FORBIDDEN if name == bad or name.startswith(bad + ".")}


def test_no_module_of_the_controller_imports_io_threads_or_codegen():
    root = Path(quadftc.control.__file__).parent
    files = sorted(root.rglob("*.py"))
    assert len(files) > 10  # the walk found the package (mpc/ included)
    bad = {str(f.relative_to(root)): _forbidden(ast.parse(f.read_text(), str(f))) for f in files}
    assert {f: names for f, names in bad.items() if names} == {}


def test_the_check_sees_a_forbidden_import():
    tree = ast.parse("import os.path\nfrom quadftc import codegen\nfrom threading import Lock\nimport math\n")
    assert _forbidden(tree) == {"os", "quadftc.codegen", "threading"}
