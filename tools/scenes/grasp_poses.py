"""Executed grasp labels as data: the primitive catalogue the label cache is keyed by, the rotation
helpers, and the functions that take a model's cached labels (tools/scenes/grasp_labels.py writes
them) into a scene: world_grasps() through an object's pose, project_grasp() into the image,
GraspFilter / collision_filter() against the other bodies. Depends on the simulated gripper's
geometry only, so that the scene generator can use it (grasp_labels itself imports the generator)."""
import json
import math

import numpy as np
import pybullet as p

from tools.scenes.sim_gripper import FINGER_DROP, FINGER_HALF, PALM_HALF, STROKE, finger_joint

JAW = 2 * FINGER_HALF[1]
TIP = FINGER_DROP + FINGER_HALF[2]
# Primitive catalogue (half extents / radii / lengths in metres), covering both styles' ranges.
BOX_HALVES = (0.015, 0.03, 0.05, 0.07, 0.09)
CYL_R = (0.015, 0.025, 0.035, 0.05)
CYL_L = (0.04, 0.08, 0.14, 0.22)
SPHERE_R = (0.015, 0.025, 0.035, 0.05)


def primitive_catalogue():
    out = []
    for i, a in enumerate(BOX_HALVES):
        for j, b in enumerate(BOX_HALVES[:i + 1]):
            for c in BOX_HALVES[:j + 1]:
                h = (a, b, c)
                out.append({"key": "box-" + "x".join(f"{round(2000 * v)}" for v in h), "kind": "box", "dims": list(h)})
    for r in CYL_R:
        for length in CYL_L:
            out.append({"key": f"cyl-d{round(2000 * r)}-l{round(1000 * length)}", "kind": "cylinder", "dims": [r, length]})
    for r in SPHERE_R:
        out.append({"key": f"sphere-d{round(2000 * r)}", "kind": "sphere", "dims": [r]})
    return out


def primitive_model(shape, dims):
    """A scene primitive (shape 'box' with half extents, 'cylinder' with (radius, length), 'sphere'
    with (radius,)) -> (catalogue key, body_rot 3x3: the catalogue body frame in the scene body's
    frame, per-axis scale of the scene body over the catalogue's, in the catalogue body frame).
    Pass body_rot and scale to world_grasps."""
    def snap(v, grid):
        return min(grid, key=lambda g: abs(g - v))
    if shape == "box":
        h = np.asarray(dims, float)
        order = np.argsort(-h, kind="stable")
        rot = np.eye(3)[:, order]
        if np.linalg.det(rot) < 0:
            rot[:, 2] *= -1
        snapped = [snap(v, BOX_HALVES) for v in h[order]]
        key = "box-" + "x".join(f"{round(2000 * v)}" for v in snapped)
        return key, rot, h[order] / np.asarray(snapped)
    if shape == "cylinder":
        r, length = snap(dims[0], CYL_R), snap(dims[1], CYL_L)
        return f"cyl-d{round(2000 * r)}-l{round(1000 * length)}", np.eye(3), np.array([dims[0] / r, dims[0] / r, dims[1] / length])
    r = snap(dims[0], SPHERE_R)
    return f"sphere-d{round(2000 * r)}", np.eye(3), np.full(3, dims[0] / r)


# ---------------------------------------------------------------- rotations

def mat(q):
    return np.asarray(p.getMatrixFromQuaternion(q), float).reshape(3, 3)


def quat(m):
    """Quaternion (x, y, z, w) of a rotation matrix."""
    m = np.asarray(m, float)
    t = np.trace(m)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k]) * 2
        q = [0.0] * 4
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q = np.asarray(q)
    return list(q / np.linalg.norm(q))


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def sym_group(sym):
    """Body-frame rotations that map the shape onto itself (sampled every 10 degrees for a
    cylinder's axis)."""
    flip_x = np.diag([1.0, -1.0, -1.0])
    if sym == "box":
        return [np.eye(3), flip_x, np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    if sym == "cylinder":
        return [rot_z(math.radians(10 * k)) @ f for k in range(36) for f in (np.eye(3), flip_x)]
    return [np.eye(3)]


def angle(a, b):
    return math.degrees(math.acos(float(np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1))))


def up_distance(u, v, group):
    """Angle in degrees between body-frame up vectors u and v modulo the symmetry group, and the
    group element that attains it."""
    best = min(((angle(g.T @ u, v), i) for i, g in enumerate(group)), key=lambda t: t[0])
    return best[0], group[best[1]]


def wrap_half(a):
    return (a + math.pi / 2) % math.pi - math.pi / 2


# ---------------------------------------------------------------- placing the labels in a scene

def load_labels(path):
    with open(path) as f:
        return json.load(f)


def world_grasps(labels, pos, orn, scale=1.0, body_rot=None):
    """World-frame grasps of a scene object at base position `pos`, quaternion `orn`, from its
    model's labels: the stable pose nearest in orientation (body-frame up direction, modulo the
    model's symmetry), its grasps turned by the object's yaw about that pose and moved to `pos`.
    `scale` (scalar, or per axis of the model's body frame) scales offsets and object extents
    (random_urdfs' globalScaling; primitive_model's scale); `body_rot` (3x3) is the model's body
    frame in the scene body's (primitive_model). Returns (grasps, pose index, tilt in degrees:
    how far the object is from that stable pose; large = resting on something else): grasps
    are execute() pose dicts {xyz, yaw, w_open, w_close, jaw, extent}, wider than the stroke
    dropped."""
    r = mat(orn)
    if body_rot is not None:
        r = r @ np.asarray(body_rot, float)
    if not labels["poses"]:
        return [], None, None
    group = sym_group(labels["symmetry"])
    u = r[2, :]
    if labels["symmetry"] == "sphere":
        idx, tilt, g = 0, 0.0, r.T @ mat(labels["poses"][0]["quat"])
    else:
        cands = [(up_distance(u, np.asarray(ps["up"]), group), i) for i, ps in enumerate(labels["poses"])]
        (tilt, g), idx = min(cands, key=lambda t: t[0][0])
    pose = labels["poses"][idx]
    rs = mat(pose["quat"])
    dmat = r @ g @ rs.T
    psi = math.atan2(dmat[1, 0] - dmat[0, 1], dmat[0, 0] + dmat[1, 1])
    s = np.broadcast_to(np.asarray(scale, float), (3,))
    m = rs @ np.diag(s) @ rs.T
    rz = rot_z(psi)
    out = []
    for x, y, z, yaw, width, jaw, extent, *_ in pose["grasps"]:
        o = rz @ (m @ np.array([x, y, z]))
        dv = m @ np.array([math.cos(yaw), math.sin(yaw), 0.0])
        k = float(np.hypot(dv[0], dv[1]))
        w = width + (k - 1.0) * extent
        if w > STROKE:
            continue
        out.append({"xyz": [float(pos[0] + o[0]), float(pos[1] + o[1]), float(pos[2] + o[2])],
                    "yaw": wrap_half(math.atan2(dv[1], dv[0]) + psi), "w_open": float(w), "w_close": 0.0, "jaw": float(jaw),
                    "extent": float(extent * k)})
    return out, idx, float(tilt)


def project_grasp(g, view, fx, fy, cx, cy):
    """A world grasp as an image rectangle (centre x, y px, angle rad with the opening axis along
    (cos a, -sin a) in the image, length = opening px, width = jaw px; the inverse of
    gen_scenes.world_grasp) for a pybullet view matrix and pinhole intrinsics fx, fy, cx, cy;
    None behind the camera."""
    v = np.asarray(view, float).reshape(4, 4).T

    def pix(pt):
        c = v @ np.array([pt[0], pt[1], pt[2], 1.0])
        return cx + fx * c[0] / -c[2], cy - fy * c[1] / -c[2], -c[2]
    u0, v0, z = pix(g["xyz"])
    if z <= 0:
        return None
    tip = np.asarray(g["xyz"]) + 0.01 * np.array([math.cos(g["yaw"]), math.sin(g["yaw"]), 0.0])
    u1, v1, _ = pix(tip)
    ang = wrap_half(math.atan2(-(v1 - v0), u1 - u0))
    return float(u0), float(v0), float(ang), float(g["w_open"] * fx / z), float(g.get("jaw", JAW) * fx / z)


class GraspFilter:
    """Collision check of top-down grasps against other bodies, no physics: three static probe
    bodies (palm, two fingers of sim_gripper's size) are placed as execute() would hold them at
    the grasp (fingers open at w_open, fingertips at max(z - 2 cm, 6 mm)) and, with `approach`
    offsets in metres, above it; a grasp is dropped when getClosestPoints finds any obstacle
    closer than `clearance`. Park-and-remove: close() removes the probes (do not step the
    simulation, or save a state, while they exist)."""

    def __init__(self):
        palm = p.createCollisionShape(p.GEOM_BOX, halfExtents=PALM_HALF)
        finger = p.createCollisionShape(p.GEOM_BOX, halfExtents=FINGER_HALF)
        self.probes = [p.createMultiBody(0, s, -1, [0, 0, 50 + i]) for i, s in enumerate((palm, finger, finger))]

    def clear(self, g, obstacles, clearance=0.002, approach=()):
        x, y, z = g["xyz"]
        orn = p.getQuaternionFromEuler([0, 0, g["yaw"]])
        r = mat(orn)
        palm_z = max(z - 0.02, 0.006) + TIP
        half = finger_joint(min(max(g["w_open"], 0.01), STROKE))
        for dz in (0.0,) + tuple(approach):
            c = np.array([x, y, palm_z + dz])
            places = (c, c + r @ [half, 0, -FINGER_DROP], c + r @ [-half, 0, -FINGER_DROP])
            for b, q in zip(self.probes, places):
                p.resetBasePositionAndOrientation(b, list(q), orn)
            for b in self.probes:
                for o in obstacles:
                    if p.getClosestPoints(b, o, clearance):
                        return False
        return True

    def filter(self, grasps, obstacles, clearance=0.002, approach=()):
        return [g for g in grasps if self.clear(g, obstacles, clearance, approach)]

    def close(self):
        for b in self.probes:
            p.removeBody(b)
        self.probes = []


def collision_filter(grasps, obstacles, clearance=0.002, approach=()):
    """The grasps whose palm and open fingers clear `obstacles` (other objects, table, tray)."""
    f = GraspFilter()
    try:
        return f.filter(grasps, obstacles, clearance, approach)
    finally:
        f.close()
