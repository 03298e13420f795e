r"""Stale body parts: a tracked joint older than the safety functions trust is inflated.

The braking check and the separation rows (``docs/derivations.md`` 2c, 2e) grow every body
part by :math:`v_H` times the reaction time :math:`T_r` (``controller.reaction_time``, 0.1 s):
they rely on the tracked position being at most :math:`T_r` old.  The tracker keeps
extrapolating a joint whose measurements stop (hidden from every camera, a camera lost, its
measurements rejected) until ``tracking.fusion.timeout_s`` (0.2 s): in between, the person may
have moved :math:`v_H` times the excess beyond where the check looks.

:class:`StalePartBound` closes that gap.  A joint whose last accepted position was captured
:math:`a > T_r` ago (:meth:`~hrcsafe.tracking.bank.TrackerBank.position_ages`) is judged from
the instant its data was :math:`T_r` old, :math:`s^* = t - (a - T_r)`: there the estimate
:math:`\hat p(s^*)` was as good as the check assumes, :math:`\lVert p(s^*) - \hat p(s^*)\rVert
\le v_H T_r`, and since then the person moved at most :math:`v_H (a - T_r)`.  So

.. math::

    \lVert p(t) - \hat p(s^*) \rVert \le v_H a, \qquad
    \lVert p(t) - x \rVert \le v_H T_r + e, \quad
    e = v_H (a - T_r) + \lVert x - \hat p(s^*) \rVert

for the position :math:`x` the state gives (the extrapolated and bone-corrected one): the
joint's *inflation* :math:`e` (:func:`~hrcsafe.human.state.inflated_radii`) makes the capsules
at it contain every place the body part can be, and the check's growth does the rest.
:math:`\hat p(s^*)` is the filter's own mean at :math:`s^*`
(:meth:`~hrcsafe.tracking.bank.TrackerBank.positions_at`).  A fresh joint (:math:`a \le T_r`)
gets none.  A hidden joint placed at a stale anchor adds the anchor's inflation
(:mod:`hrcsafe.runtime.hidden_parts`).  ``docs/derivations.md`` section 9b.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class StalePartBound:
    """The inflation of stale joints (module docstring).

    Parameters
    ----------
    human_speed : float
        :math:`v_H` [m/s], the speed bound of every body part (``controller.human_speed``).
    trusted_age_s : float
        :math:`T_r` [s], how old a tracked position may be (``controller.reaction_time``).
    """

    def __init__(self, human_speed: float, trusted_age_s: float) -> None:
        for name, v in (("human_speed", human_speed), ("trusted_age_s", trusted_age_s)):
            ok = isinstance(v, int | float) and not isinstance(v, bool)
            if not (ok and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, not {v!r}")
        self.human_speed = float(human_speed)
        self.trusted_age_s = float(trusted_age_s)

    @classmethod
    def from_controller(cls, settings: ControllerSettings) -> StalePartBound | None:
        """The bound for a controller whose braking check or separation rows rely on
        ``reaction_time`` (``None`` when neither is on: the ``paper`` preset)."""
        if not (settings.braking_check or settings.separation):
            return None
        return cls(settings.human_speed, settings.reaction_time)

    def stale(self, ages: FloatArray, tracked: BoolArray) -> BoolArray:
        """The tracked joints older than :math:`T_r` (``ages`` [s], ``(J,)``)."""
        return np.asarray(tracked & (ages > self.trusted_age_s), dtype=bool)

    def trusted_times(self, t: float, ages: FloatArray, stale: BoolArray) -> FloatArray:
        """:math:`s^* = t - (a - T_r)` [s] of the ``stale`` joints, ``t`` elsewhere."""
        return np.where(stale, t - (ages - self.trusted_age_s), t)

    def inflation(
        self,
        ages: FloatArray,
        stale: BoolArray,
        positions: FloatArray,
        trusted_positions: FloatArray,
    ) -> FloatArray:
        """:math:`e` [m] of every joint (0 where not ``stale``): ``positions`` :math:`x` and
        ``trusted_positions`` :math:`\\hat p(s^*)` ``(J, 3)`` [m]."""
        out = np.zeros(ages.shape[0])
        if stale.any():
            gap = np.linalg.norm(positions[stale] - trusted_positions[stale], axis=1)
            out[stale] = self.human_speed * (ages[stale] - self.trusted_age_s) + gap
        return out
