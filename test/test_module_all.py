"""
Every module of the two packages says what it offers: an ``__all__`` whose names all exist,
and every public class or function a module defines is in it (so ``import *`` and the docs
see the same surface).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted(p for package in ('moransac_core', 'moransac_ros')
                 for p in (ROOT / package).rglob('*.py'))


def _all(tree: ast.Module) -> list[str] | None:
    for node in tree.body:
        targets = (node.targets if isinstance(node, ast.Assign) else
                   [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(isinstance(t, ast.Name) and t.id == '__all__' for t in targets):
            return [ast.literal_eval(e) for e in node.value.elts]  # type: ignore[union-attr]
    return None


def _defined(tree: ast.Module) -> set[str]:
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                elements = target.elts if isinstance(target, ast.Tuple) else [target]
                names |= {e.id for e in elements if isinstance(e, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split('.')[0] for a in node.names}
        elif isinstance(node, ast.If):  # TYPE_CHECKING blocks, optional imports
            names |= _defined(ast.Module(body=node.body + node.orelse, type_ignores=[]))
        elif isinstance(node, ast.Try):
            names |= _defined(ast.Module(body=node.body + [h for x in node.handlers
                                                        for h in x.body],
                                         type_ignores=[]))
    return names


@pytest.mark.parametrize('path', MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_module_declares_what_it_offers(path: Path) -> None:
    if path.name == '__main__.py':
        pytest.skip('a command, not an import surface')
    tree = ast.parse(path.read_text())
    names = _all(tree)
    assert names is not None, f'{path.relative_to(ROOT)} has no __all__'
    defined = _defined(tree)
    assert sorted(set(names) - defined) == [], 'in __all__ but not defined'
    public = {n.name for n in tree.body
              if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and not n.name.startswith('_')}
    assert sorted(public - set(names) - {'main'}) == [], 'public but not in __all__'
