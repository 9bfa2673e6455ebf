"""Piecewise-linear fit with an automatic breakpoint (the form of the paper's eq. 10).

The paper fits the inverse anisotropy index against stress with two straight
lines, ``1/AI = 0.059 P + 1.798`` below 3 MPa and ``0.001 P + 1.961`` above.
:func:`piecewise_linear_fit` searches every split of the (sorted) points into
a left part ``x <= b`` and a right part ``x > b`` with at least ``min_points``
each, fits a least-squares line to each part, and keeps the split with the
smallest total squared error.  The two-line model is reported only when it is
significant: the statistic ``T = SSE_one_line / SSE_two_lines`` (maximised over
the breakpoints) is compared with its distribution under a single line with
Gaussian noise of the fitted size, sampled by a parametric bootstrap (999
replicates, fixed seed), and the break is kept when ``p < alpha`` (0.01).  The
bootstrap accounts for the search over breakpoints, which an information
criterion does not: BIC picked a false break for 27 % of noisy straight lines.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["Segment", "PiecewiseFit", "line_fit", "piecewise_linear_fit"]


@dataclass
class Segment:
    """One straight line y = slope x + intercept fitted on x_min..x_max."""

    slope: float
    intercept: float
    r2: float
    x_min: float
    x_max: float
    n: int
    sse: float


@dataclass
class PiecewiseFit:
    """Result of :func:`piecewise_linear_fit`.

    ``breakpoint`` is the largest x of the left segment (None for one line);
    ``intersection`` the x where the two lines cross (None when parallel or
    one line); ``p_value`` the bootstrap p-value of the break; ``bic`` and
    ``bic_one_line`` the information criteria of the two models (reported).
    """

    segments: list
    breakpoint: float | None
    intersection: float | None
    bic: float
    bic_one_line: float
    candidates: list = field(default_factory=list)
    p_value: float = 1.0

    def predict(self, x):
        """Values of the fitted line(s) at ``x``.

        Parameters
        ----------
        x : array_like
            Where to evaluate.

        Returns
        -------
        ndarray
            The left segment up to the breakpoint, the right one beyond it.
        """
        x = np.asarray(x, float)
        if self.breakpoint is None:
            s = self.segments[0]
            return s.slope * x + s.intercept
        a, b = self.segments
        return np.where(x <= self.breakpoint, a.slope * x + a.intercept, b.slope * x + b.intercept)

    def to_dict(self) -> dict:
        """The fit as plain numbers (JSON).

        Returns
        -------
        dict
            ``breakpoint_mpa``, ``intersection_mpa``, ``segments``, ``bic``,
            ``bic_one_line``, ``p_value``.
        """
        return dict(breakpoint_mpa=self.breakpoint, intersection_mpa=self.intersection,
                    segments=[asdict(s) for s in self.segments], bic=self.bic,
                    bic_one_line=self.bic_one_line, p_value=self.p_value)


def line_fit(x, y) -> Segment:
    """Least-squares line through (x, y) with its R².

    Parameters
    ----------
    x, y : sequence of float
        The points.

    Returns
    -------
    Segment
        Slope, intercept, R², the x range, the number of points and the SSE.

    Raises
    ------
    InputError
        With fewer than two distinct x values.

    Examples
    --------
    >>> round(line_fit([0, 1, 2], [1, 3, 5]).slope, 12)
    2.0
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if len(x) < 2 or np.ptp(x) == 0:
        raise InputError("a line needs at least two distinct x values")
    A = np.column_stack([x, np.ones_like(x)])
    (m, c), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - (m * x + c)
    sse = float(res @ res)
    sst = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - sse / sst if sst > 0 else 1.0
    return Segment(float(m), float(c), float(r2), float(x.min()), float(x.max()), len(x), sse)


def _bic(sse, n, k):
    # floor the error so that exact fits do not give -inf
    return n * np.log(max(sse, 1e-300) / n) + k * np.log(n)


def _sse_line(n, sx, sy, sxx, sxy, syy):
    vxx = sxx - sx * sx / n
    vxy = sxy - sx * sy / n
    vyy = syy - sy * sy / n
    return np.maximum(vyy - np.where(vxx > 0, vxy * vxy / np.where(vxx > 0, vxx, 1.0), 0.0), 0.0)


def _best_split_sse(x, Y, splits):
    """Smallest two-line SSE over ``splits`` for each row of ``Y`` (B, n)."""
    n = len(x)
    c = lambda a: np.concatenate([np.zeros(a.shape[:-1] + (1,)), np.cumsum(a, axis=-1)], axis=-1)
    X = np.broadcast_to(x, Y.shape)
    Sx, Sy, Sxx, Sxy, Syy = c(X), c(Y), c(X * X), c(X * Y), c(Y * Y)
    i = np.asarray(splits)
    tot = lambda S: S[..., -1:]
    left = _sse_line(i, Sx[..., i], Sy[..., i], Sxx[..., i], Sxy[..., i], Syy[..., i])
    right = _sse_line(n - i, tot(Sx) - Sx[..., i], tot(Sy) - Sy[..., i], tot(Sxx) - Sxx[..., i],
                      tot(Sxy) - Sxy[..., i], tot(Syy) - Syy[..., i])
    return (left + right).min(axis=-1)


def piecewise_linear_fit(x, y, min_points: int = 3, force_break: bool = False,
                         alpha: float = 0.01, replicates: int = 999, seed: int = 0) -> PiecewiseFit:
    """Fit one line, or two lines split at the best breakpoint.

    The break is kept only when a parametric bootstrap under the one-line
    model gives ``p < alpha`` (an information criterion alone reported false
    breaks for a quarter of noisy straight lines).

    Parameters
    ----------
    x, y : sequences of float
        E.g. stress (MPa) and 1/AI.
    min_points : int
        Fewest points in each segment.
    force_break : bool
        Report the best two-line fit even when it is not significant.
    alpha : float
        Significance level of the break.
    replicates : int
        Bootstrap replicates that give its p-value (stored as ``p_value``).
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    PiecewiseFit
        One segment (no significant break) or two.

    Raises
    ------
    InputError
        When x and y differ in length, are not 1D, or hold non-finite values.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1:
        raise InputError("x and y must be 1D arrays of the same length")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise InputError("x and y must be finite (drop stages without a permeability)")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    n = len(x)
    one = line_fit(x, y)
    bic1 = _bic(one.sse, n, 2)
    best, cands = None, []
    for i in range(min_points, n - min_points + 1):
        if x[i - 1] == x[i]:
            continue                      # the split must separate distinct x values
        left, right = line_fit(x[:i], y[:i]), line_fit(x[i:], y[i:])
        sse = left.sse + right.sse
        cands.append((float(x[i - 1]), sse))
        if best is None or sse < best[0]:
            best = (sse, left, right, float(x[i - 1]))
    if best is None:
        return PiecewiseFit([one], None, None, bic1, bic1, cands, 1.0)
    sse2, left, right, bp = best
    bic2 = _bic(sse2, n, 5)
    splits = [i for i in range(min_points, n - min_points + 1) if x[i - 1] != x[i]]
    if sse2 <= 0:
        p_value = 0.0 if one.sse > 0 else 1.0
    else:
        rng = np.random.default_rng(seed)
        sigma = np.sqrt(one.sse / max(n - 2, 1))
        Y = (one.slope * x + one.intercept) + rng.normal(0.0, sigma, (replicates, n))
        sse1 = _sse_line(n, x.sum(), Y.sum(1), (x * x).sum(), Y @ x, (Y * Y).sum(1))
        t_null = sse1 / np.maximum(_best_split_sse(x, Y, splits), 1e-300)
        p_value = float((1 + np.sum(t_null >= one.sse / sse2)) / (1 + replicates))
    if p_value < alpha or force_break:
        dm = left.slope - right.slope
        inter = (right.intercept - left.intercept) / dm if dm != 0 else None
        return PiecewiseFit([left, right], bp, None if inter is None else float(inter), bic2, bic1,
                            cands, p_value)
    return PiecewiseFit([one], None, None, bic1, bic1, cands, p_value)
