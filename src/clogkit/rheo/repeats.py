"""Repeat measurements summarised as the paper reports them: mean ± sample sd over files.

The paper quotes E = 140 ± 30 kPa (five spheres), ν = 0.27 ± 0.03 (four cubes) and
μ = 0.006 ± 0.004, each "± the standard deviation of the measurements": the spread of the
repeats (sample sd, n − 1 in the denominator), not the error of the mean and not the fit
errors of single files.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from clogkit.errors import ParameterError


class Summary(NamedTuple):
    """Mean, sample standard deviation and count of repeat values."""

    mean: float
    sd: float
    n: int

    def to_dict(self) -> dict:
        """``{"mean", "sd", "n"}``."""
        return {"mean": self.mean, "sd": self.sd, "n": self.n}


def summarize(values: Iterable[float]) -> Summary:
    """Mean ± sample standard deviation over repeats.

    Parameters
    ----------
    values : iterable of float
        One value per repeat (file). NaN values are ignored.

    Returns
    -------
    Summary
        ``(mean, sd, n)``: ``sd`` uses n − 1 and is NaN for a single value.

    Raises
    ------
    ParameterError
        If there is no finite value.

    Examples
    --------
    >>> summarize([1.0, 2.0, 3.0])
    Summary(mean=2.0, sd=1.0, n=3)
    """
    array = np.asarray(list(values), dtype=float)
    array = array[np.isfinite(array)]
    if array.size == 0:
        raise ParameterError("nothing to summarise: no finite values")
    sd = float(np.std(array, ddof=1)) if array.size > 1 else math.nan
    return Summary(float(np.mean(array)), sd, int(array.size))


def format_summary(
    summary: Summary, *, scale: float = 1.0, unit: str = "", digits: int = 3
) -> str:
    """``"140 ± 30 kPa (n = 5)"``-style text; ``scale`` divides the values first."""
    mean = summary.mean / scale
    suffix = f" {unit}" if unit else ""
    if not math.isfinite(summary.sd):
        return f"{mean:.{digits}g}{suffix} (n = {summary.n})"
    return f"{mean:.{digits}g} ± {summary.sd / scale:.{digits}g}{suffix} (n = {summary.n})"
