"""Compiled (numba) kernel behind :meth:`hrcsafe.sim.robot.SimulatedRobot.advance`.

Between two events of the loop (a perception, controller or bridge tick) the simulated robot
integrates a held command for several ``sim_dt`` steps; at the paper's rates that is 8 steps
between bridge ticks.  One NumPy step costs about 6 us of call overhead for six joints; this
kernel runs all the steps between two events in one call (its NumPy reference form is in
``tests/sim/test_robot.py``).
"""

from __future__ import annotations

from numba import boolean, float64, int64, types, void

from hrcsafe._jit import kernel

_R1 = types.Array(float64, 1, "A", readonly=True)
_F1 = float64[:]
_F2 = float64[:, :]


@kernel(
    void(_F1, _F1, _R1, int64, float64, _R1, _R1, _R1, boolean, float64, _F2, _F2),
)
def integrate_steps(
    q, qd, qdd, n, dt, q_lower, q_upper, qd_limit, braking, deceleration, q_out, qd_out
):
    """``n`` semi-implicit Euler steps of ``dt`` [s] under the acceleration ``qdd`` [rad/s^2]
    (with ``braking``, instead the braking acceleration ``clip(-qd/dt, +-deceleration)``).

    Per step and joint: ``qd = clip(qd + qdd dt, -qd_limit, qd_limit)``, ``q = q + qd dt``;
    a joint beyond ``[q_lower, q_upper]`` is clamped there and stopped.  ``q`` and ``qd`` are
    updated in place and each step's state is written to row ``k`` of ``q_out`` / ``qd_out``.
    """
    nj = q.shape[0]
    for k in range(n):
        for i in range(nj):
            a = qdd[i]
            if braking:
                a = min(max(-qd[i] / dt, -deceleration), deceleration)
            v = qd[i] + a * dt
            lim = qd_limit[i]
            if v < -lim:
                v = -lim
            if v > lim:
                v = lim
            p = q[i] + v * dt
            if p < q_lower[i] or p > q_upper[i]:
                p = min(max(p, q_lower[i]), q_upper[i])
                v = 0.0
            q[i] = p
            qd[i] = v
            q_out[k, i] = p
            qd_out[k, i] = v
