"""Graspable objects of `gen_scenes.py --style real`: textured YCB models (the 78 of
elpis-lab/ycb_dataset when tools/scenes/prepare_ycb.py has put them under data/assets/ycb, else the
models in ../shared/ycb, with their texture where it is there), pybullet_data's random_urdfs and
primitive boxes, cylinders and spheres, the last two painted in a random colour or a random
photograph or procedural packaging print (box-projected texture coordinates where a mesh has
none). The test split holds out random_urdfs 900-999 and the YCB models named in HELD_OUT."""
import os
import re

import numpy as np
import pybullet as p
import pybullet_data

from tools import paths
from tools.scenes import real_meshes
from tools.scenes import real_textures

PREPARED = os.path.join(paths.DATA, "assets", "ycb")
SHARED = os.path.join(paths.SHARED, "ycb")
# Held out besides gen_scenes.HELD_OUT_YCB (pear, scissors, power drill): models that only the
# prepared set has.
# Name keys (see `key`) of the open containers another object can lie in.
CONTAINERS = ("bowl", "mug", "plate", "cups", "pitcherbase")
HELD_OUT_EXTRA = {"pitcherbase", "windexbottle", "minisoccerball", "bcups", "btoyairplane", "dlegoduplo"}


def key(name):
    """A model's name reduced to its letters: 'YcbPowerDrill' and '035_power_drill' agree."""
    return re.sub(r"[^a-z]", "", re.sub(r"^(ycb|\d+)", "", name.lower()))


def catalogue(split, held_out):
    """(kind, folder) of every YCB model of `split`: 'prepared' models when present, else
    'shared' ones; `held_out` are names (any spelling) of the test split's models."""
    keys = {key(n) for n in held_out} | HELD_OUT_EXTRA
    if os.path.isdir(PREPARED) and os.listdir(PREPARED):
        kind, root = "prepared", PREPARED
    else:
        kind, root = "shared", SHARED
    names = sorted(d for d in os.listdir(root) if os.path.isdir(os.path.join(root, d))) if os.path.isdir(root) else []
    return [(kind, os.path.join(root, n)) for n in names if (key(n) in keys) == (split == "test")]


def shared_visual(folder):
    """The visual mesh of a ../shared/ycb model and whether its texture is present."""
    urdf = open(os.path.join(folder, "model.urdf")).read()
    mesh = os.path.join(folder, re.search(r'<mesh filename="([^"]+)"', urdf).group(1))
    if not os.path.exists(mesh):
        return os.path.join(folder, "collision_vhacd.obj"), False
    mtl = open(os.path.splitext(mesh)[0] + ".mtl").read() if os.path.exists(os.path.splitext(mesh)[0] + ".mtl") else ""
    tex = re.search(r"map_Kd\s+(\S+)", mtl)
    return mesh, bool(tex) and os.path.exists(os.path.join(folder, tex.group(1)))


class Painter:
    """A look for an object, applied when its visual shape is made: a random colour (saturated,
    muted or grey), a photograph or a packaging print, and a specular strength."""

    def __init__(self, textures):
        self.textures = textures

    def look(self, rng, textured=True):
        """(texture file or None, rgba, specular rgb)."""
        spec = [float(rng.choice([0.05, 0.3, 0.8], p=[0.4, 0.4, 0.2]))] * 3
        r = rng.random()
        if textured and r < 0.35:
            return self.textures.procedural("packaging", rng), list(real_textures.tint(rng, 0.8)) + [1], spec
        if textured and r < 0.55:
            return self.textures.photo("object", rng), list(real_textures.tint(rng, 0.8)) + [1], spec
        return None, random_colour(rng) + [1], spec


def random_colour(rng):
    """A household-object colour: saturated, muted or near grey/white/black."""
    r = rng.random()
    if r < 0.45:
        c = rng.uniform(0, 1, 3)
        c[rng.integers(0, 3)] = rng.uniform(0.7, 1.0)
        return list(c)
    if r < 0.8:
        return list(rng.uniform(0.15, 0.75, 3))
    return [float(rng.uniform(0.03, 0.95))] * 3


class Objects:
    """Loads objects of one split into pybullet: `load(rng, pos, orn)` returns a body id."""

    def __init__(self, split, held_out, textures, meshes):
        self.split = split
        self.ycb = catalogue(split, held_out)
        self.painter = Painter(textures)
        self.meshes = meshes

    def load(self, rng, pos, orn, thin_prob=0.0):
        """A random object; with `thin_prob`, a thin one (a pen or marker lying down, a book, a
        phone) in that share of the draws."""
        if thin_prob and rng.random() < thin_prob:
            return self.load_thin(rng, pos)
        r = rng.random()
        if r < 0.55 and self.ycb:
            return self.load_ycb(rng, pos, orn)
        if r < 0.72:
            return self.load_random_urdf(rng, pos, orn)
        return self.load_primitive(rng, pos, orn)

    def load_container(self, rng, pos, orn):
        """An open YCB container of this split (bowl, mug, plate, cup, pitcher), or None when the
        catalogue has none."""
        open_top = [m for m in self.ycb if any(k in key(os.path.basename(m[1])) for k in CONTAINERS)]
        if not open_top:
            return None
        return self.load_ycb(rng, pos, orn, open_top)

    def load_thin(self, rng, pos):
        """A thin object lying on its side: a pen or marker (a cylinder 8-22 mm across), or a book,
        phone or coaster (a box 6-16 mm tall)."""
        yaw = rng.uniform(0, 2 * np.pi)
        if rng.random() < 0.5:
            r, length = rng.uniform(0.004, 0.011), rng.uniform(0.09, 0.16)
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=length)
            vis = self.visual(real_meshes.cylinder(r, length), rng)
            orn = p.getQuaternionFromEuler([np.pi / 2, 0, yaw])
        else:
            half = [rng.uniform(0.03, 0.12), rng.uniform(0.03, 0.09), rng.uniform(0.003, 0.008)]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half)
            vis = self.visual(real_meshes.box(np.asarray(half), 2 * max(half)), rng)
            orn = p.getQuaternionFromEuler([0, 0, yaw])
        return p.createMultiBody(0.1, col, vis, pos, orn)

    def visual(self, mesh, rng, textured=True):
        """A visual shape from mesh arrays (real_meshes) with a random look."""
        tex, rgba, spec = self.painter.look(rng, textured)
        return p.createVisualShape(p.GEOM_MESH, fileName=self.meshes.write(*mesh, texture=tex), rgbaColor=rgba, specularColor=spec)

    def load_ycb(self, rng, pos, orn, models=None):
        models = models or self.ycb
        kind, folder = models[int(rng.integers(0, len(models)))]
        if kind == "prepared":
            return p.loadURDF(os.path.join(folder, "model.urdf"), pos, orn)
        mesh, textured = shared_visual(folder)
        col = p.createCollisionShape(p.GEOM_MESH, fileName=os.path.join(folder, "collision_vhacd.obj"))
        rgba = [1, 1, 1, 1] if textured else random_colour(rng) + [1]
        vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh, rgbaColor=rgba)
        return p.createMultiBody(0.1, col, vis, pos, orn)

    def load_random_urdf(self, rng, pos, orn):
        i = int(rng.integers(900, 1000) if self.split == "test" else rng.integers(0, 900))
        obj = os.path.join(pybullet_data.getDataPath(), "random_urdfs", f"{i:03d}", f"{i:03d}.obj")
        scale = 0.015 * float(rng.uniform(0.8, 1.3))
        col = p.createCollisionShape(p.GEOM_MESH, fileName=obj, meshScale=[scale] * 3)
        vis = self.visual(real_meshes.box_projected(obj, scale, rng.uniform(0.03, 0.1)), rng)
        body = p.createMultiBody(0.1, col, vis, pos, orn)
        p.changeDynamics(body, -1, lateralFriction=1.0)
        return body

    def load_primitive(self, rng, pos, orn):
        """A box (cartons, packets, books), a cylinder (cans, bottles, cups) or a ball."""
        kind = rng.choice(3, p=[0.5, 0.4, 0.1])
        if kind == 0:
            half = np.sort(rng.uniform(0.012, 0.09, 3))[::-1] * [1, 1, rng.choice([1, 0.4])]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half))
            vis = self.visual(real_meshes.box(half, 2 * half.max()), rng)
        elif kind == 1:
            r, length = rng.uniform(0.015, 0.05), rng.uniform(0.04, 0.22)
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=length)
            vis = self.visual(real_meshes.cylinder(r, length), rng)
        else:
            r = rng.uniform(0.02, 0.05)
            col = p.createCollisionShape(p.GEOM_SPHERE, radius=r)
            _, rgba, spec = self.painter.look(rng, textured=False)
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=r, rgbaColor=rgba, specularColor=spec)
        return p.createMultiBody(0.1, col, vis, pos, orn)
