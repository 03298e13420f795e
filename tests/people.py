"""Human states shared by the tests (importable from any test, like ``assertions``)."""

from __future__ import annotations

import numpy as np

from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState


def hand_person(p: np.ndarray, v: np.ndarray | None = None, t: float = 0.0) -> HumanState:
    """A person far away but for the right hand, a point at ``p`` [m] moving at ``v`` [m/s]
    (the wrist and the hand at ``p``, the elbow 3 m above), stamped ``t`` [s]."""
    sk = default_skeleton()
    J = sk.n_joints
    v = np.zeros(3) if v is None else np.asarray(v, dtype=float)
    pos = np.array([10.0, 10.0, 10.0]) + np.arange(J)[:, None] * np.array([0.3, 0.0, 0.0])
    for name in ("r_wrist", "r_hand"):
        pos[sk.joint_index(name)] = p
    pos[sk.joint_index("r_elbow")] = p + np.array([0.0, 0.0, 3.0])
    vel = np.zeros((J, 3))
    for name in ("r_elbow", "r_wrist", "r_hand"):
        vel[sk.joint_index(name)] = v
    z = np.zeros((J, 3))
    quat = np.tile([1.0, 0, 0, 0], (J, 1))
    return HumanState(t, True, pos, vel, z, quat, z, z, np.ones(J, bool))
