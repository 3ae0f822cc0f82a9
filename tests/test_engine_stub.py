"""The checked stub `_engine.pyi` names exactly what the extension exports."""

import ast
from pathlib import Path

import activefiber
from activefiber import _engine


def stub_names():
    stub = Path(activefiber.__file__).with_name("_engine.pyi")
    tree = ast.parse(stub.read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names, {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}


def test_stub_matches_extension():
    names, classes = stub_names()
    exported = {n for n in dir(_engine) if not n.startswith("_")} | {"__version__"}
    assert names == exported, f"only in stub: {names - exported}; only in extension: {exported - names}"
    for cname, node in classes.items():
        members = {m.name for m in node.body if isinstance(m, ast.FunctionDef)} - {"__init__"}
        missing = {m for m in members if not hasattr(getattr(_engine, cname), m)}
        assert not missing, f"{cname} lacks {missing}"
