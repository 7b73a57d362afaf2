"""Locate the project's data folders (cad/, robot_description/) from any working directory."""

from __future__ import annotations

import os
from pathlib import Path


def data_root() -> Path:
    """Folder holding `cad/` and `robot_description/`.

    `$KNEEDESIGN_DATA` overrides; otherwise the checkout the package was installed from (pip -e) or the
    copy installed beside the package (`kneedesign/_data`).
    """
    env = os.environ.get("KNEEDESIGN_DATA")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent
    for cand in (here.parent, here / "_data"):
        if (cand / "cad").is_dir() and (cand / "robot_description").is_dir():
            return cand
    raise FileNotFoundError(
        "cannot find cad/ and robot_description/ beside the kneedesign package; set KNEEDESIGN_DATA"
    )


def cad_dir() -> Path:
    return data_root() / "cad"


def robot_description_dir() -> Path:
    return data_root() / "robot_description"


def cache_dir() -> Path:
    """Cache root: `$KNEEDESIGN_CACHE`, default `~/.cache/kneedesign` (also when it is set but empty:
    `Path("")` would be the working folder)."""
    return Path(os.environ.get("KNEEDESIGN_CACHE") or Path.home() / ".cache" / "kneedesign")
