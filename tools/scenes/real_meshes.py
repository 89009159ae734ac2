"""Textured meshes for `gen_scenes.py --style real`: boxes and cylinders whose texture
coordinates tile a photograph at a chosen size in metres, and any OBJ re-mapped with box-projected
texture coordinates (random_urdfs and collision hulls have none). pybullet's EGL renderer takes no
vertex arrays, so each mesh is written as a small OBJ file with its texture named in an MTL file
(see real_textures); names are never reused because pybullet caches meshes by file name."""
import itertools
import math
import os
import shutil
import tempfile

import numpy as np


class MeshDir:
    """A per-process folder of generated OBJ files, emptied at every scene."""

    def __init__(self):
        self.root = tempfile.mkdtemp(prefix="ssgd_meshes_")
        self.count = itertools.count()

    def clear(self):
        shutil.rmtree(self.root, ignore_errors=True)
        os.makedirs(self.root)

    def write(self, verts, uvs, normals, faces, texture=None):
        """Writes an OBJ (faces index all three arrays alike, 0-based), with an MTL file naming
        `texture` if given, and returns its path."""
        stem = os.path.join(self.root, f"m{next(self.count)}")
        lines = []
        if texture:
            with open(stem + ".mtl", "w") as f:
                f.write(f"newmtl m\nKd 1 1 1\nmap_Kd {os.path.relpath(texture, self.root)}\n")
            lines = [f"mtllib {os.path.basename(stem)}.mtl", "usemtl m"]
        lines += [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in verts]
        lines += [f"vt {u:.5f} {v:.5f}" for u, v in uvs]
        lines += [f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in normals]
        lines += ["f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in tri) for tri in faces]
        with open(stem + ".obj", "w") as f:
            f.write("\n".join(lines) + "\n")
        return stem + ".obj"


def box(half, tile, offset=(0.0, 0.0)):
    """A box of half extents `half`: each face shows the texture tiled every `tile` metres (the
    top face's u runs along x), shifted by `offset` tiles."""
    verts, uvs, normals, faces = [], [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_ax, v_ax = [a for a in range(3) if a != axis]
            n = np.zeros(3)
            n[axis] = sign
            base = len(verts)
            for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = n * half[axis]
                p[u_ax], p[v_ax] = su * half[u_ax], sv * half[v_ax]
                verts.append(p)
                uvs.append((p[u_ax] / tile + offset[0], p[v_ax] / tile + offset[1]))
                normals.append(n)
            quad = [(0, 1, 2), (0, 2, 3)] if sign > 0 else [(0, 2, 1), (0, 3, 2)]
            flip = axis == 1  # (z, x) axes for y faces: keep counter-clockwise seen from outside
            faces += [tuple(base + (t[0], t[2], t[1])[i] if flip else base + t[i] for i in range(3)) for t in quad]
    return verts, uvs, normals, faces


def cylinder(radius, length, wraps=1.0, segments=28):
    """A capped cylinder along z: the side carries the texture `wraps` times around (a can's
    label), the caps a planar map."""
    verts, uvs, normals, faces = [], [], [], []
    for k in range(segments + 1):
        a = 2 * math.pi * k / segments
        c, s = math.cos(a), math.sin(a)
        for z in (-length / 2, length / 2):
            verts.append((radius * c, radius * s, z))
            uvs.append((wraps * k / segments, z / length + 0.5))
            normals.append((c, s, 0.0))
    for k in range(segments):
        i = 2 * k
        faces += [(i, i + 2, i + 3), (i, i + 3, i + 1)]
    for z, nz in ((-length / 2, -1.0), (length / 2, 1.0)):
        centre = len(verts)
        verts.append((0.0, 0.0, z))
        uvs.append((0.5, 0.5))
        normals.append((0.0, 0.0, nz))
        for k in range(segments + 1):
            a = 2 * math.pi * k / segments
            verts.append((radius * math.cos(a), radius * math.sin(a), z))
            uvs.append((0.5 + 0.5 * math.cos(a), 0.5 + 0.5 * math.sin(a)))
            normals.append((0.0, 0.0, nz))
        for k in range(segments):
            a, b = centre + 1 + k, centre + 2 + k
            faces.append((centre, a, b) if nz > 0 else (centre, b, a))
    return verts, uvs, normals, faces


def read_obj(path):
    """Vertices and triangles (fans of larger polygons) of an OBJ file, groups merged."""
    verts, faces = [], []
    for line in open(path):
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
            faces += [(idx[0], idx[i], idx[i + 1]) for i in range(1, len(idx) - 1)]
    return np.asarray(verts), np.asarray(faces)


def box_projected(path, scale, tile):
    """The mesh of OBJ `path` scaled by `scale`, with flat normals and texture coordinates
    projected along each triangle's dominant normal axis, tiled every `tile` metres."""
    v, f = read_obj(path)
    tri = v[f] * scale
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    dominant = np.abs(n).argmax(1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[dominant]
    uv = np.take_along_axis(tri, keep[:, None, :].repeat(3, 1), 2) / tile
    verts = tri.reshape(-1, 3)
    normals = np.repeat(n, 3, axis=0)
    faces = np.arange(len(verts)).reshape(-1, 3)
    return verts, uv.reshape(-1, 2), normals, faces
