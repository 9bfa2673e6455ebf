"""Image reading/writing: every format, and a clear error for every bad input."""
import h5py
import numpy as np
import pytest
import tifffile

from voxperm.io import ImageError, read_image, write_image
from voxperm.porespace import flowing_fluid, percolating_fluid_periodic, summarize


@pytest.fixture
def im():
    rng = np.random.default_rng(1)
    return rng.random((5, 6, 7)) < 0.6


def test_h5_roundtrip(tmp_path, im):
    p = write_image(tmp_path / "a.h5", im, 2e-6, origin=(1e-6, 0, 0), attrs={"note": "x"})
    r = read_image(p)
    assert r.pore.dtype == bool and np.array_equal(r.pore, im)
    assert r.voxel_size == (2e-6,) * 3 and r.origin == (1e-6, 0, 0)
    with h5py.File(p) as f:
        assert f["image"].dtype == np.uint8 and f["image"].compression == "gzip"


def test_h5_three_voxel_sizes_and_dataset(tmp_path, im):
    p = tmp_path / "b.hdf5"
    with h5py.File(p, "w") as f:
        f["scan/seg"] = im.astype(np.uint8)
        f.attrs["voxel_size"] = [1e-6, 2e-6, 3e-6]
    r = read_image(p, dataset="scan/seg")
    assert r.voxel_size == (1e-6, 2e-6, 3e-6)
    with pytest.raises(ImageError, match="no dataset .image.*`dataset`"):
        read_image(p)


def test_voxel_size_override_and_missing(tmp_path, im):
    np.save(tmp_path / "a.npy", im)
    with pytest.raises(ImageError, match="no voxel size.*`voxel_size`"):
        read_image(tmp_path / "a.npy")
    assert read_image(tmp_path / "a.npy", voxel_size="4e-6").voxel_size == (4e-6,) * 3
    with pytest.raises(ImageError, match="positive"):
        read_image(tmp_path / "a.npy", voxel_size=-1)


def test_npz_key_im_or_single(tmp_path, im):
    np.savez(tmp_path / "a.npz", im=im, other=np.zeros(3))
    assert np.array_equal(read_image(tmp_path / "a.npz", voxel_size=1e-6).pore, im)
    np.savez(tmp_path / "b.npz", foo=im)
    assert np.array_equal(read_image(tmp_path / "b.npz", voxel_size=1e-6).pore, im)
    np.savez(tmp_path / "c.npz", a=im, b=im)
    with pytest.raises(ImageError, match="several arrays"):
        read_image(tmp_path / "c.npz", voxel_size=1e-6)


def test_tiff_stack_axis_order(tmp_path, im):
    # pages = z, rows = y, columns = x
    stack = im.transpose(2, 1, 0).astype(np.uint8)
    tifffile.imwrite(tmp_path / "s.tif", stack)
    r = read_image(tmp_path / "s.tif", voxel_size=1e-6)
    assert r.shape == im.shape and np.array_equal(r.pore, im)
    d = tmp_path / "slices"
    d.mkdir()
    for z in range(stack.shape[0]):  # natural sort: 2 before 10
        tifffile.imwrite(d / f"slice_{z}.tif", stack[z])
    assert np.array_equal(read_image(d, voxel_size=1e-6).pore, im)


def test_grey_threshold(tmp_path):
    grey = np.arange(4 * 4 * 4, dtype=np.uint8).reshape(4, 4, 4) * 3
    np.save(tmp_path / "g.npy", grey)
    with pytest.raises(ImageError, match="not binary.*`threshold`"):
        read_image(tmp_path / "g.npy", voxel_size=1e-6)
    below = read_image(tmp_path / "g.npy", voxel_size=1e-6, threshold=90).pore
    above = read_image(tmp_path / "g.npy", voxel_size=1e-6, threshold=90, pore="above").pore
    assert np.array_equal(below, grey < 90) and np.array_equal(above, ~below)


def test_otsu_threshold_matches_scikit_image(tmp_path):
    # reference: scikit-image's threshold_otsu, whose classes are value <= t and value > t;
    # ours are value < T and value >= T, so on integer images T = t + 1 exactly, and on float
    # images the two agree within one of the 256 histogram bins
    from skimage.filters import threshold_otsu

    rng = np.random.default_rng(3)
    grey = np.clip(np.r_[rng.normal(60, 15, 30000), rng.normal(170, 25, 20000)], 0, 255).astype(np.uint8)
    grey = grey.reshape(50, 40, 25)
    from voxperm.io import otsu_threshold

    assert otsu_threshold(grey) == threshold_otsu(grey) + 1
    f = grey.astype(float) / 255 + rng.normal(0, 1e-3, grey.shape)
    assert abs(otsu_threshold(f) - threshold_otsu(f)) <= (f.max() - f.min()) / 256
    np.save(tmp_path / "g.npy", grey)
    im = read_image(tmp_path / "g.npy", voxel_size=1e-6, threshold="otsu")
    t = im.attrs["threshold"]
    assert np.array_equal(im.pore, grey < t)
    assert im.attrs["reading_rule"] == f"pore = grey < {t:g}, Otsu's threshold"
    with pytest.raises(ImageError, match="neither a number nor 'otsu'"):
        read_image(tmp_path / "g.npy", voxel_size=1e-6, threshold="mean")
    with pytest.raises(ImageError, match="single grey value"):
        otsu_threshold(np.full((3, 3, 3), 7, np.uint8))


def test_pore_value(tmp_path, im):
    np.save(tmp_path / "l.npy", np.where(im, 255, 0).astype(np.uint8))
    with pytest.raises(ImageError, match="pore value 1 not in the image.*`pore_value`"):
        read_image(tmp_path / "l.npy", voxel_size=1e-6)
    assert np.array_equal(read_image(tmp_path / "l.npy", voxel_size=1e-6, pore_value=255).pore, im)
    assert np.array_equal(read_image(tmp_path / "l.npy", voxel_size=1e-6, pore_value=0).pore, ~im)


def test_raw(tmp_path, im):
    a = im.astype(np.uint8)
    a.ravel(order="F").tofile(tmp_path / "a.raw")
    r = read_image(tmp_path / "a.raw", voxel_size=1e-6, shape="5,6,7", dtype="uint8")
    assert np.array_equal(r.pore, im)
    with pytest.raises(ImageError, match="needs `shape`"):
        read_image(tmp_path / "a.raw", voxel_size=1e-6)
    with pytest.raises(ImageError, match="bytes but shape"):
        read_image(tmp_path / "a.raw", voxel_size=1e-6, shape="5,6,8", dtype="uint8")


@pytest.mark.parametrize("name,content,match", [
    ("bad.h5", b"not an hdf5 file", "corrupt"),
    ("bad.npz", b"PK\x03\x04garbage", "corrupt"),
    ("bad.npy", b"\x93NUMPYgarbage", "corrupt"),
    ("bad.tif", b"II*\x00garbage", "corrupt"),
])
def test_corrupt_files(tmp_path, name, content, match):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(ImageError, match=match):
        read_image(tmp_path / name, voxel_size=1e-6)


def test_bad_arrays(tmp_path):
    cases = {
        "nan.npy": (np.full((3, 3, 3), np.nan), "NaN"),
        "empty.npy": (np.zeros((0, 3, 3)), "empty"),
        "flat.npy": (np.ones((3, 3)), "3D"),
        "text.npy": (np.array([["a"]]).reshape(1, 1, 1), "not numeric"),
        "labels.npy": (np.arange(27).reshape(3, 3, 3) % 3, "not binary"),
    }
    for name, (arr, match) in cases.items():
        np.save(tmp_path / name, arr)
        with pytest.raises(ImageError, match=match):
            read_image(tmp_path / name, voxel_size=1e-6)


def test_unknown_format_and_missing(tmp_path):
    (tmp_path / "a.xyz").write_text("1")
    with pytest.raises(ImageError, match="unknown image format"):
        read_image(tmp_path / "a.xyz", voxel_size=1e-6)
    with pytest.raises(ImageError, match="no such file"):
        read_image(tmp_path / "nope.h5")


def test_write_is_atomic(tmp_path, im, monkeypatch):
    p = write_image(tmp_path / "keep.h5", im, 1e-6)
    before = p.read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(h5py.File, "create_dataset", boom)
    with pytest.raises(RuntimeError):
        write_image(p, ~im, 1e-6)
    assert p.read_bytes() == before
    assert [q.name for q in tmp_path.iterdir()] == ["keep.h5"]


def test_connectivity_rules():
    im = np.zeros((6, 6, 6), bool)
    im[:, 1, 1] = True            # spans x
    im[2, 1, 2:5] = True          # dead-end branch of it: stays
    im[0:3, 4, 4] = True          # touches the inlet only: goes
    im[3, 3, 3] = True            # isolated: goes
    f = flowing_fluid(im, "x")
    assert f[:, 1, 1].all() and f[2, 1, 2:5].all()
    assert not f[0:3, 4, 4].any() and not f[3, 3, 3]
    s = summarize(im, "x")
    assert s.percolates and s.connected_porosity < s.porosity
    assert not summarize(im, "y").percolates


def test_periodic_winding():
    im = np.zeros((6, 6, 6), bool)
    im[:, 2, 2] = True            # wraps along x
    im[1:5, 4, 4] = True          # touches no face: no winding
    im[0, 0, :] = True            # wraps along z
    f = percolating_fluid_periodic(im, "x")
    assert f[:, 2, 2].all() and not f[1:5, 4, 4].any() and not f[0, 0, 3]
    assert percolating_fluid_periodic(im, "z")[0, 0, :].all()
    # a cluster spanning 0..n-1 without a periodic connection does not wrap
    im2 = np.zeros((6, 6, 6), bool)
    im2[0:3, 1, 1] = True
    im2[2, 1:4, 1] = True
    im2[2:6, 3, 1] = True         # touches x = 0 and x = 5, at different (y, z)
    assert flowing_fluid(im2, "x").any()
    assert not percolating_fluid_periodic(im2, "x").any()


def test_slab_reader_checks_a_raw_layout_like_the_whole_image_reader(tmp_path):
    """The slab reader uses read_image's raw checks: a bad shape or dtype is one clear error."""
    from voxperm.io import ImageError
    from voxperm.io.slabs import image_layout, read_slab

    raw = tmp_path / "a.raw"
    np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4).astype(bool).astype(np.uint8).tofile(raw)
    with pytest.raises(ImageError, match="is not NX,NY,NZ integers"):
        image_layout(raw, shape="2,x,4", dtype="uint8", order="C")
    with pytest.raises(ImageError, match="unknown `dtype`"):
        image_layout(raw, shape="2,3,4", dtype="nonsense", order="C")
    with pytest.raises(ImageError, match="needs 48"):
        image_layout(raw, shape="2,3,4", dtype="uint16", order="C")
    lay = image_layout(raw, shape="2,3,4", dtype="uint8", order="C", voxel_size=1e-6)
    assert read_slab(raw, lay, 1, 2).shape == (1, 3, 4)
    with pytest.raises(ImageError, match="has no dataset 'other' \\(datasets: image\\)"):
        p = tmp_path / "i.h5"
        from voxperm.io import write_image
        write_image(p, np.ones((2, 2, 2), bool), 1e-6)
        image_layout(p, dataset="other")


def test_toml_writer_round_trips_a_study_config(tmp_path):
    # the writer's output read back by Python's own TOML reader gives the same document
    import tomllib
    from pathlib import Path

    from voxperm.io.tomlfile import dumps, write_toml

    root = Path(__file__).resolve().parents[1]
    for name in ("paper_homogeneous.toml", "paper_shenhu.toml"):
        doc = tomllib.loads((root / "examples" / name).read_text())
        assert tomllib.loads(dumps(doc, header="made by a test\nline two")) == doc
    write_toml(tmp_path / "c.toml", {"a": {"s": 'q"uote\\d', "x": [1, 2.5, True]}})
    assert tomllib.loads((tmp_path / "c.toml").read_text()) == {"a": {"s": 'q"uote\\d', "x": [1, 2.5, True]}}
    with pytest.raises(ValueError, match="no value"):
        dumps({"x": float("nan")})
