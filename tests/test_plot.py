"""Pictures: slices, the flowing pore space, the grey histogram, the 3D render, ``voxperm view``."""
import subprocess
import sys

import numpy as np
import pytest

from voxperm import plot
from voxperm.errors import InputError


def _channel():
    pore = np.zeros((6, 6, 8), bool)
    pore[2:4, 2:4, :] = True            # a duct from z = 0 to the top: flows along z
    pore[0, 0, 3] = True                # an isolated voxel
    pore[4, 2:4, 2] = True              # a dead-end pocket on the duct: connected
    return pore


def test_flow_classes_tell_connected_from_isolated_pore():
    c = plot.flow_classes(_channel(), "z")
    assert (c == 2).sum() == 2 * 2 * 8 + 2      # duct plus the pocket, which touches it (walls rule)
    assert c[0, 0, 3] == 1 and c[0, 0, 0] == 0
    assert (plot.flow_classes(_channel(), "x") == 2).sum() == 0    # nothing crosses along x


def test_slice_figure_rows_and_checks():
    pore = _channel()
    fig = plot.slice_figure(pore, axis="z")
    images = [ax for ax in fig.axes if ax.get_images()]
    assert len(images) == 6
    sp = np.where(pore, 1e-6, 0.0)
    fig = plot.slice_figure(pore, axis="z", speed=sp, index=(2, 2, 3))
    assert len([ax for ax in fig.axes if ax.get_images()]) == 9
    assert fig.axes[2].get_title() == "z = 3 (x-y plane)"
    with pytest.raises(InputError, match="outside the image"):
        plot.slice_figure(pore, index=9)
    with pytest.raises(InputError, match="does not match the image"):
        plot.slice_figure(pore, speed=np.zeros((2, 2, 2)))
    with pytest.raises(InputError, match=r"\(nx, ny, nz, 3\)"):
        plot.speed_of(np.zeros((2, 2, 2)))


def test_histogram_legend_gives_the_porosity_of_the_threshold():
    grey = np.arange(100, dtype=np.uint8).reshape(4, 5, 5)
    fig = plot.histogram_figure(grey, 30)
    (label,) = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "porosity 0.300" in label


def _nonblank(path):
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    return img.ndim == 3 and img[..., :3].std() > 0.05


def test_save_figure_writes_through_a_temporary_file(tmp_path):
    fig = plot.slice_figure(_channel())
    out = plot.save_figure(fig, tmp_path / "a" / "s.png")
    assert _nonblank(out) and [p.name for p in out.parent.iterdir()] == ["s.png"]


def test_render_3d_off_screen(tmp_path):
    pytest.importorskip("pyvista")
    try:
        out = plot.render_3d(_channel(), tmp_path / "r.png", speed=np.where(_channel(), 1.0, 0.0))
    except plot.MissingDependencyError as exc:          # no OSMesa/EGL: the message says so
        pytest.skip(str(exc))
    assert _nonblank(out)


def test_voxperm_view_writes_the_figures_and_refuses_bad_input(tmp_path):
    from voxperm.io import write_image

    img = tmp_path / "c.h5"
    write_image(img, _channel(), 1e-6)
    run = lambda *a: subprocess.run([sys.executable, "-m", "voxperm", *a], capture_output=True,  # noqa: E731
                                    text=True, timeout=300)
    fl = tmp_path / "fl.h5"
    assert run("solve", str(img), "--fields", str(fl), "--quiet").returncode == 0
    p = run("view", str(img), "--fields", str(fl), "--out", str(tmp_path / "v.png"),
            "--histogram", str(tmp_path / "h.png"), "--slice", "2,2,3")
    assert p.returncode == 0, p.stderr
    assert _nonblank(tmp_path / "v.png") and _nonblank(tmp_path / "h.png")
    p = run("view", str(img), "--fields", str(fl), "--axis", "x", "--out", str(tmp_path / "w.png"))
    assert p.returncode == 2 and "holds no flow along x" in p.stderr and len(p.stderr.splitlines()) == 1
    p = run("view", str(img), "--slice", "a,b", "--out", str(tmp_path / "w.png"))
    assert p.returncode == 2 and "--slice" in p.stderr
    assert not (tmp_path / "w.png").exists()


def test_bad_fields_files_and_boundary_names_are_one_line_errors(tmp_path):
    from voxperm.io.fields import read_velocity

    with pytest.raises(InputError, match="not a .h5 fields file"):
        read_velocity(tmp_path / "flow.vti", "z")
    with pytest.raises(InputError, match="no such file"):
        read_velocity(tmp_path / "flow.h5", "z")
    (tmp_path / "bad.h5").write_text("not hdf5")
    with pytest.raises(InputError, match="corrupt or not HDF5"):
        read_velocity(tmp_path / "bad.h5", "z")
    with pytest.raises(InputError, match="unknown bc 'wall'"):
        plot.flow_classes(_channel(), "z", bc="wall")
