"""Grounding's logistic, by numpy, is scipy's expit (which grounding no longer imports, for its start)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.special import expit

from services.grounding.relations import _logistic_in_place

pytestmark = pytest.mark.unit


@given(st.lists(st.floats(allow_nan=False), min_size=1, max_size=50))
def test_the_logistic_is_expit(values):
    x = np.array(values, dtype=np.float64)
    ours = x.copy()
    _logistic_in_place(ours)
    np.testing.assert_allclose(ours, expit(x), rtol=1e-12, atol=1e-300)
    assert np.all((ours >= 0) & (ours <= 1))
