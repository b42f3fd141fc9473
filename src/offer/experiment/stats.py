"""Statistics over runs: the mean and its standard error, and how they are written."""

from __future__ import annotations

import numpy as np


def mean_se(x: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean over ``axis`` and its standard error std(ddof=1)/sqrt(n); the s.e. is NaN for n < 2."""
    x = np.asarray(x)
    n = x.shape[axis]
    if n < 2:
        return x.mean(axis=axis), np.full(np.delete(x.shape, axis), np.nan)
    return x.mean(axis=axis), x.std(axis=axis, ddof=1) / np.sqrt(n)


def summary(x: np.ndarray) -> dict[str, float]:
    """Mean, standard error and median over runs of a vector of final values."""
    mean, se = mean_se(x)
    return {"mean": float(mean), "se": float(se), "median": float(np.median(x))}


def fmt(mean: float, se: float) -> str:
    """'mean ± s.e.' with thousands separators; just the mean when the s.e. is NaN."""
    if np.isnan(se):
        return f"{mean:,.4g}"
    return f"{mean:,.4g} ± {se:,.2g}"


def fmt_finite(x: np.ndarray) -> str:
    """'mean ± s.e.' over the finite entries of ``x`` (NaN where never measured); '—' for < 2."""
    x = np.asarray(x)
    x = x[np.isfinite(x)]
    return fmt(*map(float, mean_se(x))) if x.size > 1 else "—"
