"""Pore-network comparison: PoreSpy ``snow2`` extraction + OpenPNM Stokes flow
(:func:`pnm_permeability`), and the FD-vs-PNM comparison (:func:`compare`).

Needs the ``pnm`` extra (``pip install -e ".[pnm]"``); importing this package
does not import PoreSpy or OpenPNM until a network is extracted.
"""
from .compare import Comparison, compare
from .network import DEFAULT_MODEL, SIZE_FACTOR_MODELS, PNMAxis, PNMResult, extract_network, pnm_permeability

__all__ = ["pnm_permeability", "extract_network", "PNMResult", "PNMAxis", "SIZE_FACTOR_MODELS",
           "DEFAULT_MODEL", "compare", "Comparison"]
