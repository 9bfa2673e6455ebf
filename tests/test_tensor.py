"""The periodic permeability tensor, its principal values and directions, and the results'
Python views (mappings, table)."""
import numpy as np
import pytest

import voxperm
from voxperm.analysis import principal_permeability
from voxperm.errors import InputError


def test_principal_values_and_directions_of_a_rotated_tensor():
    # K = R diag(k) R^T: the principal values are k and the directions R's columns (exact algebra)
    a = np.radians(30.0)
    r = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    k = r @ np.diag([300.0, 100.0, 10.0]) @ r.T
    out = principal_permeability(k)
    assert np.allclose(out["values"], [300.0, 100.0, 10.0], rtol=1e-12)
    d = np.array(out["directions"])
    for i in range(3):
        assert abs(abs(d[:, i] @ r[:, i]) - 1.0) < 1e-12
    assert np.allclose(out["dip_deg"], [30.0, 0.0, 60.0], atol=1e-9)
    assert out["asymmetry"] < 1e-15


def test_a_skew_part_is_reported_and_a_bad_tensor_refused():
    k = np.diag([1.0, 2.0, 3.0])
    k[0, 1] = 0.1
    assert principal_permeability(k)["asymmetry"] > 0.01
    with pytest.raises(InputError, match="3x3"):
        principal_permeability(np.eye(2))
    with pytest.raises(InputError, match="finite"):
        principal_permeability(np.full((3, 3), np.nan))


def test_inclined_slabs_have_their_principal_axes_along_and_across_the_slabs():
    # Pore slabs (i - k) mod 8 < 4 in a periodic 16^3 cell: planes inclined at 45 deg in the x-z
    # plane.  Face neighbours change i - k by 1, so the slabs never touch: no flow across them
    # (an eigenvalue 0 along (1, 0, -1)/sqrt 2), and the x <-> z mirror symmetry of the image puts
    # the other two axes along (1, 0, 1)/sqrt 2 and y.  Exact, independent of the resolution; the
    # tolerance 1e-4 covers the solver's rtol 1e-8 on each column.
    n = 16
    i, _, k = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    pore = (i - k) % 8 < 4
    res, _ = voxperm.solve_axes(pore, 1e-6, ["x", "y", "z"], bc="periodic", rtol=1e-8)
    an = res.anisotropy
    vals = np.array(an["principal_mD"])
    dirs = np.array(an["principal_directions"])
    assert vals[2] < 1e-4 * vals[0]
    across = np.array([1.0, 0.0, -1.0]) / np.sqrt(2)
    along = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    assert abs(abs(dirs[:, 2] @ across) - 1) < 1e-4
    j = int(np.argmax([abs(dirs[:, m] @ along) for m in range(2)]))
    assert abs(abs(dirs[:, j] @ along) - 1) < 1e-4
    assert abs(abs(dirs[1, 1 - j]) - 1) < 1e-4                 # the other one is y
    assert an["principal_dip_deg"][2] == pytest.approx(45.0, abs=0.01)
    assert an["tensor_asymmetry"] < 1e-4


def test_mappings_and_the_table_agree_with_the_axes():
    from voxperm.generators import sc_sphere_array

    res = voxperm.permeability(sc_sphere_array(12, 0.2), 1e-6, axis="all", bc="periodic")
    df = res.to_dataframe()
    assert list(df.index) == ["x", "y", "z"]
    for a, r in res.axes.items():
        assert df.loc[a, "k_mD"] == r.k_mD == res.k_mD[a]
        assert df.loc[a, "iterations"] == r.iterations
        assert res.k_m2[a] == r.k_m2
    assert res.summary().startswith("k_x = ")
