"""Analysis of staged permeability results: anisotropy index per stage, the
piecewise-linear fit of 1/AI against stress (the paper's eq. 10), relative
decreases of k over stress intervals."""
from .anisotropy import anisotropy_fit, principal_permeability, relative_decrease, stage_anisotropy
from .fit import PiecewiseFit, Segment, line_fit, piecewise_linear_fit

__all__ = ["stage_anisotropy", "principal_permeability", "relative_decrease", "anisotropy_fit", "piecewise_linear_fit",
           "line_fit", "PiecewiseFit", "Segment"]
