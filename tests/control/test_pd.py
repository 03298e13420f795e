"""The PD law's rotation error (eq. 21): the compiled log3 against Pinocchio's."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hrcsafe.control._kernels import log3_kernel


def test_log3_matches_pinocchio() -> None:
    rng = np.random.default_rng(5)
    out = np.empty(3)
    axes = rng.normal(size=(60, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = [0.0, 1e-9, 1e-6, 1e-4, 0.3, 1.5, 3.0, np.pi - 1e-4, np.pi - 1e-8, np.pi]
    for axis in axes:
        for ang in angles:
            R = pin.exp3(axis * ang)
            log3_kernel(R, out)
            np.testing.assert_allclose(out, pin.log3(R), atol=1e-9)
