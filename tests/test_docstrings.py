"""Every public function and method of voxperm has a numpydoc docstring.

"Public" is every function, class and method whose name (and whose module's
name) does not start with an underscore; the numba kernels live in private
modules.  The sections required (numpydoc's names):

* ``Parameters`` when the callable takes arguments (besides ``self``/``cls``);
* ``Returns`` (or ``Yields``) when its body returns a value;
* ``Raises`` when its body raises an exception itself;
* ``Examples`` for the functions exported by ``voxperm`` itself.

The checks read the source (``ast``), so nothing is imported that a plain
install lacks.
"""
import ast
import re
from pathlib import Path

import pytest

import voxperm

PKG = Path(voxperm.__file__).parent
SECTION = re.compile(r"^\s*(Parameters|Returns|Yields|Raises|Examples|Attributes)\s*\n\s*-{3,}\s*$", re.M)


def _modules():
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG)
        if any(part.startswith("_") and part != "__init__.py" for part in rel.parts):
            continue
        yield p


def _own_nodes(fn, kinds):
    """Nodes of ``kinds`` in the body of ``fn``, not inside nested functions or classes."""
    stack = list(fn.body)
    while stack:
        n = stack.pop()
        if isinstance(n, kinds):
            yield n
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        stack.extend(ast.iter_child_nodes(n))


def _needs(fn):
    args = [a.arg for a in fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs]
    args = [a for a in args if a not in ("self", "cls")]
    if fn.args.vararg:
        args.append("*" + fn.args.vararg.arg)
    if fn.args.kwarg:
        args.append("**" + fn.args.kwarg.arg)
    need = set()
    if args:
        need.add("Parameters")
    if any(r.value is not None and not (isinstance(r.value, ast.Constant) and r.value.value is None)
           for r in _own_nodes(fn, ast.Return)):
        need.add("Returns")
    if any(True for _ in _own_nodes(fn, (ast.Yield, ast.YieldFrom))):
        need.discard("Returns")
        need.add("Yields")
    if any(r.exc is not None for r in _own_nodes(fn, ast.Raise)):
        need.add("Raises")
    return need


def _classes(tree):
    """Public classes of a module."""
    return [n for n in tree.body if isinstance(n, ast.ClassDef) and not n.name.startswith("_")]


def _callables(tree):
    """(qualified name, function node) of public module functions and methods."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
            yield node.name, node
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and not sub.name.startswith("_"):
                    if any(isinstance(d, ast.Name) and d.id == "property" for d in sub.decorator_list):
                        continue          # a property is documented like an attribute
                    yield f"{node.name}.{sub.name}", sub


def missing_sections(source: str, examples_for=()):
    """``{name: sorted missing sections}`` of the public callables in ``source``."""
    out = {}
    tree = ast.parse(source)
    for cls in _classes(tree):
        if not ast.get_docstring(cls):
            out[cls.name] = ["docstring"]
    for name, fn in _callables(tree):
        doc = ast.get_docstring(fn)
        if not doc:
            out[name] = ["docstring"]
            continue
        have = set(SECTION.findall(doc))
        need = _needs(fn)
        if name in examples_for:
            need.add("Examples")
        if "Returns" in need and "Yields" in have:
            need.discard("Returns")
        lack = sorted(need - have)
        if lack:
            out[name] = lack
    return out


def test_checker_finds_missing_sections():
    src = '''
def good(a):
    """One line.

    Parameters
    ----------
    a : int

    Returns
    -------
    int
    """
    return a

def bad(a):
    """No sections."""
    if a:
        raise ValueError("a")
    return a

def bare():
    return None

def _private(a):
    return a

class Undocumented:
    x: int = 0
'''
    assert missing_sections(src) == {"bad": ["Parameters", "Raises", "Returns"], "bare": ["docstring"],
                                     "Undocumented": ["docstring"]}


API_FUNCTIONS = {name for name in voxperm.__all__
                 if callable(getattr(voxperm, name)) and not isinstance(getattr(voxperm, name), type)}


@pytest.mark.parametrize("path", list(_modules()), ids=lambda p: str(p.relative_to(PKG)))
def test_public_callables_have_numpydoc_sections(path):
    exported = {getattr(voxperm, n).__name__ for n in API_FUNCTIONS
                if getattr(voxperm, n).__module__ == "voxperm." + ".".join(
                    path.relative_to(PKG).with_suffix("").parts).removesuffix(".__init__")}
    assert missing_sections(path.read_text(), exported) == {}
