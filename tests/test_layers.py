"""The package's import structure: layers that run one way, no cycles, and a
light ``import voxperm``.

The layers themselves are declared once, in ``[tool.importlinter]`` of
pyproject.toml; ``lint-imports`` (run by CI) and the first test here check
them.  grimp (import-linter's graph) sees function-local imports too, so a
cycle hidden inside a function fails as well.
"""
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_import_contract_is_kept():
    exe = Path(sys.executable).with_name("lint-imports")
    r = subprocess.run([str(exe), "--no-cache"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "1 kept, 0 broken" in r.stdout


def _cycles(graph, modules):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in modules:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for m in sorted(modules):
        if m not in index:
            visit(m)
    return out


def test_no_import_cycles_between_modules():
    graph = grimp.build_graph("voxperm", cache_dir=None)
    # a package's __init__ re-exports its children: an edge parent -> child is
    # not a dependency of the parent's code, so packages are left out
    modules = {m for m in graph.modules
               if not (ROOT / (m.replace(".", "/")) / "__init__.py").is_file()}
    assert _cycles(graph, modules) == []


def test_cycle_finder_finds_a_cycle():
    """The check above can fail: a graph with a -> b -> c -> a has one cycle."""
    g = grimp.ImportGraph()
    for m in "abcd":
        g.add_module(m)
    g.add_import(importer="a", imported="b")
    g.add_import(importer="b", imported="c")
    g.add_import(importer="c", imported="a")
    g.add_import(importer="d", imported="a")
    assert _cycles(g, set("abcd")) == [["a", "b", "c"]]


@pytest.mark.parametrize("code", ["import voxperm", "import voxperm.cli", "import voxperm.plot",
                                  "import voxperm; voxperm.permeability; voxperm.run_study"])
def test_plain_import_loads_no_plotting_or_cluster_stack(code):
    probe = (code + "\nimport sys\nheavy = [m for m in ('matplotlib', 'pyvista', 'dask', "
             "'distributed', 'porespy', 'openpnm') if m in sys.modules]\nprint(','.join(heavy))")
    r = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True,
                       check=True)
    assert r.stdout.strip() == ""


def test_import_works_without_docstrings():
    """`python -OO` strips docstrings: nothing may be built from one at import."""
    code = ("import voxperm, voxperm.cli, voxperm.dem.config, voxperm.stokes.lean, voxperm.study\n"
            "assert voxperm.dem.config.__doc__ is None")
    subprocess.run([sys.executable, "-OO", "-c", code], cwd=ROOT, check=True, capture_output=True)


def test_no_function_over_80_lines_outside_numba_kernels():
    """Code lines of a function (its docstring left out); numba kernels are exempt, their
    loops are kept whole for speed."""
    import ast

    long = []
    for p in sorted((ROOT / "voxperm").rglob("*.py")):
        for n in ast.walk(ast.parse(p.read_text())):
            if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            if any("jit" in ast.unparse(d) for d in n.decorator_list):
                continue
            first = n.body[0]
            has_doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                and isinstance(first.value.value, str) and len(n.body) > 1
            start = n.body[1].lineno if has_doc else first.lineno
            if n.end_lineno - start + 1 > 80:
                long.append(f"{p.relative_to(ROOT)}:{n.lineno} {n.name}")
    assert long == []


def test_a_solve_needs_no_unix_only_module():
    """`resource` does not exist on Windows: with it blocked, a solve still runs and
    reports its peak memory (through psutil if present, else NaN)."""
    code = ("import sys; sys.modules['resource'] = None\n"
            "import numpy as np, voxperm\n"
            "r = voxperm.permeability(np.ones((6, 6, 6), bool), 1e-6, axis='x')\n"
            "print(r.axes['x'].k_m2 > 0, type(r.peak_memory_mb).__name__)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["True", "float"]


def test_mpi_targets_depend_on_the_mpi_install():
    """`make test-mpi` and `make bench-mpi` must install the MPI stack first (a variable
    used in a rule before it is defined expands to nothing there)."""
    import shutil

    if shutil.which("make") is None:
        pytest.skip("no make on this machine")
    out = subprocess.run(["make", "-pn", "test-mpi", "bench-mpi"], cwd=ROOT, capture_output=True,
                         text=True).stdout
    rules = {line.split(":")[0]: line for line in out.splitlines()
             if line.startswith(("test-mpi:", "bench-mpi:"))}
    assert ".installed-mpi" in rules["test-mpi"]
    assert ".installed-mpi" in rules["bench-mpi"]


def test_no_blanket_warning_filters():
    """Warnings are silenced by category only (a blanket filter hid the resolution warning
    the command line shows)."""
    import ast

    blanket = []
    for p in sorted((ROOT / "voxperm").rglob("*.py")):
        for n in ast.walk(ast.parse(p.read_text())):
            if isinstance(n, ast.Call) and ast.unparse(n.func) in ("warnings.simplefilter",
                                                                   "warnings.filterwarnings"):
                ignore = bool(n.args) and isinstance(n.args[0], ast.Constant) and n.args[0].value == "ignore"
                if ignore and not any(k.arg == "category" for k in n.keywords) and len(n.args) < 2:
                    blanket.append(f"{p.relative_to(ROOT)}:{n.lineno}")
    assert blanket == []


def test_one_meaning_per_exit_code():
    """2 bad input, 3 numerical failure, 4 not settled, 5 out of memory part-way."""
    from voxperm import errors
    from voxperm.stokes.petsc import RankMemoryError

    codes = {errors.InputError: 2, errors.MissingDependencyError: 2, errors.NumericalError: 3,
             errors.NotSettledError: 4, errors.OutOfMemoryError: 5, RankMemoryError: 5}
    for cls, code in codes.items():
        assert cls.exit_code == code, cls
    assert issubclass(RankMemoryError, errors.OutOfMemoryError)
    assert not issubclass(RankMemoryError, errors.NotSettledError)


def test_version_is_kept_in_one_place():
    import importlib.metadata

    import voxperm

    try:
        import tomllib
    except ModuleNotFoundError:      # Python 3.10
        import tomli as tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert importlib.metadata.version("voxperm") == voxperm.__version__


def _tracked_text_files():
    r = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("not a git checkout")
    for name in r.stdout.splitlines():
        p = ROOT / name
        if p.suffix in {".png", ".h5", ".npz", ".tif", ".raw"} or not p.is_file():
            continue
        try:
            yield name, p.read_text()
        except UnicodeDecodeError:
            continue


def test_repository_stands_on_its_own():
    """No file names the workplace's shared folder (data comes from VOXPERM_CT_DIR; only the
    CI script may point that variable there) or cites a tracker's issue number."""
    import re

    shared = re.compile(r"\.\./" + "shared|" + r"parent / \"shared\"")
    issue = re.compile(r"\b[Ii]ssues? #?\d+\b|\b[Ii]ssue \d+'s\b")
    bad = []
    for name, text in _tracked_text_files():
        if name == ".ci/run":
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if shared.search(line) or issue.search(line):
                bad.append(f"{name}:{i}: {line.strip()[:100]}")
    assert not bad, "\n".join(bad)


def test_user_docs_speak_to_the_reader():
    """The README and docs/ are written for users: no tracker's issues, no notes that live
    outside the repository."""
    import re

    pat = re.compile(r"\b[Ii]ssues?\b|[Ii]ssue's|calibration notes|notes outside", re.I)
    bad = []
    for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for i, line in enumerate(p.read_text().splitlines(), 1):
            if pat.search(line):
                bad.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()[:100]}")
    assert not bad, "\n".join(bad)


def test_no_private_name_is_imported_across_modules():
    """A name with a leading underscore stays in its module: what another module needs is
    public, with a docstring (importing a private kernel *module* is the numba layout)."""
    import ast

    pkg = ROOT / "voxperm"
    bad = []
    for p in pkg.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            base = p.parent
            for _ in range(node.level - 1):
                base = base.parent
            if node.module:
                base = base.joinpath(*node.module.split("."))
            for a in node.names:
                if not a.name.startswith("_") or a.name.startswith("__"):
                    continue
                if (base / f"{a.name}.py").exists() or (base / a.name).is_dir():
                    continue                      # a private module, not a private name
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno}: {a.name}")
    assert not bad, "\n".join(bad)
