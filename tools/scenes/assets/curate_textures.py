#!/usr/bin/env python3
"""Builds tools/scenes/assets/textures/<kind>/ from the public repositories listed in SOURCES.md:
every texture is read straight from a bare git snapshot (as the `fetch` tool brings it), scaled
to at most 512 px and written as JPEG quality 85 under <kind>/<repo-tag>_<name>.jpg.

Usage: .venv/bin/python tools/scenes/assets/curate_textures.py --mirror /work/.mirror
"""
import argparse
import io
import os
import subprocess

from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
MAX_SIDE, QUALITY = 512, 85

# (repository, directory inside it, short tag used in the file names)
REPOS = {
    "robosuite": ("StanfordVL/robosuite", "robosuite/models/assets/textures"),
    "libero": ("Lifelong-Robot-Learning/LIBERO", "libero/libero/assets/textures"),
    "furniture_sim": ("vikashplus/furniture_sim", "common/textures"),
    "scene_sim": ("vikashplus/scene_sim", "textures"),
}

# kind -> (tag, file name) pairs
CURATED = {
    "table": [("libero", "martin_novak_wood_table.png"), ("libero", "table_light_wood.png"),
              ("robosuite", "dark-wood.png"), ("robosuite", "light-wood.png"), ("robosuite", "red-wood.png"),
              ("robosuite", "gray-woodgrain.png"), ("robosuite", "wood-varnished-panels.png"),
              ("robosuite", "blue-wood.png"), ("robosuite", "green-wood.png")]
             + [("furniture_sim", f"wood{i}.png") for i in range(5)] + [("furniture_sim", f"stone{i}.png") for i in range(5)],
    "floor": [("libero", n) for n in ("brown_ceramic_tile.png", "gray_ceramic_tile.png", "dapper_gray_floor.png",
                                      "dark_floor_texture.png", "gray_floor.png", "grigia_caldera_porcelain_floor.png",
                                      "light-gray-floor-tile.png", "light_floor.png", "marble_floor.png", "rustic_floor.png",
                                      "seamless_wood_planks_floor.png", "white_marble_floor.png", "dark_gray_plaster.png")]
             + [("robosuite", "gray-felt.png"), ("robosuite", "wood-tiles.png"), ("robosuite", "gray-plaster.png")]
             + [("scene_sim", "maple_floorboard.png"), ("scene_sim", "oak_floorboard.png"), ("scene_sim", "white_marble_tile2.png")],
    "wall": [("libero", n) for n in ("cream-plaster.png", "light-gray-plaster.png", "meeka-beige-plaster.png",
                                     "new_light_gray_plaster.png", "stucco_wall.png", "yellow_linen_wall_texture.png",
                                     "white_wall.png", "dark_blue_wall.png", "light_blue_wall.png", "light_grey_plaster.png",
                                     "gray_plaster.png")]
            + [("robosuite", n) for n in ("pink-plaster.png", "yellow-plaster.png", "white-plaster.png", "white-bricks.png")]
            + [("scene_sim", "high_contrast_brick.png")],
    "furniture": [("robosuite", n) for n in ("metal.png", "steel-brushed.png", "steel-scratched.png", "brass-ambra.png",
                                             "clay.png", "ceramic.png")]
                 + [("furniture_sim", f"metal{i}.png") for i in (0, 2, 3, 4)],
    "object": [("robosuite", n) for n in ("can.png", "cereal.png", "lemon.png", "bread.png", "glass.png")],
}


def git_dir(mirror, repo):
    """The bare git directory of `repo` under the fetch tool's mirror folder."""
    base = os.path.join(mirror, repo.replace("/", "+"), "repo")
    return os.path.join(base, ".git") if os.path.isdir(os.path.join(base, ".git")) else base


def curate(mirror, out):
    for kind, items in CURATED.items():
        os.makedirs(os.path.join(out, kind), exist_ok=True)
        for tag, name in items:
            repo, folder = REPOS[tag]
            blob = subprocess.run(["git", f"--git-dir={git_dir(mirror, repo)}", "show", f"HEAD:{folder}/{name}"],
                                  check=True, capture_output=True).stdout
            img = Image.open(io.BytesIO(blob)).convert("RGB")
            img.thumbnail((MAX_SIDE, MAX_SIDE), Image.LANCZOS)
            img.save(os.path.join(out, kind, f"{tag}_{os.path.splitext(name)[0]}.jpg"), quality=QUALITY)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mirror", default="/work/.mirror", help="folder holding owner+name/repo git snapshots")
    ap.add_argument("--out", default=os.path.join(HERE, "textures"))
    args = ap.parse_args()
    curate(args.mirror, args.out)


if __name__ == "__main__":
    main()
