"""Pore-network permeability of a voxel image: PoreSpy ``snow2`` + OpenPNM.

The recipe (:func:`pnm_permeability`):

1. the pore voxels that percolate along none of the flow axes (floating
   pores, dead clusters; the same face-connected test as the FD solver) are
   removed -- left in, SNOW2's watershed can hand a floating pore to two
   regions and so join pores that the image does not join;
   ``porespy.networks.snow2`` then extracts the network with the voxel size
   passed through (SI lengths) and boundary pores on both ends
   of every flow axis (PoreSpy's default 3-voxel pad);
2. geometry as in OpenPNM's tutorial *Working with extracted networks*:
   ``pore.diameter`` = ``pore.equivalent_diameter``, ``throat.diameter`` =
   ``throat.inscribed_diameter``, and the hydraulic size factors of the
   ``pyramids_and_cuboids`` conduit model (choose another of
   :data:`SIZE_FACTOR_MODELS` with ``model=``);
3. for each flow axis, the boundary pores of the other axes (they span whole
   faces and would join pores the image does not join) and every pore not in
   a cluster that touches both the inlet and the outlet are trimmed (isolated
   pores and dead clusters carry no flow, and OpenPNM refuses a clustered
   network); no such cluster means k = 0;
4. conduit segments that OpenPNM's length model makes negative (strongly
   overlapping pores, common at high porosity) get zero length instead of a
   negative conductance (:func:`clip_size_factors`; the count is reported);
5. ``StokesFlow`` with the same pressures, viscosity and the same length and
   area convention as the FD solver: ``k = Q mu L / (A dP)``, L the image
   length along the axis and A the image cross-section.

PoreSpy and OpenPNM are the ``pnm`` extra and are imported only here.
"""
from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputError, MissingDependencyError, NumericalError
from ..io.images import ImageError, check_pore, parse_voxel_size
from ..porespace import axis_index, flowing_fluid
from ..units import MILLIDARCY_M2

__all__ = ["PNMAxis", "PNMResult", "extract_network", "pnm_permeability", "SIZE_FACTOR_MODELS",
           "DEFAULT_MODEL"]

DEFAULT_MODEL = "pyramids_and_cuboids"
SIZE_FACTOR_MODELS = ("pyramids_and_cuboids", "cones_and_cylinders", "cubes_and_cuboids")
"""OpenPNM's 3D hydraulic size-factor models that apply to any snow2 network.

The others are left out on purpose (measured on the demo sample with OpenPNM 3.6):
``circles_and_rectangles``, ``squares_and_rectangles`` and
``trapezoids_and_rectangles`` are 2D models (k came out 10^6 times too high);
``spheres_and_cylinders`` and ``ncylinders_in_series`` need every throat
narrower than both its pores, which snow2's inscribed throat diameters do not
guarantee; the ``intersecting_*`` and ``hybrid_*`` models failed to evaluate on
these networks.  The three kept bracket the direct (FD) solution: cones and
cylinders narrower than the pore space, cubes and cuboids wider."""


def _import():
    try:
        import openpnm as op
        import porespy as ps
    except ImportError as e:
        raise MissingDependencyError(f"the pore-network model needs PoreSpy and OpenPNM ({e.name} is missing): "
                          'pip install -e ".[pnm]"') from None
    for name in ("openpnm", "porespy"):
        logging.getLogger(name).setLevel(logging.ERROR)
    return ps, op


@dataclass
class PNMAxis:
    """Pore-network permeability along one axis (same core keys as the FD
    solver's :class:`~voxperm.stokes.AxisResult`)."""

    axis: str
    k_m2: float
    k_mD: float
    percolates: bool
    seconds: float
    extraction_seconds: float
    flow_seconds: float
    pores: int
    throats: int
    trimmed_pores: int
    clipped_conduits: int = 0
    flux_in_m3s: float = 0.0
    flux_out_m3s: float = 0.0
    message: str = ""


@dataclass
class PNMResult:
    """Result of :func:`pnm_permeability`; ``to_dict()`` is the JSON of
    ``voxperm pnm`` (the schema of ``voxperm solve``: axes -> k_m2, k_mD, ...)."""

    shape: tuple
    voxel_size_m: tuple
    porosity: float
    model: str
    axes: dict
    viscosity_pa_s: float = 1e-3
    p_in_pa: float = 1.0
    p_out_pa: float = 0.0
    method: str = "pnm"
    network: object = field(default=None, repr=False)
    pressures: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        """The result in the JSON schema of ``voxperm solve``.

        Returns
        -------
        dict
        """
        d = dict(method=self.method, shape=list(self.shape), voxel_size_m=list(self.voxel_size_m),
                 porosity=self.porosity, bc="walls", fluid="liquid", model=self.model,
                 viscosity_pa_s=self.viscosity_pa_s, p_in_pa=self.p_in_pa, p_out_pa=self.p_out_pa,
                 axes={})
        for name, a in self.axes.items():
            x = asdict(a)
            x.pop("axis")
            d["axes"][name] = x
        return d


def extract_network(pore, voxel_size, axes=("x", "y", "z"), model: str = DEFAULT_MODEL):
    """SNOW2 network of ``pore`` with boundary pores on ``axes``, its geometry set.

    Parameters
    ----------
    pore : ndarray of bool
        The image (True = pore).
    voxel_size : float or sequence of 3 float
        Cubic voxels (m).
    axes : sequence of str
        Axes that get 3-voxel boundary pores.
    model : str
        OpenPNM hydraulic size-factor model (:data:`SIZE_FACTOR_MODELS`).

    Returns
    -------
    network : openpnm.network.Network
    seconds : float
        Time of the extraction.

    Raises
    ------
    MissingDependencyError
        Without PoreSpy and OpenPNM (the ``pnm`` extra).
    InputError
        For an unknown model.
    ImageError
        For voxels that are not cubic.
    NumericalError
        When OpenPNM cannot evaluate the model on this network.
    """
    ps, op = _import()
    if model not in SIZE_FACTOR_MODELS:
        raise InputError(f"unknown hydraulic size-factor model {model!r}: use one of "
                         f"{', '.join(SIZE_FACTOR_MODELS)}")
    t = time.perf_counter()
    vs = parse_voxel_size(voxel_size)
    if len(set(vs)) != 1:
        raise ImageError(f"the pore-network extraction needs cubic voxels, got {vs}: resample the image")
    bw = [3 if "xyz"[a] in [("xyz"[axis_index(x)]) for x in axes] else 0 for a in range(3)]
    snow = ps.networks.snow2(pore, boundary_width=bw, voxel_size=vs[0])
    pn = op.io.network_from_porespy(snow.network)
    pn["pore.diameter"] = pn["pore.equivalent_diameter"]
    pn["throat.diameter"] = pn["throat.inscribed_diameter"]
    pn["throat.spacing"] = pn["throat.total_length"]
    pn.add_model(propname="throat.hydraulic_size_factors",
                 model=getattr(op.models.geometry.hydraulic_size_factors, model), regen_mode="deferred")
    pn.regenerate_models()
    if "throat.hydraulic_size_factors" not in pn:
        raise NumericalError(f"OpenPNM could not evaluate the size-factor model {model!r} on this "
                             f"network: use another `model` ({', '.join(SIZE_FACTOR_MODELS)})")
    clip_size_factors(pn)
    return pn, time.perf_counter() - t


def clip_size_factors(pn) -> int:
    """Make every conduit segment's hydraulic size factor positive.

    Where two pores overlap strongly (large pores, short spacing: high-porosity
    media) OpenPNM's conduit-length models can give a segment a negative
    length, hence a negative size factor and a negative conductance.  Such a
    segment is given zero length -- no resistance, size factor +inf -- which is
    the nearest admissible geometry.  Returns the number of conduits changed
    (also stored as ``throat.size_factor_clipped``).

    Parameters
    ----------
    pn : openpnm.network.Network
        With ``throat.hydraulic_size_factors`` set.

    Returns
    -------
    int
        The number of conduits changed.

    Raises
    ------
    InputError
        When a conduit has no positive segment at all (degenerate geometry).
    """
    S = np.array(pn["throat.hydraulic_size_factors"], dtype=float, copy=True)
    bad = ~(np.isfinite(S) & (S > 0))
    S[bad] = np.inf
    if np.isinf(S).all(axis=1).any():
        raise InputError("a conduit has no positive segment length: the network geometry is "
                         "degenerate; try another `model`")
    # models stay as they are, but the stored values are the clipped ones
    pn.models.pop("throat.hydraulic_size_factors@all", None)
    pn["throat.hydraulic_size_factors"] = S
    pn["throat.size_factor_clipped"] = bad.any(axis=1)
    return int(bad.any(axis=1).sum())


def _spanning(pn, inlet, outlet, allowed):
    """Mask of the ``allowed`` pores in clusters (of allowed pores) that touch
    both ``inlet`` and ``outlet``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = pn.Np
    c = pn["throat.conns"]
    c = c[allowed[c[:, 0]] & allowed[c[:, 1]]]
    A = coo_matrix((np.ones(len(c)), (c[:, 0], c[:, 1])), shape=(n, n))
    _, lab = connected_components(A, directed=False)
    good = np.intersect1d(lab[inlet], lab[outlet])
    return np.isin(lab, good) & allowed


def pnm_permeability(pore, voxel_size, axis="z", *, model: str = DEFAULT_MODEL,
                     viscosity: float = 1e-3, p_in: float = 1.0, p_out: float = 0.0,
                     keep_network: bool = False) -> PNMResult:
    """Permeability along one or more axes by the pore-network model.

    The recipe is in the module docstring.  Non-percolating images give
    ``k = 0`` with ``percolates=False``.

    Parameters
    ----------
    pore : ndarray of bool
        The image (True = pore).
    voxel_size : float or sequence of 3 float
        Cubic voxels (m).
    axis : {'x', 'y', 'z', 'all'} or list
        Flow axes.
    model : str
        OpenPNM hydraulic size-factor model (:data:`SIZE_FACTOR_MODELS`).
    viscosity : float
        Pa s.
    p_in, p_out : float
        Inlet and outlet pressures (Pa).
    keep_network : bool
        Keep the OpenPNM network and the pore pressures of each axis (NaN in
        trimmed pores) in the result, for export.

    Returns
    -------
    PNMResult

    Raises
    ------
    ImageError
        For an all-solid image, a non-positive viscosity or ``p_in <= p_out``.
    MissingDependencyError
        Without PoreSpy and OpenPNM (the ``pnm`` extra).

    Examples
    --------
    >>> from voxperm.generators import sc_sphere_array
    >>> res = pnm_permeability(sc_sphere_array(40, 0.3), 1e-6, axis="z")  # doctest: +SKIP
    >>> res.axes["z"].k_mD                                                # doctest: +SKIP
    """
    pore = check_pore(pore)
    vs = parse_voxel_size(voxel_size)
    if not pore.any():
        raise ImageError("image has no pore voxels (all solid): check `pore_value` or `threshold`")
    if not (np.isfinite(viscosity) and viscosity > 0):
        raise ImageError(f"viscosity must be positive Pa s, got {viscosity}")
    if not p_in > p_out:
        raise ImageError(f"`p_in` ({p_in}) must exceed `p_out` ({p_out})")
    names = ["x", "y", "z"] if isinstance(axis, str) and axis == "all" else \
        ([axis] if isinstance(axis, (str, int)) else list(axis))
    names = ["xyz"[axis_index(a)] for a in names]
    ps, op = _import()
    t0 = time.perf_counter()
    spans = {n: flowing_fluid(pore, n) for n in names}
    fluid = np.logical_or.reduce(list(spans.values()))
    t_label = time.perf_counter() - t0
    pn, t_ext = extract_network(fluid, vs, names, model) if fluid.any() else (None, 0.0)
    t_ext += t_label
    out, pressures = {}, {}
    for name in names:
        t = time.perf_counter()
        if not spans[name].any():
            out[name] = PNMAxis(name, 0.0, 0.0, False, t_ext, t_ext, 0.0, 0, 0, 0,
                                message=f"the image does not percolate along {name}: k = 0")
            continue
        a = "xyz".index(name)
        L = pore.shape[a] * vs[a]
        A = np.prod([pore.shape[e] * vs[e] for e in range(3) if e != a])
        lab_in, lab_out = f"pore.{name}min", f"pore.{name}max"
        inlet = np.flatnonzero(pn[lab_in]) if lab_in in pn else np.zeros(0, int)
        outlet = np.flatnonzero(pn[lab_out]) if lab_out in pn else np.zeros(0, int)
        # the boundary pores of the other axes span whole faces: they would join pores
        # that the image does not join, so they go before the cluster search
        side = np.zeros(pn.Np, bool)
        for other in "xyz".replace(name, ""):
            for end in ("min", "max"):
                if f"pore.{other}{end}" in pn:
                    side |= pn[f"pore.{other}{end}"]
        keep = _spanning(pn, inlet, outlet, ~side) if len(inlet) and len(outlet) \
            else np.zeros(pn.Np, bool)
        n_trim = int(pn.Np - keep.sum())
        if not keep.any():
            out[name] = PNMAxis(name, 0.0, 0.0, False, t_ext + time.perf_counter() - t, t_ext,
                                time.perf_counter() - t, int(pn.Np), int(pn.Nt), n_trim,
                                message=f"no pore path joins the {name}min and {name}max faces: k = 0")
            continue
        net = pn
        if n_trim:
            net = op.network.Network(coords=pn["pore.coords"], conns=pn["throat.conns"])
            for k in pn.keys():
                if k not in ("pore.coords", "throat.conns", "pore.all", "throat.all"):
                    net[k] = pn[k]
            op.topotools.trim(net, pores=np.flatnonzero(~keep))
        water = op.phase.Phase(network=net)
        water["pore.viscosity"] = float(viscosity)
        water.add_model(propname="throat.hydraulic_conductance",
                        model=op.models.physics.hydraulic_conductance.generic_hydraulic)
        water.regenerate_models()
        sf = op.algorithms.StokesFlow(network=net, phase=water)
        pin, pout = net.pores(name + "min"), net.pores(name + "max")
        sf.set_value_BC(pores=pin, values=float(p_in))
        sf.set_value_BC(pores=pout, values=float(p_out))
        sf.run()
        q_in = float(sf.rate(pores=pin)[0])
        q_out = float(sf.rate(pores=pout)[0])
        k = q_in * viscosity * L / (A * (p_in - p_out))
        flow = time.perf_counter() - t
        if keep_network:
            pfull = np.full(pn.Np, np.nan)
            pfull[np.flatnonzero(keep)] = sf["pore.pressure"]
            pressures[name] = pfull
        clipped = int(np.sum(net["throat.size_factor_clipped"]))
        out[name] = PNMAxis(name, float(k), float(k / MILLIDARCY_M2), True, t_ext + flow, t_ext, flow,
                            int(net.Np), int(net.Nt), n_trim, clipped, q_in, -q_out,
                            message=f"{clipped} conduits had negative segment lengths (overlapping "
                                    "pores); set to zero" if clipped else "")
    return PNMResult(pore.shape, vs, float(pore.mean()), model, out, float(viscosity), float(p_in),
                     float(p_out), network=pn if keep_network else None, pressures=pressures)
