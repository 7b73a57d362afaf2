"""Child process running CoACD: ``python -m kneedesign.decompose._coacd_worker IN.npz OUT.npz``.

A failure inside CoACD can abort its whole process (CoACD #63, #71), so the parent runs it here, with
``OMP_NUM_THREADS=1`` for stable output (CoACD #43). IN holds ``vertices``, ``faces`` and ``options``
(JSON of run_coacd keyword arguments); OUT gets ``v<k>``/``f<k>`` per hull, written via a temporary
file and a rename.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from kneedesign.fsutil import replacing


def main(argv: list[str]) -> int:
    src, dst = argv
    with np.load(src, allow_pickle=False) as data:
        vertices, faces = data["vertices"], data["faces"]
        options = json.loads(str(data["options"]))
    import coacd  # imported here: the parent never loads it

    coacd.set_log_level("off")
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), **options)
    arrays = {}
    for k, (v, f) in enumerate(parts):
        arrays[f"v{k}"] = np.asarray(v, float)
        arrays[f"f{k}"] = np.asarray(f, np.int64)
    with replacing(Path(dst)) as tmp, open(tmp, "wb") as handle:
        np.savez(handle, **arrays)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
