"""``check_last_dim``: the typed errors for bad array arguments, on every path (its fast paths
for float64 arrays included)."""

from __future__ import annotations

import numpy as np
import pytest

from cmd_env.errors import StateShapeError
from cmd_env.model.validation import check_last_dim


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("shape", [(4,), (3, 4), (17,)])
def test_non_finite_values_raise_when_finite_is_asked(bad, shape):
    n = shape[-1]
    x = np.zeros(shape)
    x.flat[-1] = bad
    with pytest.raises(StateShapeError, match="p contains NaN or inf"):
        check_last_dim(x, n, "p", finite=True)
    assert check_last_dim(x, n, "p") is x  # (not asked: returned as it is)


def test_finite_float64_vectors_come_back_as_the_same_object_and_others_as_float_arrays():
    x = np.array([0.1, -2.0, 3.0, 1e300])
    assert check_last_dim(x, 4, "p", finite=True) is x
    y = check_last_dim([1, 2, 3, 4], 4, "p", finite=True)
    assert y.dtype == np.float64 and y.tolist() == [1.0, 2.0, 3.0, 4.0]
    with pytest.raises(StateShapeError, match=r"p must have shape \(\.\.\., 4\); got shape \(3,\)"):
        check_last_dim(np.zeros(3), 4, "p", finite=True)
    with pytest.raises(StateShapeError, match="must have shape"):
        check_last_dim(np.float64(1.0), 4, "p", finite=True)
