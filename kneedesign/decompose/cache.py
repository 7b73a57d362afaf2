"""On-disk cache of decomposition results, safe under concurrent builds.

Entries live in ``$KNEEDESIGN_CACHE/decompose/<key>.npz`` (default ``~/.cache/kneedesign``). A writer
saves to a temporary file in the same directory and renames it over the entry, so a reader sees either
the old entry, the new one, or none; an unreadable entry is a miss.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
import zipfile
from pathlib import Path

import numpy as np

from kneedesign.fsutil import open_npz, replacing

CACHE_VERSION = "decompose-2"


def cache_dir() -> Path:
    """The decomposition cache directory (not created)."""
    root = os.environ.get("KNEEDESIGN_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "kneedesign")
    return Path(root) / "decompose"


def cache_key(kind: str, mesh_digest: str, options: dict) -> str:
    """Key of an entry: kind, mesh digest and JSON-normalised options (sha256 hex)."""
    payload = json.dumps([CACHE_VERSION, kind, mesh_digest, options], sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()


def load(key: str) -> tuple[dict[str, np.ndarray], dict] | None:
    """Arrays and JSON metadata of an entry, or None on a miss (absent or unreadable)."""
    path = cache_dir() / f"{key}.npz"
    try:
        with open_npz(path) as data:
            arrays = {name: data[name] for name in data.files if name != "__meta__"}
            meta = json.loads(str(data["__meta__"]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    return arrays, meta


def store(key: str, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write an entry atomically (temporary file + rename). A cache that cannot be written only warns."""
    directory = cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with replacing(directory / f"{key}.npz") as tmp, open(tmp, "wb") as handle:
            np.savez(handle, __meta__=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    except OSError as exc:
        warnings.warn(f"decomposition cache {directory} not written: {exc}", RuntimeWarning, stacklevel=2)
