"""Textures of `gen_scenes.py --style real`: the photographs committed under
tools/scenes/assets/textures/<kind>/ (sources and licences in tools/scenes/assets/SOURCES.md) and pybullet's own
table/table.png, plus procedural ones made at start-up (carpets, speckled table tops, printed
packaging). About a fifth of the photographs, chosen by a hash of the file name, are held out:
the training split never uses them and the test split's tables use only them, so test tables
are unseen.

Textures are handed out as file paths, for a mesh's MTL file (real_meshes): with pybullet's EGL
renderer, p.loadTexture keeps every image it loads (about 1.3 MB each, never freed) and, once
bodies have been removed, p.changeVisualShape gives the texture to the wrong body, while textures
named in MTL files are cached by file name and stay right."""
import hashlib
import os

import numpy as np
import pybullet_data
from PIL import Image, ImageDraw, ImageFilter

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "assets", "textures")
# Which folders feed each use: furniture and objects also borrow wood, stone and metal.
SOURCES = {"table": ["table"], "floor": ["floor"], "wall": ["wall"], "furniture": ["furniture", "table"],
           "object": ["object", "furniture", "table"]}
POOL = {"carpet": 24, "speckle": 8, "packaging": 48}


def held_out(path):
    """The test split's share of the photographs: one in five, by a hash of the file name."""
    return int(hashlib.sha1(os.path.basename(path).encode()).hexdigest(), 16) % 5 == 0


def photographs(kind):
    """All photographs of one folder (tools/scenes/assets/textures/<kind>, and pybullet's table)."""
    folder = os.path.join(ROOT, kind)
    files = [os.path.join(folder, f) for f in sorted(os.listdir(folder))] if os.path.isdir(folder) else []
    if kind == "table":
        files.append(os.path.join(pybullet_data.getDataPath(), "table", "table.png"))
    return files


def tint(rng, low):
    """A texture's colour multiplier: brightness in [low, 1] with a faint (4 %) colour cast."""
    return np.clip(rng.uniform(low, 1.0) * (1 + rng.normal(0, 0.04, 3)), 0, 1)


def carpet(rng, n=256):
    """A looped-pile carpet: two to four yarn colours around one muted hue (grey, blue, brown,
    green), mixed per tuft, with fine grain and faint rows."""
    base = rng.uniform(0.1, 0.55) + rng.normal(0, 0.08, 3)
    yarns = np.clip(base[None] * rng.uniform(0.5, 1.6, (int(rng.integers(2, 5)), 1)) + rng.normal(0, 0.05, (1, 3)), 0, 1)
    tuft = rng.integers(0, len(yarns), (n // 2, n // 2)).repeat(2, 0).repeat(2, 1)
    img = yarns[tuft] * (0.85 + 0.3 * rng.random((n, n, 1)))
    rows = 1 + 0.06 * np.sin(np.arange(n) * 2 * np.pi / rng.uniform(4, 10))[:, None, None]
    return np.clip(img * rows * 255, 0, 255).astype(np.uint8)


def speckle(rng, n=256):
    """A speckled (cork, terrazzo, granite-laminate) surface: a light base with dense grains."""
    base = rng.uniform([0.55, 0.45, 0.3], [0.95, 0.9, 0.85])
    img = np.ones((n, n, 3)) * base * (0.9 + 0.1 * rng.random((n, n, 1)))
    grains = rng.random((n, n)) < rng.uniform(0.05, 0.25)
    img[grains] *= rng.uniform(0.5, 0.85, (grains.sum(), 1))
    out = Image.fromarray(np.clip(img * 255, 0, 255).astype(np.uint8))
    return np.asarray(out.filter(ImageFilter.GaussianBlur(rng.uniform(0.3, 0.9))))


def packaging(rng, n=256):
    """A printed-packaging-like label: a background colour, bands, a logo-like shape and rows of
    text-like dashes."""
    colour = lambda: tuple(int(c) for c in rng.integers(0, 256, 3))  # noqa: E731
    img = Image.new("RGB", (n, n), colour())
    d = ImageDraw.Draw(img)
    for _ in range(int(rng.integers(0, 4))):
        y0 = int(rng.integers(0, n))
        d.rectangle([0, y0, n, y0 + int(rng.integers(8, 70))], fill=colour())
    cx, cy = (int(v) for v in rng.integers(40, n - 40, 2))
    r = int(rng.integers(15, 60))
    (d.ellipse if rng.random() < 0.5 else d.rectangle)([cx - r, cy - r // 2, cx + r, cy + r // 2], fill=colour())
    ink = colour()
    for _ in range(int(rng.integers(2, 8))):
        x, y, h = int(rng.integers(0, n // 2)), int(rng.integers(0, n)), int(rng.integers(3, 14))
        while x < n - 10:
            w = int(rng.integers(3, 4 * h + 4))
            d.rectangle([x, y, x + w, y + h], fill=ink)
            x += w + int(rng.integers(2, h + 3))
    return np.asarray(img)


class Textures:
    """Texture files for one split: `photo(kind, rng)` draws a photograph of a use (table, floor,
    wall, furniture, object), `procedural(name, rng)` one of the start-up pool (made with `rng`,
    written to `tmpdir`)."""

    def __init__(self, split, rng, tmpdir):
        self.photos = {}
        for kind, folders in SOURCES.items():
            files = [f for folder in folders for f in photographs(folder)]
            if split == "train":
                files = [f for f in files if not held_out(f)]
            elif kind == "table":
                files = [f for f in files if held_out(f)]
            self.photos[kind] = files
        self.pool = {}
        for name, count in POOL.items():
            make = globals()[name]
            self.pool[name] = []
            for i in range(count):
                path = os.path.join(tmpdir, f"{name}_{i}.png")
                Image.fromarray(make(rng)).save(path)
                self.pool[name].append(path)

    def photo(self, kind, rng):
        files = self.photos[kind]
        return files[int(rng.integers(0, len(files)))]

    def procedural(self, name, rng):
        files = self.pool[name]
        return files[int(rng.integers(0, len(files)))]
