"""The study's summary of a following-preference trajectory ("oep").

The study authors fit a polynomial to p_f over normalised time (every logged
estimate row, repeats included), and integrate it over the later part of the
task. They neither divide by the length of that interval nor drop the idle
repeats; both choices are kept here so that the logged values are reproduced
(study/README.md §8.4, reference_per_task_dev.csv).
"""

from __future__ import annotations

import numpy as np

OEP_DEGREE = 3  # cubic fit (the authors' analysis; README §8.4)
OEP_FROM = 0.2  # lower bound of the integral in normalised time
OEP_TO = 1.0


def oep(t_norm, p_f, degree: int = OEP_DEGREE, lo: float = OEP_FROM, hi: float = OEP_TO) -> float:
    """Integral over [lo, hi] of the least-squares polynomial fit of p_f(t_norm)."""
    t = np.asarray(t_norm, dtype=np.float64)
    y = np.asarray(p_f, dtype=np.float64)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError("t_norm and p_f must be 1-d arrays of the same length")
    if t.size <= degree:
        raise ValueError(f"a degree-{degree} fit needs more than {degree} points, got {t.size}")
    antiderivative = np.polyint(np.polyfit(t, y, degree))
    return float(np.polyval(antiderivative, hi) - np.polyval(antiderivative, lo))
