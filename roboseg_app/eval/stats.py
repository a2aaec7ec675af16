"""Small statistics used across the evaluation: per-call timing summaries, mean +- std, resident memory."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

_STATUS = Path("/proc/self/status")


def timing(samples_s) -> dict:
    """n, median, p95, mean and max of durations given in seconds, reported in milliseconds."""
    a = np.asarray([x for x in samples_s if x is not None and math.isfinite(x)], dtype=np.float64) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "mean_ms": float(a.mean()), "max_ms": float(a.max())}


def timing_ms(samples_ms) -> dict:
    """:func:`timing` of durations given in milliseconds."""
    return timing([x / 1e3 for x in samples_ms])


def mean_std(values) -> dict:
    """Mean, sample standard deviation (0 for one value) and count of the finite values."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(float(v))], dtype=np.float64)
    if a.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0, "n": int(a.size)}


def _status_kb(key: str) -> float | None:
    """A value (kB) of /proc/self/status, e.g. VmRSS; None where there is no such file."""
    try:
        for line in _STATUS.read_text().splitlines():
            if line.startswith(key + ":"):
                return float(line.split()[1])
    except OSError:
        return None
    return None
