"""The world of `gen_scenes.py --style real`: a room (textured floor, sometimes walls), a finite
table on four legs, furniture and clutter on the floor around it (chairs, a second table,
cardboard boxes, cables; never labelled), a pile or an arrangement of objects on the table top,
and a person's or robot's camera looking at it (see `sample_camera`). `build_scene` makes it all
and returns the bodies resting on the table top with the camera; `render` draws it with pybullet's
EGL renderer (OpenGL: shadow map, specular highlights)."""
import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from tools.scenes import real_meshes
from tools.scenes.real_textures import tint

NEAR, FAR = 0.05, 40.0


@dataclass(frozen=True)
class Sensor:
    """The colour camera's mode: image size and the range its focal length fx = fy is drawn
    from (pixels). The default is a RealSense D4xx at 640 x 480; `at` gives the same sensor at
    another size of the same height-to-focal ratio (1280 x 720: fx 900-945) unless told a focal
    range (a wide-angle camera such as a Kinect at 1280 x 720 has fx near 600)."""
    width: int = 640
    height: int = 480
    focal: tuple = (600.0, 630.0)

    @staticmethod
    def at(width, height, focal=None):
        if focal is None:
            focal = tuple(f * height / 480 for f in Sensor.focal)
        return Sensor(width, height, tuple(focal))


@dataclass
class Table:
    hx: float
    hy: float
    top: float          # height of the top surface


@dataclass
class Camera:
    view: list
    fx: float
    fy: float
    cx: float
    cy: float
    azimuth: float      # direction from the look-at point towards the camera, radians
    eye: np.ndarray
    width: int = Sensor.width
    height: int = Sensor.height

    def intrinsics(self):
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width, "height": self.height}

    def projection(self):
        """OpenGL projection of the pinhole (fx, fy, cx, cy), cx and cy in pixel-centre units."""
        u0, v0, W, H = self.cx + 0.5, self.cy + 0.5, self.width, self.height
        m = np.array([[2 * self.fx / W, 0, 1 - 2 * u0 / W, 0], [0, 2 * self.fy / H, 2 * v0 / H - 1, 0],
                      [0, 0, -(FAR + NEAR) / (FAR - NEAR), -2 * FAR * NEAR / (FAR - NEAR)], [0, 0, -1, 0]])
        return m.T.reshape(-1).tolist()


class Builder:
    """Static textured shapes: `box` and `cylinder` create bodies (with a collision box where
    asked) with a look: (texture file or None, tint, specular)."""

    def __init__(self, textures, meshes):
        self.textures = textures
        self.meshes = meshes

    def _body(self, mesh, pos, orn, look, collision=-1):
        tex, rgba, spec = look
        vis = p.createVisualShape(p.GEOM_MESH, fileName=self.meshes.write(*mesh, texture=tex),
                                  rgbaColor=list(rgba) + [1], specularColor=[spec] * 3)
        return p.createMultiBody(0, collision, vis, pos, orn)

    def box(self, half, pos, look, yaw=0.0, tile=0.5, offset=(0, 0), collide=False):
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half)) if collide else -1
        return self._body(real_meshes.box(half, tile, offset), pos, p.getQuaternionFromEuler([0, 0, yaw]), look, col)

    def cylinder(self, radius, length, pos, look, orn=(0, 0, 0, 1)):
        return self._body(real_meshes.cylinder(radius, length), pos, orn, look)

    def look(self, kind, rng, plain=0.2, spec=(0.05, 0.4)):
        """A tinted photograph of `kind`, or with probability `plain` a flat colour (any for
        furniture, a muted one for floors and walls)."""
        s = float(rng.uniform(*spec))
        if rng.random() < plain:
            if kind == "furniture":
                return None, rng.uniform(0.1, 0.9, 3), s
            return None, np.clip(rng.uniform(0.15, 0.85) * (1 + rng.normal(0, 0.12, 3)), 0, 1), s
        return self.textures.photo(kind, rng), tint(rng, 0.75), s


def floor(rng, build):
    """A 30 m floor with its top at z = 0: carpet, tiles, planks or concrete."""
    if rng.random() < 0.35:
        look, tile = (build.textures.procedural("carpet", rng), tint(rng, 0.8), 0.02), rng.uniform(0.25, 0.6)
    else:
        look, tile = build.look("floor", rng, plain=0.05, spec=(0.05, 0.5)), rng.uniform(0.6, 2.0)
    build.box([15, 15, 0.01], [0, 0, -0.01], look, tile=tile, offset=rng.uniform(0, 1, 2), collide=True)


def walls(rng, build, cam, table):
    """Zero to two walls on the far side of the table from the camera (a back wall and a side
    wall), never closer than 30 cm behind the camera's position."""
    look = build.look("wall", rng, plain=0.25, spec=(0.0, 0.1))
    for k in range(int(rng.choice(3, p=[0.45, 0.35, 0.2]))):
        a = cam.azimuth + math.pi + (k * 0.5 * math.pi if k else rng.uniform(-0.4, 0.4)) * rng.choice([-1, 1])
        d = max(table.hx, table.hy) + rng.uniform(0.4, 2.0)
        d = max(d, cam.eye[0] * math.cos(a) + cam.eye[1] * math.sin(a) + 0.3)
        build.box([0.05, 4.0, 1.4], [d * math.cos(a), d * math.sin(a), 1.4], look, yaw=a, tile=rng.uniform(0.8, 2.0))


def table_top_look(rng, build):
    """Mostly wood-grain photographs; sometimes a speckled laminate or a flat colour."""
    r = rng.random()
    spec = float(rng.uniform(0.05, 0.7))
    if r < 0.8:
        return build.textures.photo("table", rng), tint(rng, 0.7), spec
    if r < 0.92:
        return build.textures.procedural("speckle", rng), tint(rng, 0.8), spec
    return None, rng.uniform(0.15, 0.95, 3), spec


def placer(centre, yaw):
    """World position of a point (x, y, z) of a piece of furniture at `centre`, turned by `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    return lambda x, y, z: [centre[0] + c * x - s * y, centre[1] + s * x + c * y, z]


def table_body(rng, build, hx, hy, height, centre=(0.0, 0.0), yaw=0.0, collide=True):
    """A table: top (2-5 cm thick), optional apron, four box or round legs."""
    at = placer(centre, yaw)
    thick = rng.uniform(0.02, 0.05)
    top = table_top_look(rng, build)
    build.box([hx, hy, thick / 2], at(0, 0, height - thick / 2), top, yaw, tile=rng.uniform(0.6, 1.6),
              offset=rng.uniform(0, 1, 2), collide=collide)
    legs = top if rng.random() < 0.5 else build.look("furniture", rng, plain=0.5)
    inset, r = rng.uniform(0.03, 0.12), rng.uniform(0.015, 0.04)
    leg_h = height - thick
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (hx - inset), sy * (hy - inset)
            if rng.random() < 0.5:
                build.box([r, r, leg_h / 2], at(x, y, leg_h / 2), legs, yaw, tile=0.5)
            else:
                build.cylinder(r, leg_h, at(x, y, leg_h / 2), legs)
    if rng.random() < 0.5:
        apron = rng.uniform(0.04, 0.12)
        for sx, sy, ax, ay in ((1, 0, 0.01, hy - inset), (-1, 0, 0.01, hy - inset), (0, 1, hx - inset, 0.01), (0, -1, hx - inset, 0.01)):
            build.box([ax, ay, apron / 2], at(sx * (hx - inset), sy * (hy - inset), height - thick - apron / 2), legs, yaw, tile=0.5)
    return Table(hx, hy, height)


def chair(rng, build, pos, yaw):
    """A four-legged chair or an office chair (column and five-star base) facing `yaw`."""
    look = build.look("furniture", rng, plain=0.4)
    seat_h, half = rng.uniform(0.42, 0.5), rng.uniform(0.19, 0.25)
    at = placer(pos, yaw)
    build.box([half, half, 0.025], at(0, 0, seat_h), look, yaw)
    build.box([0.015, half, rng.uniform(0.15, 0.25)], at(-half, 0, seat_h + 0.25), look, yaw)
    if rng.random() < 0.5:
        for sx in (-1, 1):
            for sy in (-1, 1):
                build.cylinder(0.013, seat_h, at(sx * (half - 0.02), sy * (half - 0.02), seat_h / 2), look)
        return
    build.cylinder(0.025, seat_h, at(0, 0, seat_h / 2), look)
    for k in range(5):
        a = yaw + 2 * math.pi * k / 5
        build.box([0.16, 0.015, 0.015], [pos[0] + 0.16 * math.cos(a), pos[1] + 0.16 * math.sin(a), 0.05], look, a)


def cable(rng, build, start):
    """A cable lying on the floor: a random walk of thin cylinders."""
    look = (None, [float(rng.choice([0.05, 0.2, 0.9]))] * 3, 0.3)
    r, x, y, a = rng.uniform(0.003, 0.006), start[0], start[1], rng.uniform(0, 2 * math.pi)
    for _ in range(int(rng.integers(4, 12))):
        length = rng.uniform(0.1, 0.3)
        a += rng.normal(0, 0.5)
        orn = p.getQuaternionFromEuler([0, math.pi / 2, a])
        build.cylinder(r, length, [x + 0.5 * length * math.cos(a), y + 0.5 * length * math.sin(a), r], look, orn)
        x, y = x + length * math.cos(a), y + length * math.sin(a)


def floor_box(rng, build, pos, yaw):
    """A cardboard or printed box standing on the floor."""
    half = rng.uniform([0.1, 0.1, 0.05], [0.3, 0.25, 0.2])
    if rng.random() < 0.6:
        look = (None, rng.uniform([0.45, 0.3, 0.15], [0.7, 0.55, 0.35]), 0.05)
    else:
        look = (build.textures.procedural("packaging", rng), [1, 1, 1], 0.2)
    build.box(half, [pos[0], pos[1], half[2]], look, yaw, tile=2 * half.max())


def around(rng, table, cam_azimuth, gap):
    """A floor point `gap` metres beyond the table's edge, away from the camera's side."""
    a = cam_azimuth + rng.uniform(0.3 * math.pi, 1.7 * math.pi)
    reach = min(table.hx / max(abs(math.cos(a)), 1e-6), table.hy / max(abs(math.sin(a)), 1e-6))
    d = reach + gap
    return [d * math.cos(a), d * math.sin(a)], a


def furniture(rng, build, table, cam_azimuth):
    """Chairs by the table, maybe a second table, boxes and cables on the floor."""
    for _ in range(int(rng.integers(0, 4))):
        pos, a = around(rng, table, cam_azimuth, rng.uniform(0.2, 0.6))
        chair(rng, build, pos, a + math.pi + rng.normal(0, 0.4))
    if rng.random() < 0.3:
        pos, a = around(rng, table, cam_azimuth, rng.uniform(1.2, 2.2))
        table_body(rng, build, rng.uniform(0.3, 0.8), rng.uniform(0.25, 0.5), rng.uniform(0.45, 0.8), pos, a, collide=False)
    for _ in range(int(rng.integers(0, 4))):
        pos, a = around(rng, table, cam_azimuth, rng.uniform(0.3, 2.0))
        floor_box(rng, build, pos, a)
    for _ in range(int(rng.integers(0, 4))):
        pos, _ = around(rng, table, cam_azimuth, rng.uniform(0.0, 1.0))
        cable(rng, build, pos)


def sample_camera(rng, target, sensor=Sensor()):
    """Elevation 30-90 degrees above the table plane (three in four between 35 and 70), 0.4-1.5 m
    from a point near the pile, roll up to 10 degrees; fx = fy in the sensor's focal range
    (600-630 px at 640 x 480) and the principal point within a few pixels of the centre. The azimuth is any, or (six in ten) within 45
    degrees of looking from the table's centre out through the pile, so that the table's edge
    and the floor beyond are in view, as when someone stands at a table."""
    el = math.radians(rng.uniform(35, 70) if rng.random() < 0.75 else rng.uniform(30, 90))
    outward = math.atan2(-target[1], -target[0]) if np.hypot(target[0], target[1]) > 0.05 else rng.uniform(0, 2 * math.pi)
    az = outward + rng.uniform(-math.pi / 4, math.pi / 4) if rng.random() < 0.6 else rng.uniform(0, 2 * math.pi)
    dist, roll = rng.uniform(0.4, 1.5), math.radians(rng.uniform(-10, 10))
    look = np.asarray(target) + np.append(rng.normal(0, 0.03, 2), 0)
    back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    up = up * math.cos(roll) + np.cross(-back, up) * math.sin(roll)
    eye = look + dist * back
    view = p.computeViewMatrix(list(eye), list(look), list(up))
    f = rng.uniform(*sensor.focal)
    W, H = sensor.width, sensor.height
    return Camera(view, f, f, (W - 1) / 2 + rng.uniform(-8, 8), (H - 1) / 2 + rng.uniform(-6, 6), az, eye, W, H)


def settle(steps):
    for _ in range(steps):
        p.stepSimulation()


def settle_still(bodies, speed=0.02, max_steps=480):
    """Steps on (60 at a time, at most `max_steps`) until no body moves faster than `speed` m/s."""
    for _ in range(max_steps // 60):
        if all(np.linalg.norm(p.getBaseVelocity(b)[0]) < speed for b in bodies):
            return
        settle(60)


def place_resting(body, x, y, top):
    """Moves a body so that its lowest point is 3 mm above the table top at (x, y)."""
    pos, orn = p.getBasePositionAndOrientation(body)
    lo, hi = p.getAABB(body)
    centre = (np.asarray(lo) + np.asarray(hi)) / 2
    p.resetBasePositionAndOrientation(body, [pos[0] + x - centre[0], pos[1] + y - centre[1], pos[2] - lo[2] + top + 0.003], orn)


@dataclass
class Variety:
    """Arrangements the plain generator seldom makes (all off by default, so that earlier seeds
    give the same scenes): `touch_prob`, the share of arrangements whose objects are pushed
    against a neighbour, with a small object laid in an open container (a bowl, a mug) where
    one is drawn; `thin_prob`, the share of objects that are thin (pens, markers, books);
    `stack_prob`, the share of objects of an arrangement set down on top of one already there
    (a box on a book, a bowl on a box, stacks two and three high) rather than on the table."""
    touch_prob: float = 0.0
    thin_prob: float = 0.0
    stack_prob: float = 0.0


def stack_on(rng, body, under):
    """Sets `body` down on top of `under`, its centre within a third of `under`'s top from the
    middle (it may still slide off as the scene settles: then it rests beside it)."""
    lo, hi = p.getAABB(under)
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    dx, dy = (hi[0] - lo[0]) / 3, (hi[1] - lo[1]) / 3
    place_resting(body, cx + rng.uniform(-dx, dx) / 2, cy + rng.uniform(-dy, dy) / 2, hi[2])


def slide_into_contact(body, other, gap=0.002, step=0.004, max_steps=60):
    """Moves `body` horizontally towards `other` until they are within `gap` metres (or would
    overlap: then it stays at its last clear spot)."""
    for _ in range(max_steps):
        near = p.getClosestPoints(body, other, 0.5)
        if not near:
            return
        d = min(c[8] for c in near)
        if d <= gap:
            return
        pos, orn = p.getBasePositionAndOrientation(body)
        v = np.array(p.getBasePositionAndOrientation(other)[0][:2]) - np.array(pos[:2])
        if np.linalg.norm(v) < 1e-6:
            return
        move = v / np.linalg.norm(v) * min(step, d - gap / 2)
        p.resetBasePositionAndOrientation(body, [pos[0] + move[0], pos[1] + move[1], pos[2]], orn)


def nest(rng, objects, table, xy):
    """An open container set down at `xy` with a small object dropped into it; the bodies (the
    container alone when the object does not stay in it), or [] when there is no container."""
    container = objects.load_container(rng, [xy[0], xy[1], table.top + 0.3], p.getQuaternionFromEuler([0, 0, rng.uniform(0, 2 * math.pi)]))
    if container is None:
        return []
    place_resting(container, xy[0], xy[1], table.top)
    settle(120)
    lo, hi = p.getAABB(container)
    inner = 0.5 * min(hi[0] - lo[0], hi[1] - lo[1])
    for _ in range(10):
        body = objects.load(rng, [xy[0], xy[1], hi[2] + 0.08], p.getQuaternionFromEuler(list(rng.uniform(0, 2 * math.pi, 3))))
        blo, bhi = p.getAABB(body)
        if max(bhi[0] - blo[0], bhi[1] - blo[1]) < 1.2 * inner:
            break
        p.removeBody(body)
    else:
        return [container]
    settle(240)
    return [container, body]


def arrangement(rng, objects, table, centre, half, n, variety=Variety()):
    """A person's arrangement: objects set down upright (or lying) at separate spots (with
    `variety`, sometimes pushed together or one in a container)."""
    bodies, spots = [], []
    sep = rng.uniform(0.07, 0.13)
    touching = variety.touch_prob and rng.random() < variety.touch_prob
    if touching and rng.random() < 0.5:
        xy = centre + rng.uniform(-half, half)
        nested = nest(rng, objects, table, xy)
        bodies.extend(nested)
        spots.extend([xy] * len(nested))
    for _ in range(50 * n):
        if len(bodies) >= n:
            break
        xy = centre + rng.uniform(-half, half)
        if any(np.hypot(*(xy - s)) < sep for s in spots):
            continue
        upright = rng.random() < 0.75
        orn = p.getQuaternionFromEuler([0, 0, rng.uniform(0, 2 * math.pi)] if upright else list(rng.uniform(0, 2 * math.pi, 3)))
        body = objects.load(rng, [xy[0], xy[1], table.top + 0.3], orn, variety.thin_prob)
        if variety.stack_prob and bodies and rng.random() < variety.stack_prob:
            # On a body already there (a stack grows on its top), settled before the next one.
            stack_on(rng, body, bodies[int(rng.integers(len(bodies)))])
            settle(60)
            bodies.append(body)
            continue
        place_resting(body, xy[0], xy[1], table.top)
        if touching and bodies:
            slide_into_contact(body, bodies[int(np.argmin([np.hypot(*(xy - s)) for s in spots]))])
        bodies.append(body)
        spots.append(xy)
    settle(240)
    return bodies


def heap(rng, objects, table, centre, half, n, variety=Variety()):
    """A cluttered pile: objects dropped one by one in random poses from up to 30 cm."""
    bodies = []
    for _ in range(n):
        xy = centre + rng.uniform(-half, half)
        orn = p.getQuaternionFromEuler(list(rng.uniform(0, 2 * math.pi, 3)))
        bodies.append(objects.load(rng, [xy[0], xy[1], table.top + rng.uniform(0.08, 0.3)], orn, variety.thin_prob))
        settle(60)
    settle(240)
    return bodies


def on_table(body, table):
    """Whether a body rests on the table top (not fallen off, not below the top)."""
    lo, hi = p.getAABB(body)
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    return abs(cx) < table.hx and abs(cy) < table.hy and lo[2] > table.top - 0.02


def pile(rng, objects, table, variety=Variety()):
    """1-15 objects on the table top, half the time a sparse arrangement, else a heap; those that
    fell off are removed. Returns the bodies left and the pile's centre."""
    sparse = rng.random() < 0.5
    half = np.minimum(rng.uniform(0.12, 0.4, 2) if sparse else rng.uniform(0.06, 0.2, 2), [table.hx - 0.05, table.hy - 0.05])
    centre = rng.uniform(-1, 1, 2) * ([table.hx, table.hy] - half - 0.03)
    n = int(rng.integers(1, 11) if sparse else rng.integers(3, 16))
    bodies = (arrangement if sparse else heap)(rng, objects, table, centre, half, n, variety)
    settle_still(bodies)
    kept = []
    for body in bodies:
        if on_table(body, table):
            kept.append(body)
        else:
            p.removeBody(body)
    return kept, centre


def clear():
    """Removes every body: unlike resetSimulation, this keeps pybullet's mesh and texture caches
    (and the EGL renderer's shadow map) across scenes."""
    for i in reversed(range(p.getNumBodies())):
        p.removeBody(p.getBodyUniqueId(i))


def build_scene(rng, textures, objects, meshes, variety=Variety(), sensor=Sensor()):
    """A new world seen by `sensor`: returns (table-top bodies, Camera, light direction)."""
    clear()
    meshes.clear()
    build = Builder(textures, meshes)
    floor(rng, build)
    table = table_body(rng, build, rng.uniform(0.3, 0.9), rng.uniform(0.25, 0.5), rng.uniform(0.45, 0.8))
    bodies, centre = pile(rng, objects, table, variety)
    cam = sample_camera(rng, [centre[0], centre[1], table.top], sensor)
    walls(rng, build, cam, table)
    furniture(rng, build, table, cam.azimuth)
    return bodies, cam, sample_light(rng)


def sample_light(rng):
    """The direction towards a distant light, 25-80 degrees above the floor, from any side (5 m
    long: the shadow map needs the light away from the scene)."""
    el, az = math.radians(rng.uniform(25, 80)), rng.uniform(0, 2 * math.pi)
    return [5 * math.cos(el) * math.cos(az), 5 * math.cos(el) * math.sin(az), 5 * math.sin(el)]


def render(cam, light):
    """(rgb uint8, optical depth in metres, body-id map) through pybullet's EGL renderer (it
    always draws shadows, ignoring getCameraImage's `shadow`, but only from its third frame on:
    see `warm_up`)."""
    W, H = cam.width, cam.height
    _, _, rgba, zbuf, seg = p.getCameraImage(W, H, cam.view, cam.projection(), renderer=p.ER_BULLET_HARDWARE_OPENGL,
                                             lightDirection=light)
    rgb = np.asarray(rgba, np.uint8).reshape(H, W, 4)[..., :3]
    zbuf = np.asarray(zbuf, np.float64).reshape(H, W)
    depth = FAR * NEAR / (FAR - (FAR - NEAR) * zbuf)
    return rgb, depth, np.asarray(seg, np.int64).reshape(H, W)


def warm_up():
    """Two throw-away frames: the EGL renderer's first two have no shadows."""
    W, H = Sensor.width, Sensor.height
    cam = Camera(p.computeViewMatrix([0, -1, 1], [0, 0, 0], [0, 0, 1]), 615.0, 615.0, (W - 1) / 2, (H - 1) / 2, 0.0, None)
    for _ in range(2):
        render(cam, [1.0, 1.0, 3.0])
