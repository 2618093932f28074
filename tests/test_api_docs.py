"""The public API documents itself: every module has a docstring and ``__all__``,
every public function and class a docstring, and a numpydoc Parameters section
names every parameter of its function (python-control's habit)."""

import importlib
import inspect
import pkgutil
import re

import pytest

import delaycomp

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(delaycomp.__path__, "delaycomp.")
    if not m.name.endswith("__main__")
)
SECTION_END = r"\n\s*(Returns|Raises|Notes|Examples|References|Yields|See Also|Warns|Attributes)\n"


@pytest.mark.parametrize("name", MODULES)
def test_module_documents_its_public_api(name):
    mod = importlib.import_module(name)
    assert (mod.__doc__ or "").strip(), f"{name} has no module docstring"
    leaf = name.split(".")[-1]
    if leaf.startswith("_") or ".cli." in name:
        return
    assert hasattr(mod, "__all__"), f"{name} has no __all__"
    for attr in mod.__all__:
        obj = getattr(mod, attr)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert (obj.__doc__ or "").strip(), f"{name}.{attr} has no docstring"
        if not inspect.isfunction(obj):
            continue
        doc = obj.__doc__ or ""
        if "Parameters\n" not in doc:
            continue
        section = re.split(SECTION_END, doc.split("Parameters\n", 1)[1])[0]
        params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls") and not p.startswith("_")]
        params = [p for p in params if inspect.signature(obj).parameters[p].kind not in (inspect.Parameter.VAR_KEYWORD, inspect.Parameter.VAR_POSITIONAL)]
        missing = [p for p in params if not re.search(rf"(^|[\s,*]){re.escape(p)}\b", section)]
        assert not missing, f"{name}.{attr}: Parameters section does not document {missing}"
