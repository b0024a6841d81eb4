"""Paired t-test, written out so that the statistic reported for Fig. 5 is easy to check."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class PairedTTest:
    t: float  # mean(d) / (sd(d) / sqrt(n)), d = treated - control; nan if undefined
    p: float  # two-sided, Student t with n - 1 degrees of freedom
    n: int
    mean_diff: float
    sd_diff: float  # sample standard deviation (ddof = 1)


def paired_ttest(treated: Sequence[float], control: Sequence[float]) -> PairedTTest:
    """Two-sided paired t-test of ``treated[i] - control[i]``.

    Identical pairs give t = nan and p = nan (no evidence either way); a constant non-zero
    difference gives t = +-inf and p = 0.
    """
    a, b = np.asarray(treated, dtype=np.float64), np.asarray(control, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired samples must be 1-D and of equal length, got {a.shape} and {b.shape}")
    n = len(a)
    if n < 2:
        raise ValueError(f"a paired t-test needs at least 2 pairs, got {n}")
    d = a - b
    mean, sd = float(d.mean()), float(d.std(ddof=1))
    if sd > 0:
        t = mean / (sd / np.sqrt(n))
        p = float(2 * stats.t.sf(abs(t), df=n - 1))
    elif mean != 0:
        t, p = float(np.copysign(np.inf, mean)), 0.0
    else:
        t, p = float("nan"), float("nan")
    return PairedTTest(t=float(t), p=p, n=n, mean_diff=mean, sd_diff=sd)
