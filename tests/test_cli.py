"""The command line: output schema, exit codes and one-line errors."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE

from voxperm.cli import main
from voxperm.io import write_image


def run(*args):
    p = subprocess.run([sys.executable, "-m", "voxperm", *map(str, args)], capture_output=True,
                       text=True)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    from voxperm.generators import random_sphere_pack

    p = write_image(d / "small.h5", random_sphere_pack((16, 16, 16), 6, seed=2), 1e-6)
    return p


def test_solve_json_schema(small, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", str(small), "--axis", "all", "--json", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    for key in ("shape", "voxel_size_m", "porosity", "bc", "axes", "tensor_m2", "peak_memory_mb"):
        assert key in d
    assert d["shape"] == [16, 16, 16] and d["bc"] == "walls" and d["tensor_m2"] is None
    for a in "xyz":
        ax = d["axes"][a]
        for key in ("k_m2", "k_mD", "percolates", "connected_porosity", "iterations",
                    "relative_residual", "converged", "seconds", "dofs"):
            assert key in ax
        assert ax["k_mD"] == pytest.approx(ax["k_m2"] / 9.869233e-16)
    text = capsys.readouterr().out
    assert "k (mD)" in text


def test_solve_periodic_tensor_and_refine(small, tmp_path):
    out = tmp_path / "t.json"
    assert main(["solve", str(small), "--axis", "all", "--bc", "periodic", "--json", str(out),
                 "--quiet"]) == 0
    t = np.array(json.loads(out.read_text())["tensor_m2"])
    assert t.shape == (3, 3)
    out2 = tmp_path / "r.json"
    assert main(["solve", str(small), "--axis", "z", "--refine", "2", "--json", str(out2),
                 "--quiet"]) == 0
    z = json.loads(out2.read_text())["axes"]["z"]
    assert z["k_extrapolated_m2"] > 0 and 0 <= z["error_estimate"] < 1


def test_fields_output(small, tmp_path):
    import h5py

    assert main(["solve", str(small), "--axis", "x", "--fields", str(tmp_path / "f.h5"), "--quiet"]) == 0
    with h5py.File(tmp_path / "f.h5") as f:
        v = f["flow_x/velocity"][()]
        assert v.shape == (16, 16, 16, 3) and np.isfinite(v).all() and v[..., 0].mean() > 0
    assert main(["solve", str(small), "--axis", "x", "--fields", str(tmp_path / "f.vti"), "--quiet"]) == 0
    head = (tmp_path / "f.vti").read_text()[:400]
    assert "ImageData" in head and 'WholeExtent="0 16 0 16 0 16"' in head


def test_info(small, capsys, tmp_path):
    """``info`` prints and writes the image's porosity, its percolation along each axis and
    the solve memory, the same numbers as :func:`voxperm.stokes.image_info` and as counted
    from the image here."""
    from voxperm.io import read_image
    from voxperm.porespace import flowing_fluid
    from voxperm.stokes import image_info

    assert main(["info", str(small), "--json", str(tmp_path / "i.json")]) == 0
    out = capsys.readouterr().out
    im = read_image(small)
    phi = im.pore.mean()
    assert f"porosity   {phi:.5f}" in out
    d = json.loads((tmp_path / "i.json").read_text())
    assert d["porosity"] == pytest.approx(phi, rel=1e-12)
    assert d["shape"] == list(im.shape)
    for a, ax in enumerate("xyz"):
        flow = flowing_fluid(im.pore, a)          # fluid joined to both faces along the axis
        assert d["axes"][ax]["percolates"] == bool(flow.any())
        assert d["axes"][ax]["connected_porosity"] == pytest.approx(flow.mean(), rel=1e-12)
        assert f"axis {ax}     percolates {'yes' if flow.any() else 'no '}" in out
    ref = image_info(im.pore, im.voxel_size).to_dict()
    assert d["solve_memory_bytes"] == ref["solve_memory_bytes"] > 0
    assert d["solve_memory_bytes_by_solver"]["lean"] < d["solve_memory_bytes_by_solver"]["assembled"]
    assert f"{ref['solve_memory_bytes'] / 1e9:.2g}" in out


def test_non_percolating_exit_zero(tmp_path):
    im = np.ones((8, 8, 8), bool)
    im[:, :, 4] = False
    p = write_image(tmp_path / "np.h5", im, 1e-6)
    code, out, err = run("solve", p, "--axis", "z", "--json", tmp_path / "o.json", "--quiet")
    assert code == 0, err
    assert "does not percolate along z: k = 0" in out
    d = json.loads((tmp_path / "o.json").read_text())["axes"]["z"]
    assert d["k_m2"] == 0 and d["percolates"] is False


@pytest.mark.parametrize("setup,args,match", [
    ("nan", [], "NaN"),
    ("labels", [], "not binary"),
    ("novs", [], "no voxel size"),
    ("solid", [], "all solid"),
    ("empty", [], "empty"),
    ("corrupt", [], "corrupt"),
    ("float32", [], "not binary"),
    ("good", ["--axis", "w"], "invalid choice"),
    ("good", ["--voxel-size", "abc"], "not a number"),
    ("good", ["--bc", "open"], "invalid choice"),
])
def test_bad_input_one_line_nonzero(tmp_path, setup, args, match):
    p = tmp_path / "in.npy"
    vs = ["--voxel-size", "1e-6"]
    if setup == "nan":
        np.save(p, np.full((4, 4, 4), np.nan))
    elif setup == "labels":
        np.save(p, np.arange(64).reshape(4, 4, 4) % 3)
    elif setup == "float32":
        np.save(p, np.random.default_rng(0).random((4, 4, 4)).astype(np.float32))
    elif setup == "novs":
        np.save(p, np.ones((4, 4, 4), np.uint8))
        vs = []
    elif setup == "solid":
        np.save(p, np.zeros((4, 4, 4), np.uint8))
    elif setup == "empty":
        np.save(p, np.zeros((0, 4, 4), np.uint8))
    elif setup == "corrupt":
        p = tmp_path / "in.h5"
        p.write_bytes(b"garbage")
    else:
        np.save(p, np.ones((4, 4, 4), np.uint8))
        if "--voxel-size" in args:
            vs = []
    code, out, err = run("solve", p, *vs, *args, "--quiet")
    assert code == 2
    assert match in err
    assert len([l for l in err.strip().splitlines() if "error" in l]) == 1


def test_missing_file(tmp_path):
    code, _, err = run("info", tmp_path / "none.h5")
    assert code == 2 and "no such file" in err


def test_json_written_atomically(small, tmp_path, monkeypatch):
    """A write that dies half-way (disk full) leaves the old result whole and no
    temporary file behind: the JSON is written to a temporary name and renamed."""
    import pathlib

    out = tmp_path / "o.json"
    out.write_text('{"old": true}')
    real = pathlib.Path.write_text

    def dies_half_way(self, text, *a, **kw):
        real(self, text[:len(text) // 2], *a, **kw)      # part of the file reaches the disk
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_text", dies_half_way)
    with pytest.raises(OSError, match="No space left"):    # not voxperm's error: exit 1, traceback
        main(["solve", str(small), "--json", str(out), "--quiet"])
    monkeypatch.undo()
    assert json.loads(out.read_text()) == {"old": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.json"]
    # and a run that succeeds replaces it
    assert main(["solve", str(small), "--json", str(out), "--quiet"]) == 0
    assert "axes" in json.loads(out.read_text())


def test_library_errors_show_the_command_line_option(small, capsys):
    """Library errors name the Python argument; the CLI shows its option instead."""
    from voxperm.io import ImageError, read_image

    with pytest.raises(ImageError, match="`voxel_size`"):
        read_image(small, voxel_size="abc")
    assert main(["solve", str(small), "--voxel-size", "abc", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--voxel-size" in err and "`" not in err


def test_a_bug_is_not_reported_as_bad_input(small, monkeypatch):
    """Only voxperm's own errors map to exit 2; anything else propagates with its
    traceback (the console script exits 1)."""
    import voxperm.stokes.axes as axes

    def broken(*a, **kw):
        raise KeyError("a bug")

    monkeypatch.setattr(axes, "solve_axes", broken)
    with pytest.raises(KeyError, match="a bug"):
        main(["solve", str(small), "--quiet"])


def test_demo_sample_present():
    assert SAMPLE.exists()
    code, out, err = run("info", SAMPLE)
    assert code == 0 and "64 x 64 x 64" in out


def test_wrong_dtype_and_unconverged(tmp_path, small):
    p = tmp_path / "c.npy"
    np.save(p, np.ones((4, 4, 4), dtype=np.complex64))
    code, _, err = run("solve", p, "--voxel-size", "1e-6", "--quiet")
    assert code == 2 and "not numeric" in err
    # a solver stopped early is an error with its own exit code, not a silent k
    code, out, err = run("solve", small, "--maxiter", "2", "--quiet")
    assert code == 3 and "did not reach rtol" in err and "--maxiter" in err


def test_checkpoint_and_resume(small, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", str(small), "--axis", "all", "--json", str(out), "--quiet"]) == 0
    full = json.loads(out.read_text())
    # simulate a run killed after the first axis: keep only x in the checkpoint
    part = dict(full)
    part["axes"] = {"x": full["axes"]["x"]}
    out.write_text(json.dumps(part))
    capsys.readouterr()
    assert main(["solve", str(small), "--axis", "all", "--json", str(out), "--resume", "--quiet"]) == 0
    assert "resuming: axes x already solved" in capsys.readouterr().out
    again = json.loads(out.read_text())
    assert list(again["axes"]) == ["x", "y", "z"]
    for a in "xyz":
        assert again["axes"][a]["k_m2"] == pytest.approx(full["axes"][a]["k_m2"], rel=1e-12)
    assert again["axes"]["x"]["seconds"] == full["axes"]["x"]["seconds"]  # reused, not re-solved
    # other settings: nothing reused
    assert main(["solve", str(small), "--axis", "x", "--rtol", "1e-8", "--json", str(out),
                 "--resume", "--quiet"]) == 0
    assert "solving everything again" in capsys.readouterr().out
    # periodic tensor survives a resume too
    assert main(["solve", str(small), "--axis", "all", "--bc", "periodic", "--json", str(out),
                 "--quiet"]) == 0
    t1 = json.loads(out.read_text())["tensor_m2"]
    assert main(["solve", str(small), "--axis", "all", "--bc", "periodic", "--json", str(out),
                 "--resume", "--quiet"]) == 0
    assert json.loads(out.read_text())["tensor_m2"] == t1


def test_headless_solve_imports_no_plotting(small):
    code = ("import sys; from voxperm.cli import main; main(['solve', %r, '--quiet']); "
            "bad = [m for m in ('matplotlib', 'pyvista', 'vtk', 'porespy', 'openpnm') if m in sys.modules]; "
            "print('IMPORTED', bad)") % str(small)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "IMPORTED []" in p.stdout


def test_convert_writes_slab_readable_hdf5(tmp_path, capsys):
    """`voxperm convert` keeps every voxel and the voxel size and stores one chunk per
    x-layer (what MPI ranks read slab by slab); a slab read gives the same layers."""
    import h5py

    from voxperm.io import read_image
    from voxperm.io.slabs import image_layout, read_slab

    src = SAMPLE.parent / "berea_64.npz"
    out = tmp_path / "b.h5"
    assert main(["convert", str(src), str(out)]) == 0
    assert "readable by slabs" in capsys.readouterr().out
    a, b = read_image(src), read_image(out)
    assert (a.pore == b.pore).all() and a.voxel_size == b.voxel_size
    with h5py.File(out) as f:
        assert f["image"].chunks == (1, 64, 64)
    lay = image_layout(out)
    assert (read_slab(out, lay, 10, 20) == a.pore[10:20]).all()
    assert main(["convert", str(tmp_path / "missing.npz"), str(tmp_path / "x.h5")]) == 2


def test_ctrl_c_during_a_solve_exits_130_and_resumes(tmp_path):
    """SIGINT to a running ``voxperm solve --axis all`` once the first axis is written: exit
    130, one line saying where the finished axes are, and ``--resume`` solves only the rest
    (the resumed k of the first axis is the one written before the interrupt)."""
    import signal
    import subprocess
    import sys
    import time

    from voxperm.generators import random_sphere_pack

    im = random_sphere_pack((72, 72, 72), diameter=12, solid_fraction=0.6, seed=2)
    src = write_image(tmp_path / "pack.h5", im, 1e-6)
    out = tmp_path / "k.json"
    cmd = [sys.executable, "-m", "voxperm", "solve", str(src), "--axis", "all", "--json", str(out), "--quiet"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not out.exists() and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.05)
    assert p.poll() is None, "the solve ended before it could be interrupted"
    first = json.loads(out.read_text())["axes"]
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0] and str(out) in lines[0] and "--resume" in lines[0]
    assert 1 <= len(first) < 3
    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    done = json.loads(out.read_text())["axes"]
    assert set(done) == {"x", "y", "z"}
    for a, d in first.items():
        assert done[a]["k_m2"] == d["k_m2"]


def test_solve_all_axes_prints_the_anisotropy(small, tmp_path, capsys):
    """``solve --axis all`` prints k_v/k_h = k_z / mean(k_x, k_y), from the k it wrote."""
    out = tmp_path / "k.json"
    assert main(["solve", str(small), "--axis", "all", "--json", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    k = {a: d["k_mD"] for a, d in json.loads(out.read_text())["axes"].items()}
    ai = k["z"] / (0.5 * (k["x"] + k["y"]))
    assert f"anisotropy k_v/k_h = {ai:.4g}" in text
    assert f"summary: k_x = {k['x']:.4g} mD" in text and f"k_v/k_h = {ai:.3f}" in text


def test_periodic_solve_prints_the_principal_axes(small, capsys):
    """With the tensor, ``solve`` prints its principal permeabilities, largest first, each
    with a unit direction, and the asymmetry check."""
    assert main(["solve", str(small), "--axis", "all", "--bc", "periodic", "--quiet"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "principal k" in ln]
    assert len(lines) == 3
    ks = [float(ln.split("=")[1].split()[0]) for ln in lines]
    assert ks == sorted(ks, reverse=True)
    for ln in lines:
        v = np.array([float(t) for t in ln.split("(")[1].split(")")[0].split(",")])
        assert abs(np.linalg.norm(v) - 1) < 2e-3              # printed to 3 decimals


def test_every_written_json_field_is_documented(tmp_path):
    """Each key ``voxperm solve --json`` writes (walls, periodic with the tensor, the gas form,
    a resolution study) is named in docs/formats.md."""
    import re

    from voxperm.generators import random_sphere_pack

    doc = (Path(__file__).resolve().parents[1] / "docs" / "formats.md").read_text()
    documented = set(re.findall(r"`([a-z_0-9A-Z]+)`", doc))
    src = write_image(tmp_path / "p.h5", random_sphere_pack((16, 16, 16), diameter=6, solid_fraction=0.5,
                                                            seed=1), 1e-6)
    written = set()
    for i, extra in enumerate((["--axis", "x"], ["--axis", "all", "--bc", "periodic"],
                               ["--axis", "x", "--fluid", "gas"], ["--axis", "x", "--refine", "2"])):
        out = tmp_path / f"k{i}.json"
        assert main(["solve", str(src), "--json", str(out), "--quiet", *extra]) == 0
        d = json.loads(out.read_text())
        written |= set(d)
        for ax in d["axes"].values():
            written |= set(ax)
    missing = sorted(written - documented)
    assert not missing, f"written but not in docs/formats.md: {missing}"


def test_solve_says_how_it_read_a_grey_image(tmp_path, capsys):
    """A grey image is read by the threshold rule the user gave, and solve and info print it
    with the porosity it gives (so a bright-pore image read the wrong way round is seen)."""
    import tifffile

    rng = np.random.default_rng(0)
    grey = np.where(rng.random((12, 12, 12)) < 0.6, 40, 200).astype(np.uint8)   # dark = pore
    f = tmp_path / "g.tif"
    tifffile.imwrite(f, np.moveaxis(grey, 2, 0))               # pages are z
    for pore, phi in (("below", (grey < 90).mean()), ("above", (grey >= 90).mean())):
        assert main(["info", str(f), "--voxel-size", "1e-6", "--threshold", "90", "--pore", pore]) == 0
        sign = "<" if pore == "below" else ">="
        assert f"porosity   {phi:.5f} (pore = grey {sign} 90)" in capsys.readouterr().out
    assert main(["solve", str(f), "--voxel-size", "1e-6", "--threshold", "90", "--axis", "z", "--quiet"]) == 0
    assert f"porosity {(grey < 90).mean():.4f} (pore = grey < 90)" in capsys.readouterr().out


def test_threads_option_sets_the_compute_threads_and_refuses_bad_counts(small, capsys, monkeypatch):
    """Every command takes --threads N (numba's thread count); a count outside 1..cores is bad
    input (exit 2, one line)."""
    import numba

    import voxperm.cli._main as m

    seen = []
    monkeypatch.setattr(numba, "set_num_threads", lambda n: seen.append(n))
    assert main(["solve", str(small), "--axis", "z", "--threads", "1", "--quiet"]) == 0
    assert seen == [1]
    capsys.readouterr()
    top = numba.config.NUMBA_NUM_THREADS
    assert main(["solve", str(small), "--threads", str(top + 1), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"outside 1 to {top}" in err[0]
    assert main(["pack", "--threads", "0", "--out", "x.h5"]) == 2
    assert m.set_threads(None) is None and seen == [1]
