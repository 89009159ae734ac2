#!/usr/bin/env python3
"""Prepares the textured YCB models of elpis-lab/ycb_dataset (MIT; YCB data CC BY 4.0) for
`gen_scenes.py --style real`: for each google_16k model, its visual mesh (textured.obj), its
texture scaled to at most 1024 px (texture_map.jpg), a collision mesh (collision.obj) with one `o`
group per convex piece, as pybullet makes one hull per group (the V-HACD STL split into its closed
pieces, then one hull for a nearly convex model, else at most 12 hulls of neighbouring pieces, so
bowls, cups and handles stay hollow), and a model.urdf with the repository's origin offset and
mass, under data/assets/ycb/<NNN_name>/. Nothing here is committed: see
tools/scenes/assets/fetch_notes.md.

Usage: .venv/bin/python -m tools.scenes.prepare_ycb --git-dir /work/.mirror/elpis-lab+ycb_dataset/repo
"""
import argparse
import io
import os
import re
import subprocess

import numpy as np
from PIL import Image
from scipy.sparse import coo_matrix
from scipy.spatial import ConvexHull
from scipy.sparse.csgraph import connected_components
from tools import paths

OUT = os.path.join(paths.DATA, "assets", "ycb")
TEXTURE_SIDE = 1024

URDF = """<robot name="{name}">
  <link name="base_link">
    <contact><lateral_friction value="0.8"/><rolling_friction value="0.001"/></contact>
    <inertial><origin xyz="0 0 0"/><mass value="{mass}"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
    <visual><origin xyz="{xyz}"/><geometry><mesh filename="textured.obj"/></geometry><material name="texture"><color rgba="1 1 1 1"/></material></visual>
    <collision><origin xyz="{xyz}"/><geometry><mesh filename="collision.obj"/></geometry></collision>
  </link>
</robot>
"""


def git_show(git_dir, path):
    return subprocess.run(["git", f"--git-dir={git_dir}", "show", f"HEAD:{path}"], check=True, capture_output=True).stdout


def stl_parts(blob):
    """Triangles of a binary STL grouped into its closed pieces: triangles are joined across an
    edge that exactly two of them share (touching pieces share vertices, even edges, but no edge
    of a closed piece has more than two triangles). Returns (vertices, faces) per piece."""
    n = int(np.frombuffer(blob, np.uint32, 1, 80)[0])
    rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    tri = np.frombuffer(blob, rec, n, 84)["v"].reshape(-1, 3)
    verts, inv = np.unique(np.round(tri, 6), axis=0, return_inverse=True)
    faces = inv.reshape(-1, 3)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(n), 3)
    _, edge_id, count = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    edge_id = edge_id.reshape(-1)
    order = np.argsort(edge_id, kind="stable")
    first = (np.cumsum(count) - count)[count == 2]
    a, b = owner[order[first]], owner[order[first + 1]]
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    parts = []
    for k in np.unique(label):
        f = faces[label == k]
        if len(f) < 4:  # a stray triangle, not a closed piece
            continue
        used, local = np.unique(f, return_inverse=True)
        parts.append((verts[used], local.reshape(-1, 3)))
    return parts


def merged_if_convex(parts, slack=1.15):
    """One piece when the object is nearly convex (the hull of all pieces holds at most `slack`
    times their summed volume), else the pieces: fewer hulls make the piles settle faster."""
    whole = np.concatenate([v for v, _ in parts])
    if ConvexHull(whole).volume <= slack * sum(ConvexHull(v).volume for v, _ in parts):
        return [hull(whole)]
    return parts


def hull(points):
    """(vertices, faces) of the convex hull of `points`."""
    h = ConvexHull(points)
    used, local = np.unique(h.simplices, return_inverse=True)
    return points[used], local.reshape(-1, 3)


def grouped(parts, k=12):
    """At most `k` pieces: the hulls of groups of neighbouring pieces (k-means on the pieces'
    centres from a farthest-point start). V-HACD's 64 small pieces make heaps of concave models
    settle ten times slower; a dozen keeps cups, bowls and handles hollow enough."""
    if len(parts) <= k:
        return parts
    centres = np.array([v.mean(0) for v, _ in parts])
    seeds = [0]
    for _ in range(k - 1):
        seeds.append(int(np.argmax(np.min(((centres[:, None] - centres[seeds][None]) ** 2).sum(2), 1))))
    means = centres[seeds]
    for _ in range(20):
        label = np.argmin(((centres[:, None] - means[None]) ** 2).sum(2), 1)
        means = np.array([centres[label == j].mean(0) if np.any(label == j) else means[j] for j in range(k)])
    return [hull(np.concatenate([parts[i][0] for i in np.nonzero(label == j)[0]])) for j in range(k) if np.any(label == j)]


def write_parts_obj(parts, path):
    lines, base = [], 1
    for i, (v, f) in enumerate(parts):
        lines.append(f"o part_{i}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
        lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in f]
        base += len(v)
    open(path, "w").write("\n".join(lines) + "\n")


def urdf_fields(text):
    """Origin offset and mass of the repository's URDF for one model."""
    xyz = re.search(r'<origin xyz="([^"]+)"', text).group(1)
    mass = re.search(r'<mass value="([^"]+)"', text).group(1)
    return xyz, mass


def prepare(git_dir, model, urdf_name, out):
    src = f"ycb/{model}/google_16k"
    dst = os.path.join(out, model)
    os.makedirs(dst, exist_ok=True)
    open(os.path.join(dst, "textured.obj"), "wb").write(git_show(git_dir, f"{src}/textured.obj"))
    open(os.path.join(dst, "textured.mtl"), "w").write("newmtl material_0\nmap_Kd texture_map.jpg\n")
    img = Image.open(io.BytesIO(git_show(git_dir, f"{src}/texture_map.jpg"))).convert("RGB")
    img.thumbnail((TEXTURE_SIDE, TEXTURE_SIDE), Image.LANCZOS)
    img.save(os.path.join(dst, "texture_map.jpg"), quality=90)
    parts = grouped(merged_if_convex(stl_parts(git_show(git_dir, f"{src}/textured_vhacd.stl"))))
    write_parts_obj(parts, os.path.join(dst, "collision.obj"))
    xyz, mass = urdf_fields(git_show(git_dir, f"ycb/{urdf_name}").decode())
    open(os.path.join(dst, "model.urdf"), "w").write(URDF.format(name=model, xyz=xyz, mass=mass))


def catalogue(git_dir):
    """(model folder, URDF file) pairs: every URDF of the repository names its mesh folder."""
    files = subprocess.run(["git", f"--git-dir={git_dir}", "ls-tree", "--name-only", "HEAD", "ycb/"],
                           check=True, capture_output=True, text=True).stdout.split()
    pairs = []
    for f in files:
        if f.endswith(".urdf") and not os.path.basename(f).startswith("_"):
            m = re.search(r'filename="([^/"]+)/google_16k/textured.obj"', git_show(git_dir, f).decode())
            if m:
                pairs.append((m.group(1), os.path.basename(f)))
    return sorted(pairs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--git-dir", default="/work/.mirror/elpis-lab+ycb_dataset/repo")
    ap.add_argument("--out", default=OUT)
    args = ap.parse_args()
    pairs = catalogue(args.git_dir)
    for i, (model, urdf_name) in enumerate(pairs):
        prepare(args.git_dir, model, urdf_name, args.out)
        print(f"{i + 1}/{len(pairs)} {model}", flush=True)


if __name__ == "__main__":
    main()
