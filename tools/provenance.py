"""What made a generated data set: the command, the commit of the tools and the package versions.

Generated scenes depend on more than their seed: a later generator, or another numpy or pybullet,
draws other scenes from the same seed (the test split regenerated on 2026-12-17 holds 386
visible objects where the first one held 388). `write` records beside the data
what is needed to make the same files again.
"""

import datetime
import importlib.metadata
import json
import os
import platform
import subprocess
import sys

from tools import paths

#: The packages whose versions decide what the generators draw and render.
PACKAGES = ("numpy", "pybullet", "scipy", "scikit-image", "pillow", "torch")


def _git(*args):
    try:
        return subprocess.run(["git", "-C", paths.REPO, *args], check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _command():
    """The command line, a module run from the repository root written as `-m tools.x.y`."""
    script = os.path.relpath(os.path.abspath(sys.argv[0]), paths.REPO)
    if script.endswith(".py") and script.startswith("tools" + os.sep):
        return ["python", "-m", script[:-3].replace(os.sep, ".")] + sys.argv[1:]
    return [script] + sys.argv[1:]


def record():
    """The provenance of a run started now: command line, tools commit, versions, date."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    dirty = _git("status", "--porcelain", "--", "tools")
    return {
        "command": _command(),
        "tools_commit": _git("rev-parse", "HEAD"),
        "tools_modified": bool(dirty) if dirty is not None else None,
        "python": platform.python_version(),
        "packages": versions,
        "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def write(out_dir, name="provenance.json"):
    """Writes `record()` to OUT_DIR/NAME (through a temporary file) and returns it."""
    rec = record()
    tmp = os.path.join(out_dir, f".{name}.tmp")
    with open(tmp, "w") as f:
        json.dump(rec, f, indent=1)
    os.replace(tmp, os.path.join(out_dir, name))
    return rec
