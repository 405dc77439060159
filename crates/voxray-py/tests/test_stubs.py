"""The type stubs (_voxray.pyi) name what the extension module has, and the
public functions and classes carry docstrings."""

from __future__ import annotations

import ast
import inspect
import pathlib

import voxray
from voxray import _voxray


def _stubs():
    path = pathlib.Path(voxray.__file__).with_name("_voxray.pyi")
    tree = ast.parse(path.read_text())
    top, members = set(), {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            top.add(node.name)
        if isinstance(node, ast.ClassDef):
            members[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)
                                  and not (n.name.startswith("__") and n.name != "__init__")}
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            for t in getattr(node, "targets", [getattr(node, "target", None)]):
                if isinstance(t, ast.Name):
                    top.add(t.id)
    return top, members


def test_the_stubs_name_what_the_module_has():
    top, members = _stubs()
    have = {n for n in dir(_voxray) if not n.startswith("__") or n == "__version__"}
    assert have - top == set(), "in the module, not in the stubs"
    assert top - have - {"Vec3", "PathLike"} == set(), "in the stubs, not in the module"
    for cls, names in members.items():
        real = {n for n in vars(getattr(_voxray, cls)) if not n.startswith("__") or n == "__init__"}
        assert names - real - {"__init__"} == set(), (cls, "stubbed but missing")
        assert {n for n in real if not n.startswith("_")} - names == set(), (cls, "not stubbed")


def test_public_names_have_docstrings():
    for name in voxray.__all__:
        try:
            obj = getattr(voxray, name)
        except ImportError:  # Widget without anywidget: test_widget.py skips then
            continue
        if inspect.isclass(obj) or inspect.isfunction(obj) or inspect.isbuiltin(obj):
            assert (obj.__doc__ or "").strip(), name
        if inspect.isclass(obj):
            for m, v in vars(obj).items():
                if not m.startswith("_") and callable(v):
                    assert (getattr(obj, m).__doc__ or "").strip(), f"{name}.{m}"
