"""Statistics for aggregating over seeds: Student-t confidence intervals, smoothing.

scipy is not a dependency: the t quantile is computed from the regularized incomplete
beta function (continued fraction, Numerical Recipes 3rd ed., sec. 6.4) and bisection.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularized incomplete beta function I_x(a, b), for a, b > 0 and 0 <= x <= 1."""
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"betainc: x={x} must lie in [0, 1]")
    if x in (0.0, 1.0):
        return x
    ln_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(ln_front) * _betacf(a, b, x) / a
    return 1.0 - math.exp(ln_front) * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """CDF of Student's t distribution with ``df`` degrees of freedom."""
    if df <= 0:
        raise ValueError(f"t_cdf: df={df} must be > 0")
    tail = 0.5 * betainc(0.5 * df, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def t_quantile(p: float, df: float) -> float:
    """Quantile (inverse CDF) of Student's t, e.g. ``t_quantile(0.975, n - 1)`` for a 95 % CI."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"t_quantile: p={p} must lie in (0, 1)")
    if df <= 0:
        raise ValueError(f"t_quantile: df={df} must be > 0")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def mean_ci(values: Sequence[float], level: float = 0.95) -> Tuple[float, float, int]:
    """Mean and half-width of the two-sided ``level`` confidence interval of the mean.

    Half-width = t_{(1+level)/2, n-1} * s / sqrt(n), s the sample standard deviation
    (ddof = 1) over the ``n`` finite values. Returns ``(mean, half_width, n)``; the
    half-width is NaN for n < 2 (no interval from one seed), mean NaN for n = 0.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return math.nan, math.nan, 0
    mean = float(v.mean())
    if n < 2:
        return mean, math.nan, n
    half = t_quantile(0.5 * (1.0 + level), n - 1) * float(v.std(ddof=1)) / math.sqrt(n)
    return mean, half, n


def mean_ci_columns(matrix: np.ndarray, level: float = 0.95) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-wise :func:`mean_ci` of ``matrix (n_seeds, L)`` (NaN entries ignored).

    Returns ``(mean (L,), half_width (L,), n (L,))``.
    """
    m = np.asarray(matrix, dtype=float)
    if m.ndim != 2:
        raise ValueError(f"mean_ci_columns: matrix must be 2-D (n_seeds, L), got shape {m.shape}")
    finite = np.isfinite(m)
    n = finite.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.where(finite, m, 0.0).sum(axis=0)
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
        dev2 = np.where(finite, (m - mean) ** 2, 0.0).sum(axis=0)
        sd = np.sqrt(dev2 / np.maximum(n - 1, 1))
    tq = {int(k): t_quantile(0.5 * (1.0 + level), int(k) - 1) for k in np.unique(n) if k >= 2}
    factor = np.array([tq.get(int(k), np.nan) for k in n])
    half = np.where(n >= 2, factor * sd / np.sqrt(np.maximum(n, 1)), np.nan)
    return mean, half, n


def moving_average(y: Sequence[float], window: int) -> np.ndarray:
    """Trailing moving average: ``out[k] = mean(y[max(0, k - window + 1) : k + 1])``.

    The first ``window - 1`` points average over what exists so far (no padding).
    """
    if int(window) < 1:
        raise ValueError(f"moving_average: window={window} must be >= 1 (UAV-episodes)")
    y = np.asarray(y, dtype=float)
    if y.size == 0:
        return y.copy()
    c = np.concatenate([[0.0], np.cumsum(y)])
    k = np.arange(1, y.size + 1)
    start = np.maximum(0, k - int(window))
    return (c[k] - c[start]) / (k - start)
