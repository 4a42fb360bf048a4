"""Mean ± sample sd over repeats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clogkit.errors import ParameterError
from clogkit.rheo.repeats import format_summary, summarize


def test_sample_sd_uses_n_minus_one():
    values = [110e3, 120e3, 140e3, 160e3, 170e3]
    summary = summarize(values)
    assert summary.mean == pytest.approx(140e3)
    assert summary.sd == pytest.approx(math.sqrt(sum((v - 140e3) ** 2 for v in values) / 4))
    assert summary.n == 5
    mean, sd, n = summary  # unpacks as the (mean, sd, n) triple
    assert (mean, sd, n) == (summary.mean, summary.sd, 5)


def test_nan_ignored_single_value_and_empty():
    assert summarize([1.0, np.nan, 3.0]).n == 2
    single = summarize([0.27])
    assert single.mean == 0.27 and math.isnan(single.sd) and single.n == 1
    with pytest.raises(ParameterError, match="no finite values"):
        summarize([np.nan])


def test_format_summary():
    assert (
        format_summary(summarize([110e3, 170e3]), scale=1e3, unit="kPa", digits=2)
        == "1.4e+02 ± 42 kPa (n = 2)"
    )
    assert format_summary(summarize([0.27])) == "0.27 (n = 1)"
