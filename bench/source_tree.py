"""Running an older checkout's code beside this one's (the benches that compare two trees):
the environment whose processes import a source tree's packages and read its parameter file."""

from __future__ import annotations

import os
from pathlib import Path


def tree_environment(src: Path, env: dict) -> dict:
    """env with src's packages (each package directory under a tree's ros2_ws/src) on
    PYTHONPATH and src's own parameter file as IRB1200_CONFIG."""
    packages = sorted(str(setup.parent) for setup in Path(src).glob("*/setup.py"))
    return env | {"PYTHONPATH": os.pathsep.join(packages),
                  "IRB1200_CONFIG": str(Path(src) / "irb1200_description" / "config" / "irb1200.yaml")}
