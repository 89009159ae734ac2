"""Where the tools find the repository, the shared reference material and the data folder.

The tools are one package, run from the repository root as modules
(`.venv/bin/python -m tools.train.train_seg ...`); each finds these folders from here, wherever
the command is started.
"""

import os

#: The repository root.
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The shared reference material beside the repository (`../shared`: YCB models, GR-ConvNet).
SHARED = os.path.join(REPO, "..", "shared")
#: The git-ignored data folder (generated scenes, checkpoints, prepared assets).
DATA = os.path.join(REPO, "data")
