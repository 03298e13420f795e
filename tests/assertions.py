"""Assertions shared by the tests (importable from any test: pytest puts ``tests/`` on the path
for its ``conftest.py``)."""

from __future__ import annotations

import numpy as np

#: Tolerance of a compiled kernel against its NumPy reference form.
KERNEL_TOL = 1e-9


def assert_close(a: object, b: object, tol: float = KERNEL_TOL) -> None:
    """``a`` and ``b`` have the same shape, NaNs and infinities where the other has them, and
    agree to ``tol`` (relative and absolute) elsewhere."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert x.shape == y.shape, (x.shape, y.shape)
    np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
    np.testing.assert_array_equal(np.isinf(x), np.isinf(y))
    fin = np.isfinite(x)
    np.testing.assert_array_equal(x[np.isinf(x)], y[np.isinf(y)])
    np.testing.assert_allclose(x[fin], y[fin], rtol=tol, atol=tol)
