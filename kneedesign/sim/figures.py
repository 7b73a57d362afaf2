"""Fig. 6-like figure of one case: per-leg contact map (foot / knee / both / none) over a GIIM trace."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.fsutil import replacing
from kneedesign.names import LEGS
from kneedesign.sim.engine import CaseResult

# Paper's colours: dark green both, light green either, white none; red marks base contact.
_COLOURS = {"none": "#ffffff", "foot": "#9ed99a", "knee": "#6cc2c9", "both": "#1b7a33", "base": "#d62728"}


def contact_codes(foot: np.ndarray, knee: np.ndarray) -> np.ndarray:
    """(K, 4) int: 0 none, 1 foot only, 2 knee only, 3 both."""
    return foot.astype(int) + 2 * knee.astype(int)


def contact_map_figure(result: CaseResult, path: Path, title: str | None = None) -> Path:
    """Write the contact map + GIIM trace of ``result`` (needs ``keep_trace=True``) as a PNG."""
    tr = result.trace
    if tr is None:
        raise ParameterError("contact_map_figure: the result has no trace (run with keep_trace=True)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    codes = contact_codes(tr.foot, tr.knee).T  # (4, K)
    rows = np.vstack([codes, np.where(tr.base_contact, 4, 0)[None, :]])
    cmap = ListedColormap([_COLOURS[k] for k in ("none", "foot", "knee", "both", "base")])
    t = tr.t_s
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    extent = (t[0] - dt / 2, t[-1] + dt / 2, len(rows) - 0.5, -0.5)

    fig, (ax_map, ax_giim) = plt.subplots(2, 1, figsize=(8.0, 4.6), sharex=True,
                                          gridspec_kw={"height_ratios": [1.2, 1.0]})
    ax_map.imshow(rows, aspect="auto", interpolation="nearest", cmap=cmap, vmin=-0.5, vmax=4.5, extent=extent)
    ax_map.set_yticks(range(len(rows)), list(LEGS) + ["base"])
    ax_map.set_title(title or _default_title(result), fontsize=10)
    ax_map.legend(handles=[Patch(facecolor=_COLOURS[k], edgecolor="0.5", label=k) for k in ("foot", "knee", "both", "base")],
                  loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    giim_deg = np.degrees(tr.giim_rad)
    ax_giim.plot(t, giim_deg, color="k", lw=1.0)
    ax_giim.axhline(0.0, color="0.5", lw=0.8, ls="--")
    # Shade the contact switches (any leg changes state), where the paper sees the margin dip.
    switch = np.zeros(len(t), bool)
    switch[1:] = np.any(codes[:, 1:] != codes[:, :-1], axis=0)
    for k in np.flatnonzero(switch):
        ax_giim.axvspan(t[k] - dt, t[k] + dt, color="#d62728", alpha=0.15, lw=0)
    ax_giim.axvline(result.case.settle_s, color="0.6", lw=0.8)
    ax_giim.set_ylabel("GIIM [deg]")
    ax_giim.set_xlabel("time [s]")
    finite = giim_deg[t >= result.case.settle_s]
    if len(finite):
        lo, hi = float(finite.min()), float(finite.max())
        pad = max(1.0, 0.1 * (hi - lo))
        ax_giim.set_ylim(min(lo - pad, -1.0), hi + pad)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path, ".tmp.png") as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path


def _default_title(result: CaseResult) -> str:
    c = result.case
    posture = c.posture.name if c.posture is not None else "-"
    return (f"{c.name}: {posture}, slope {math.degrees(c.slope_rad):.1f} deg, heading {math.degrees(c.heading_rad):.0f} deg, "
            f"mu {c.friction:.2f}  (GIIM min {math.degrees(result.giim_min_rad):.1f} deg)")
