"""The FD-vs-PNM notebooks run top to bottom (small sizes) and draw their figures."""
from pathlib import Path

import matplotlib  # noqa: F401  (declared by the test extra: missing fails the run)
import nbclient
import nbformat
import porespy  # noqa: F401
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("name, figures", [
    ("fd_vs_pnm_spheres.ipynb", ["fd_vs_pnm_spheres_k_porosity.png", "fd_vs_pnm_spheres_error_time.png"]),
    ("fd_vs_pnm_ct.ipynb", ["fd_vs_pnm_ct_slices.png", "fd_vs_pnm_ct_psd.png", "fd_vs_pnm_ct_k.png"]),
])
def test_notebook_runs(tmp_path, monkeypatch, name, figures):
    monkeypatch.setenv("VOXPERM_NB_SIZE", "small")
    monkeypatch.setenv("VOXPERM_NB_OUT", str(tmp_path))
    nb = nbformat.read(EXAMPLES / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(EXAMPLES)}})
    client.execute()
    for f in figures:
        assert (tmp_path / f).stat().st_size > 5000, f
    # the conclusion cell printed numbers computed by the notebook
    last = nb.cells[-1].outputs
    text = "".join(o.get("text", "") for o in last if o.get("output_type") == "stream")
    assert "PNM" in text and any(ch.isdigit() for ch in text)
