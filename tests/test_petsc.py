"""The PETSc backend in this process (one rank): options, errors, set-up messages.

k on 1 and 2 ranks against the serial backend is tests/test_mpi.py (``make test-mpi``).
petsc4py is not a test dependency (``make mpi`` installs it, CI runs it when the
install succeeds): without it these tests skip, and the skip is listed.
"""
import builtins
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE

from voxperm.io import read_image
from voxperm.stokes import permeability
from voxperm.stokes.petsc import petsc_available

ROOT = Path(__file__).resolve().parents[1]
needs_petsc = pytest.mark.skipif(not petsc_available(), reason="petsc4py not installed (make mpi)")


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


@needs_petsc
def test_fields_and_refine_are_refused_with_petsc(tmp_path):
    from voxperm.cli import main
    from voxperm.errors import InputError

    with pytest.raises(InputError, match="not gathered from the PETSc ranks"):
        permeability(np.ones((6, 6, 6), bool), 1e-6, axis="x", backend="petsc", return_fields=True)
    assert main(["solve", str(SAMPLE), "--backend", "petsc", "--quiet", "--refine", "2"]) == 2
    assert main(["solve", str(SAMPLE), "--backend", "petsc", "--quiet", "--fields",
                 str(tmp_path / "f.h5")]) == 2


@needs_petsc
def test_one_rank_reads_any_format_and_a_raw_file_in_c_order_by_slabs(tmp_path, capsys):
    """On one rank a format that cannot be read by slabs is read whole; a C-order raw file
    is read through a memory map and gives the k of the same image from HDF5."""
    from voxperm.cli import main

    im = read_image(ROOT / "data" / "berea_64.npz")
    raw = tmp_path / "b.raw"
    im.pore.astype(np.uint8).tofile(raw)           # C order: z fastest
    out = {}
    for name, args in (("npz", [str(ROOT / "data" / "berea_64.npz")]),
                       ("raw", [str(raw), "--shape", "64,64,64", "--dtype", "uint8", "--order", "C",
                                "--voxel-size", str(im.voxel_size[0])])):
        js = tmp_path / f"{name}.json"
        assert main(["solve", *args, "--backend", "petsc", "--quiet", "--axis", "x", "--json", str(js)]) == 0
        import json
        out[name] = json.loads(js.read_text())["axes"]["x"]["k_m2"]
    assert out["raw"] == pytest.approx(out["npz"], rel=1e-12)


def test_unknown_reading_options_are_refused():
    from voxperm.errors import InputError
    from voxperm.stokes.petsc import petsc_permeability

    with pytest.raises(InputError, match=r"unknown argument\(s\) \['treshold'\]"):
        petsc_permeability(str(SAMPLE), axis="x", treshold=90)
