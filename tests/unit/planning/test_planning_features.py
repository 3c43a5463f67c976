"""Planning's features: the exposure convolution by numpy's FFT gives scipy's ``fftconvolve(mode="same")``."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import fftconvolve

from services.planning.features import _convolve_same

pytestmark = pytest.mark.unit


@settings(max_examples=60, deadline=None)
@given(
    rows=st.integers(1, 40),
    cols=st.integers(1, 40),
    k_rows=st.integers(1, 15),
    k_cols=st.integers(1, 15),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_convolution_is_scipy_s_same_mode(rows, cols, k_rows, k_cols, seed):
    rng = np.random.default_rng(seed)
    image, kernel = rng.random((rows, cols)), rng.random((k_rows, k_cols))
    ours = _convolve_same(image, kernel)
    assert ours.shape == image.shape
    np.testing.assert_allclose(ours, fftconvolve(image, kernel, mode="same"), atol=1e-9)
