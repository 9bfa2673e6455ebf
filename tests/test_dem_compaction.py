"""Fabric measures and compaction options (the staged-loading tests come with
issue 4's completion; see the issue notes)."""
import numpy as np
import pytest

from voxperm.cli import main
from voxperm.dem.compaction import CompactionConfig, parse_stresses
from voxperm.dem.fabric import inclinations, orientation_fabric


def test_inclination_and_fabric_definitions():
    from voxperm.dem import Assembly, Material, ellipsoid_clump
    shp = ellipsoid_clump(4e-6, 2e-6, 1e-6, 10)
    # body axis a along x (flat), then a rotated 30 deg up about y
    th = np.radians(30)
    q = [[1, 0, 0, 0], [np.cos(-th / 2), 0, np.sin(-th / 2), 0]]
    asm = Assembly.from_shapes([shp, shp], [[0, 0, 0], [1e-5, 0, 0]], q, material=Material(kn=1))
    li, pi_ = inclinations(asm)
    assert li == pytest.approx([0.0, 30.0], abs=1e-9)
    assert pi_ == pytest.approx([0.0, 30.0], abs=1e-9)   # the a-b plane tilts with a
    F = orientation_fabric(np.eye(3))
    assert np.allclose(F, np.eye(3) / 3)


def test_parse_stresses_and_cli_errors(tmp_path, capsys):
    assert parse_stresses("0:16:1") == tuple(float(i) for i in range(17))
    assert parse_stresses("0,1,5") == (0.0, 1.0, 5.0)
    with pytest.raises(ValueError, match="start:stop:step"):
        parse_stresses("a:b")
    with pytest.raises(ValueError, match="increasing"):
        CompactionConfig(stresses_mpa=(2.0, 1.0))
    assert main(["compact", str(tmp_path / "none.h5"), "--out", str(tmp_path / "o.h5")]) == 2
    assert "not found" in capsys.readouterr().err


def test_stage_plot(tmp_path):
    pytest.importorskip("matplotlib")
    from voxperm.dem.plots import plot_stages
    recs = [dict(stress_mpa=s, porosity=0.44 - 0.001 * s,
                 mean_inclination_deg={"plate": 40 - 0.1 * s, "elongated": 20 - 0.05 * s})
            for s in (0.0, 1.0, 2.0)]
    out = plot_stages(recs, tmp_path / "stages.png")
    assert out.stat().st_size > 1000
