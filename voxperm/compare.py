"""FD against PNM on the same image: k, difference, wall time and peak memory.

:func:`compare` runs the MAC Stokes solver (with, for ``refine >= 2``, its
Richardson extrapolation from up-sampled images) and the pore-network model on
one image and axis, and returns one row per method -- the error-against-
run-time view.  The reference of the "difference" column is the FD
extrapolated value when there is one, else the FD value.

With ``isolate=True`` (the CLI default) each method runs in a fresh process
(``spawn``), so its wall time and peak resident memory are its own and do not
include the other method's; the image is passed to it as an array.
"""
from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .errors import InputError, NumericalError
from .io.images import check_pore, parse_voxel_size
from .pnm.network import DEFAULT_MODEL
from .units import MILLIDARCY_M2, peak_memory_mb

__all__ = ["Comparison", "MethodRow", "compare"]



@dataclass
class MethodRow:
    """One method of a :class:`Comparison`.

    Attributes
    ----------
    method : str
        E.g. ``"FD (MAC)"``, ``"FD extrapolated"``, ``"PNM (snow2, pyramids_and_cuboids)"``.
    k_m2, k_mD : float
    seconds : float
        Time of the method (its own process when isolated).
    peak_memory_mb : float
        Its peak resident memory (NaN where not measured separately).
    difference : float
        ``(k - k_ref) / k_ref``.
    details : dict
        Method-specific numbers (levels, network size, ...).
    """
    method: str
    k_m2: float
    k_mD: float
    seconds: float
    peak_memory_mb: float
    difference: float = float("nan")   # (k - k_ref) / k_ref
    details: dict = field(default_factory=dict)


@dataclass
class Comparison:
    """FD and PNM permeability of one image along one axis (:func:`compare`).

    Attributes
    ----------
    axis : str
    reference : str
        The method the differences are taken against.
    k_reference_m2 : float
    rows : list of MethodRow
    shape : tuple
    voxel_size_m : tuple
    porosity : float
    """
    axis: str
    reference: str
    k_reference_m2: float
    rows: list
    shape: tuple
    voxel_size_m: tuple
    porosity: float

    @property
    def ratio_pnm_fd(self) -> float:
        fd = next(r for r in self.rows if r.method.startswith("FD"))
        pnm = next(r for r in self.rows if r.method.startswith("PNM"))
        return pnm.k_m2 / fd.k_m2 if fd.k_m2 > 0 else float("nan")

    def to_dict(self) -> dict:
        """The comparison as plain numbers (JSON).

        Returns
        -------
        dict
        """
        return dict(axis=self.axis, reference=self.reference, k_reference_m2=self.k_reference_m2,
                    k_reference_mD=self.k_reference_m2 / MILLIDARCY_M2, ratio_pnm_fd=self.ratio_pnm_fd,
                    shape=list(self.shape), voxel_size_m=list(self.voxel_size_m),
                    porosity=self.porosity, rows=[asdict(r) for r in self.rows])

    def table(self) -> str:
        """The comparison as a printed table (method, k, difference, time, peak memory).

        Returns
        -------
        str
        """
        lines = [f"axis {self.axis}: difference from {self.reference}",
                 f"{'method':36} {'k (mD)':>12} {'diff':>8} {'time s':>8} {'peak MB':>8}"]
        for r in self.rows:
            d = "" if not np.isfinite(r.difference) else f"{r.difference:+.1%}"
            mem = "" if not np.isfinite(r.peak_memory_mb) else f"{r.peak_memory_mb:.0f}"
            lines.append(f"{r.method:36} {r.k_mD:12.5g} {d:>8} {r.seconds:8.2f} {mem:>8}")
        lines.append(f"PNM / FD = {self.ratio_pnm_fd:.3f}")
        return "\n".join(lines)


def _run_fd(pore, vs, axis, refine, kw):
    from .stokes import permeability, refine_study

    t = time.perf_counter()
    if refine and refine > 1:
        results, est = refine_study(pore, vs, axis=axis, levels=refine, **kw)
        e = est[axis]
        levels = [dict(k_m2=r.axes[axis].k_m2, seconds=r.axes[axis].seconds,
                       iterations=r.axes[axis].iterations,
                       relative_residual=r.axes[axis].relative_residual, dofs=r.axes[axis].dofs)
                  for r in results]
        out = dict(levels=levels, k_extrapolated_m2=e.k_extrapolated, error_estimate=e.error_estimate,
                   order=e.order)
    else:
        r = permeability(pore, vs, axis=axis, **kw).axes[axis]
        out = dict(levels=[dict(k_m2=r.k_m2, seconds=r.seconds, iterations=r.iterations,
                                relative_residual=r.relative_residual, dofs=r.dofs)])
    out["seconds"] = time.perf_counter() - t
    out["peak_memory_mb"] = peak_memory_mb()
    return out


def _run_pnm(pore, vs, axis, kw):
    from .pnm.network import pnm_permeability

    t = time.perf_counter()
    r = pnm_permeability(pore, vs, axis=axis, **kw).axes[axis]
    d = asdict(r)
    d["seconds_total"] = time.perf_counter() - t
    d["peak_memory_mb"] = peak_memory_mb()
    return d


def _child(conn, fn, args):
    try:
        conn.send(("ok", fn(*args)))
    except BaseException as e:  # sent back and re-raised in the parent
        try:
            conn.send(("error", e))
        except Exception:             # an exception that does not pickle: its text
            conn.send(("error", NumericalError(f"{e.__class__.__name__}: {e}")))
    finally:
        conn.close()


def _call(fn, args, isolate):
    if not isolate:
        return fn(*args)
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_child, args=(child, fn, args))
    p.start()
    child.close()
    try:
        status, value = parent.recv()
    except EOFError:
        p.join()
        raise NumericalError(f"{fn.__name__} died (exit code {p.exitcode}); out of memory?") from None
    p.join()
    if status == "error":
        raise value
    return value


def compare(pore, voxel_size, axis: str = "z", refine: int = 0, *, isolate: bool = True,
            fd_kw=None, pnm_kw=None) -> Comparison:
    """FD and PNM permeability of one image along ``axis``.

    Parameters
    ----------
    pore, voxel_size
        The image (True = pore) and its voxel size (metres).
    axis : {'x', 'y', 'z'}
    refine : int
        FD resolution study levels (2: the image and its 2x up-sampled copy).
    isolate : bool
        Run each method in its own process (own time and peak memory).
    fd_kw, pnm_kw : dict
        Passed to :func:`voxperm.stokes.permeability` and
        :func:`voxperm.pnm.pnm_permeability`.

    Returns
    -------
    Comparison
        One row per method (FD, FD extrapolated with ``refine``, PNM), the
        differences from the reference (the extrapolated FD value when there is
        one) and the PNM / FD ratio.

    Raises
    ------
    InputError
        For an unknown axis.
    NumericalError
        When an isolated method's process dies (e.g. out of memory); an error
        raised in that process is raised again here.
    """
    pore = check_pore(pore)
    vs = parse_voxel_size(voxel_size)
    axis = str(axis)
    if axis not in ("x", "y", "z"):
        raise InputError(f"unknown axis {axis!r}: use x, y or z")
    fd = _call(_run_fd, (pore, vs, axis, refine, dict(fd_kw or {})), isolate)
    pnm = _call(_run_pnm, (pore, vs, axis, dict(pnm_kw or {})), isolate)
    rows = []
    lv = fd["levels"]
    for i, level in enumerate(lv):
        name = "FD (MAC)" if len(lv) == 1 else f"FD (MAC) x{2 ** i} voxels"
        rows.append(MethodRow(name, level["k_m2"], level["k_m2"] / MILLIDARCY_M2,
                              level["seconds"], fd["peak_memory_mb"] if i == len(lv) - 1 else float("nan"),
                              details=level))
    ref_name, k_ref = "FD (MAC)", lv[0]["k_m2"]
    if "k_extrapolated_m2" in fd:
        k_ref = fd["k_extrapolated_m2"]
        ref_name = "FD extrapolated"
        rows.append(MethodRow("FD extrapolated", k_ref, k_ref / MILLIDARCY_M2, fd["seconds"], fd["peak_memory_mb"],
                              details=dict(error_estimate=fd["error_estimate"], order=fd["order"])))
    model = (pnm_kw or {}).get("model", DEFAULT_MODEL)
    rows.append(MethodRow(f"PNM (snow2, {model})",
                          pnm["k_m2"], pnm["k_mD"], pnm["seconds_total"], pnm["peak_memory_mb"],
                          details={k: pnm[k] for k in ("pores", "throats", "trimmed_pores",
                                                       "extraction_seconds", "flow_seconds",
                                                       "percolates", "message")}))
    for r in rows:
        r.difference = (r.k_m2 - k_ref) / k_ref if k_ref > 0 else float("nan")
    return Comparison(axis, ref_name, k_ref, rows, pore.shape, vs, float(pore.mean()))
