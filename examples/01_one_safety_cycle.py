"""One safety cycle by hand: robot state + human state -> joint accelerations.

Run:  python examples/01_one_safety_cycle.py
"""

from __future__ import annotations

import numpy as np

from hrcsafe.control.barriers import ExponentialBarrier
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.human.scripted import ScriptedReach
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime import JointVelocity, PathTracker, SafetyFilter
from hrcsafe.settings import controller_settings

robot = RobotModel.load("ur5")
skeleton = default_skeleton()
settings = controller_settings("default")
tool_down = np.diag([1.0, -1.0, -1.0])
path = CartesianPath([[0.45, -0.4, 0.3], [0.55, 0.0, 0.35], [0.45, 0.4, 0.3]], tool_down, speed=0.5)

# the filter: one barrier (the exponential one, D_s = 0.10 m) and eq. 17's joint limits
barrier = ExponentialBarrier(robot, skeleton, ds=settings.ds, k0=settings.k0, k1=settings.k1)
safety = SafetyFilter(robot, settings, [barrier])
tracker = PathTracker(path, settings)  # the built-in nominal motion (eq. 21)

q = robot.inverse_kinematics(
    path.reference(0.0).position, tool_down, [0, -1.8, 1.8, -1.57, -1.57, 0]
)
qd = np.zeros(robot.nv)
person = ScriptedReach(target=(0.64, 0.04, 0.46), pelvis=(1.05, 0.05, 0.2), peak_speed=1.2)

t = 1.0  # the cycle's time: the human state must be of this instant (not stale, not ahead)
out = safety.step(t, q, qd, person.state(t), tracker)
print("mode:", out.mode)
print("commanded joint accelerations [rad/s^2]:", np.round(out.qdd, 3))
rows = out.rows[0]
for k, link in enumerate(rows.links):
    print(
        f"  {robot.capsules.names[link]:13s} d = {rows.distance[k]:.3f} m  "
        f"closest human capsule: {skeleton.capsule_names[rows.human_capsule[k]]}"
    )
if out.solution is not None:
    print(
        f"QP solved in {out.solution.solve_us:.1f} us, KKT residual {out.solution.kkt_residual:.1e}"
    )

# the same filter around an external command (a planner's joint velocities)
jog = safety.step(t, q, qd, person.state(t), JointVelocity(np.full(robot.nv, 0.2)))
print("external joint-velocity command ->", jog.mode, np.round(jog.qdd, 3))
