"""A simulated parallel-jaw gripper on pybullet (Robotiq 2F-85-like: 85 mm stroke, force-limited
fingers) and the grasp trials the benchmark and the label check share: `execute`, from above at the
grasp point and yaw, and `execute_pose`, along a full 6-DoF pose's approach; open to w_open, close
no further than w_close, lift 15 cm, hold 1 s; the grasp holds
when an object is still between the fingers and 8 cm higher than before. Openings (w_open,
w_close, STROKE) are the gap between the fingers' inner faces, as a gripper's stroke and a grasp
rectangle's width are; the finger joints sit at the fingers' centres, half a finger further out."""
import numpy as np
import pybullet as p

HZ = 240
STROKE = 0.085          # Robotiq 2F-85: 85 mm between the pads, fully open
FINGER_FORCE = 40.0     # N per finger
FINGER_HALF = [0.006, 0.011, 0.025]   # half extents (x = opening axis)
FINGER_T = 2 * FINGER_HALF[0]          # finger thickness along the opening axis
PALM_HALF = [0.06, 0.015, 0.012]
FINGER_DROP = 0.04      # finger link origin below the palm centre


def finger_joint(opening):
    """Each finger's joint position (its centre's distance from the palm's axis) for `opening`
    metres between the pads."""
    return (opening + FINGER_T) / 2


class Gripper:
    """A palm moved by a fixed constraint and two prismatic fingers along the palm's x axis."""

    def __init__(self):
        palm_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=PALM_HALF)
        palm_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=PALM_HALF, rgbaColor=[0.3, 0.3, 0.3, 1])
        fc = p.createCollisionShape(p.GEOM_BOX, halfExtents=FINGER_HALF)
        fv = p.createVisualShape(p.GEOM_BOX, halfExtents=FINGER_HALF, rgbaColor=[0.8, 0.8, 0.8, 1])
        self.body = p.createMultiBody(
            baseMass=1.0, baseCollisionShapeIndex=palm_col, baseVisualShapeIndex=palm_vis, basePosition=[0, 0, 1.0],
            linkMasses=[0.05, 0.05], linkCollisionShapeIndices=[fc, fc], linkVisualShapeIndices=[fv, fv],
            linkPositions=[[0, 0, -FINGER_DROP]] * 2, linkOrientations=[[0, 0, 0, 1]] * 2,
            linkInertialFramePositions=[[0, 0, 0]] * 2, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
            linkParentIndices=[0, 0], linkJointTypes=[p.JOINT_PRISMATIC] * 2, linkJointAxis=[[1, 0, 0]] * 2)
        for j in (0, 1):
            p.changeDynamics(self.body, j, lateralFriction=1.5, spinningFriction=0.01, jointLowerLimit=-finger_joint(STROKE), jointUpperLimit=finger_joint(STROKE))
        self.cid = p.createConstraint(self.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], [0, 0, 1.0])
        self.park()

    def tip_offset(self):
        return FINGER_DROP + FINGER_HALF[2]

    def teleport(self, pos, yaw, opening, orn=None):
        """The palm at `pos`, turned `yaw` about the vertical (or to quaternion `orn`), the fingers
        `opening` apart."""
        orn = p.getQuaternionFromEuler([0, 0, yaw]) if orn is None else list(orn)
        p.resetBasePositionAndOrientation(self.body, pos, orn)
        for j, s in ((0, 1), (1, -1)):
            p.resetJointState(self.body, j, s * finger_joint(opening))
        self.hold_fingers(opening)
        p.changeConstraint(self.cid, pos, orn, maxForce=2000)
        self.orn = orn

    def park(self):
        self.teleport([0, 0, 1.5], 0.0, STROKE)

    def hold_fingers(self, opening, force=200.0):
        for j, s in ((0, 1), (1, -1)):
            p.setJointMotorControl2(self.body, j, p.POSITION_CONTROL, targetPosition=s * finger_joint(opening), force=force, maxVelocity=0.2)

    def move(self, start, end, seconds):
        steps = max(1, int(seconds * HZ))
        for i in range(1, steps + 1):
            q = np.asarray(start) + (np.asarray(end) - np.asarray(start)) * i / steps
            p.changeConstraint(self.cid, list(q), self.orn, maxForce=2000)
            p.stepSimulation()

    def contacts(self):
        return {c[2] for c in p.getContactPoints(bodyA=self.body) if c[3] in (0, 1)}


def pad_gap(grip):
    """The gap in metres between the fingers' inner faces now."""
    return p.getJointState(grip.body, 0)[0] - p.getJointState(grip.body, 1)[0] - FINGER_T


def execute(grip, bodies, pose, log=None):
    """Approach, close, lift 15 cm, hold 1 s; returns the lifted object or None. With a `log`
    dict, records in it `closed_on` (the bodies the fingers touch once closed, before the lift),
    `stopped_above_m` (how far above the grasp height the palm stopped on the way down: an opening
    too narrow lands the fingers on the object) and `gap_m` (the gap between the pads once closed:
    at w_close, they reached their target and squeeze nothing)."""
    x, y, z = pose["xyz"]
    yaw, w_open, w_close = pose["yaw"], min(max(pose["w_open"], 0.01), STROKE), pose["w_close"]
    tip = grip.tip_offset()
    # Fingertips a little below the grasp point's surface, never into the table.
    z_tip = max(z - 0.02, 0.006)
    above = [x, y, z_tip + tip + 0.15]
    at = [x, y, z_tip + tip]
    grip.teleport(above, yaw, w_open)
    return _down_close_lift(grip, bodies, above, at, w_open, w_close, lambda palm: palm[2] - at[2], log)


def _down_close_lift(grip, bodies, above, at, w_open, w_close, stopped_above, log):
    """The trial's common part, the palm at `above`, turned and open to `w_open`: down to `at`,
    a force-limited close no further than `w_close`, a lift of 15 cm straight up and a hold of
    1 s; the lifted object or None. `stopped_above(palm)` is how far short of `at` the palm
    stopped, for the `log`."""
    for _ in range(20):
        p.stepSimulation()
    grip.move(above, at, 0.6)
    if log is not None:
        log["stopped_above_m"] = float(stopped_above(np.asarray(p.getBasePositionAndOrientation(grip.body)[0])))
    # Force-limited close, no further than w_close.
    grip.hold_fingers(max(min(w_close, w_open), 0.0), force=FINGER_FORCE)
    for _ in range(int(0.6 * HZ)):
        p.stepSimulation()
    if log is not None:
        log["closed_on"] = sorted(grip.contacts() & set(bodies))
        log["gap_m"] = pad_gap(grip)
    start_z = {b: p.getBasePositionAndOrientation(b)[0][2] for b in bodies}
    grip.move(at, np.asarray(at, np.float64) + [0.0, 0.0, 0.15], 1.0)
    for _ in range(HZ):
        p.stepSimulation()
    held = grip.contacts()
    got = [b for b in bodies if b in held and p.getBasePositionAndOrientation(b)[0][2] > start_z[b] + 0.08]
    grip.hold_fingers(STROKE)
    grip.park()
    return got[0] if got else None


def quaternion_of(rot):
    """The unit quaternion (x, y, z, w) of rotation matrix `rot` (3 x 3, columns the new axes)."""
    m = np.asarray(rot, np.float64)
    t = np.trace(m)
    if t > 0:
        s = 2 * np.sqrt(t + 1)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = s / 4, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    q = np.asarray(q) / np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def pose_axes(pose):
    """A grasp's closing axis and approach in the world: the gripper frame's y and z columns of
    `pose["quaternion_xyzw"]` (a full pose, as ssgd gives it), or, for a point and yaw, the yaw's
    direction on the table and straight down."""
    if "quaternion_xyzw" in pose:
        axes = np.array(p.getMatrixFromQuaternion(pose["quaternion_xyzw"])).reshape(3, 3)
        return axes[:, 1], axes[:, 2]
    return np.array([np.cos(pose["yaw"]), np.sin(pose["yaw"]), 0.0]), np.array([0.0, 0.0, -1.0])


def execute_pose(grip, bodies, pose, log=None):
    """The full 6-DoF trial of a pose as ssgd gives it (`pose["xyz"]`, the fingertip centre, and
    `pose["quaternion_xyzw"]`, the gripper frame: z the approach, y the closing axis): the
    gripper comes in along the approach from 15 cm back, opens to w_open, closes no further than
    w_close, lifts 15 cm straight up and holds 1 s. The fingertips never go under 6 mm above the
    table: a point lower is moved back along the approach. Returns the lifted object or None;
    `log` as for `execute` (`stopped_above_m`: how far short of the grasp the palm stopped along
    the approach)."""
    x, y, z = pose["xyz"]
    closing, approach = pose_axes(pose)
    w_open, w_close = min(max(pose["w_open"], 0.01), STROKE), pose["w_close"]
    tip_at = np.array([x, y, z], np.float64)
    if tip_at[2] < 0.006 and approach[2] < 0:
        tip_at = tip_at - approach * (0.006 - tip_at[2]) / -approach[2]
    # The palm: x the closing axis, z back along the approach (its fingers hang along -z).
    up = -approach
    palm_rot = np.column_stack([closing, np.cross(up, closing), up])
    orn = quaternion_of(palm_rot)
    at = tip_at + up * grip.tip_offset()
    above = at + up * 0.15
    grip.teleport(above.tolist(), 0.0, w_open, orn=orn)
    return _down_close_lift(grip, bodies, above, at, w_open, w_close, lambda palm: np.dot(palm - at, up), log)
