"""Pore networks: PoreSpy ``snow2`` extraction + OpenPNM Stokes flow
(:func:`pnm_permeability`); the FD-vs-PNM comparison is :func:`voxperm.compare.compare`.

Needs the ``pnm`` extra (``pip install -e ".[pnm]"``); importing this package
does not import PoreSpy or OpenPNM until a network is extracted.
"""
from .network import (DEFAULT_MODEL, SIZE_FACTOR_MODELS, PNMAxis, PNMResult, extract_network,
                      pnm_permeability)

__all__ = ["pnm_permeability", "extract_network", "PNMResult", "PNMAxis", "SIZE_FACTOR_MODELS",
           "DEFAULT_MODEL"]
