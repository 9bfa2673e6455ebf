"""The PETSc backend: the same MAC system solved by PETSc's FGMRES + fieldsplit Schur.

petsc4py is not a test dependency (``make mpi`` installs it, CI runs it when the
install succeeds): without it these tests skip, and the skip is listed.
"""
import builtins
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE, slit

from voxperm.generators import sc_sphere_array
from voxperm.io import read_image
from voxperm.stokes import permeability
from voxperm.stokes.petsc import petsc_available

ROOT = Path(__file__).resolve().parents[1]
needs_petsc = pytest.mark.skipif(not petsc_available(), reason="petsc4py not installed (make mpi)")


def _cases():
    im = read_image(SAMPLE)
    berea = read_image(ROOT / "data" / "berea_64.npz")
    return [("slit", slit(8), 1e-6, "x"), ("simple cubic", sc_sphere_array(24, 0.3), 1e-6, "z"),
            ("demo sample", im.pore, im.voxel_size, "z"), ("Berea 64", berea.pore, berea.voxel_size, "x")]


@needs_petsc
@pytest.mark.parametrize("bc", ["walls", "periodic"])
def test_petsc_gives_the_serial_k(bc):
    """Both backends solve the same discrete system to rtol 1e-7, so their k agree to
    about that; 1e-5 is the acceptance tolerance (measured 3e-10 .. 8e-7)."""
    for name, pore, vs, axis in _cases():
        if bc == "periodic" and name in ("demo sample", "Berea 64"):
            continue                      # the periodic cases are the slit and the array
        s = permeability(pore, vs, axis=axis, bc=bc, rtol=1e-7).axes[axis]
        p = permeability(pore, vs, axis=axis, bc=bc, rtol=1e-7, backend="petsc").axes[axis]
        assert p.converged and p.relative_residual <= 1e-7 * 10, name
        assert p.k_m2 == pytest.approx(s.k_m2, rel=1e-5), name
        assert p.connected_porosity == s.connected_porosity and p.dofs == s.dofs, name
        assert p.solver_reason.startswith("CONVERGED") and s.solver_reason == "converged", name


@needs_petsc
def test_petsc_options_pass_through_and_non_convergence_exits_3(tmp_path, capsys):
    from voxperm.cli import main

    assert main(["solve", str(SAMPLE), "--backend", "petsc", "--quiet",
                 "--petsc-options", "-fieldsplit_0_pc_type jacobi -ksp_max_it 3"]) == 3
    err = capsys.readouterr().err
    assert "PETSc KSP stopped without converging" in err and "DIVERGED_MAX_IT" in err
    # the options of one solve do not leak into the next; the JSON names the backend
    js = tmp_path / "k.json"
    assert main(["solve", str(SAMPLE), "--backend", "petsc", "--quiet", "--json", str(js)]) == 0
    import json
    d = json.loads(js.read_text())
    assert d["backend"] == "petsc" and d["axes"]["z"]["solver_reason"].startswith("CONVERGED")


@needs_petsc
@pytest.mark.skipif(shutil.which("mpiexec") is None, reason="no mpiexec")
def test_more_than_one_rank_is_refused_with_a_clear_message(tmp_path):
    code = ("import voxperm, numpy as np\n"
            "voxperm.permeability(np.ones((6, 6, 6), bool), 1e-6, axis='x', backend='petsc')\n")
    log = tmp_path / "mpi.log"
    # this process initialised MPI as a singleton: its OMPI_/PMIX_ variables would make the
    # child mpiexec think it runs inside a job
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}
    with open(log, "w") as fh:
        r = subprocess.run(["mpiexec", "--allow-run-as-root", "--oversubscribe", "-n", "2",
                            sys.executable, "-c", code], stdout=fh, stderr=subprocess.STDOUT,
                           stdin=subprocess.DEVNULL, timeout=120, env=env)
    assert r.returncode != 0
    assert "runs on one MPI rank so far (got 2)" in log.read_text()


def test_without_petsc4py_the_error_says_make_mpi(monkeypatch):
    from voxperm.errors import MissingDependencyError
    from voxperm.stokes import petsc

    real = builtins.__import__

    def no_petsc(name, *a, **kw):
        if name.startswith("petsc4py"):
            raise ImportError("No module named 'petsc4py'")
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_petsc)
    with pytest.raises(MissingDependencyError, match="run make mpi"):
        permeability(np.ones((6, 6, 6), bool), 1e-6, axis="x", backend="petsc")
    monkeypatch.setattr("importlib.util.find_spec", lambda name: None)
    assert petsc.petsc_available() is False


def test_unknown_backend_is_refused():
    from voxperm.errors import InputError

    with pytest.raises(InputError, match="unknown backend 'gpu'.*`backend`"):
        permeability(np.ones((6, 6, 6), bool), 1e-6, axis="x", backend="gpu")


@needs_petsc
def test_malformed_petsc_options_are_refused(capsys):
    from voxperm.cli import main
    from voxperm.errors import InputError

    with pytest.raises(InputError, match="does not start with '-'"):
        permeability(np.ones((6, 6, 6), bool), 1e-6, axis="x", backend="petsc",
                     petsc_options="ksp_monitor")
    assert main(["solve", str(SAMPLE), "--backend", "petsc", "--quiet",
                 "--petsc-options", "ksp_type gmres"]) == 2
    assert "does not start with '-'" in capsys.readouterr().err
