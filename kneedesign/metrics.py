"""The metric registry: every per-case metric of the scenario engine, declared once.

A :class:`Metric` names a value of :meth:`kneedesign.sim.engine.CaseResult.metrics` (SI, the unit
in the name where it has one). The registry drives:

- the engine's ``CaseResult.metrics()`` keys (``kneedesign.sim.engine``);
- the study store's SQLite columns and the worker's cleaning of results (``kneedesign.studies``);
  a store written before a metric existed is still read (the column is added, old rows read NaN);
- the axis labels and table headers of the study figures and report (:meth:`Metric.label`);
- the metric table in ``studies/README.md`` (:func:`metrics_markdown`, checked by a test).

``python -m kneedesign.metrics`` prints that table. Adding a metric: one :class:`Metric` row here
and its computation in the engine's scorer (``kneedesign.sim.engine`` / ``kneedesign.sim.gait``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from kneedesign.names import LEGS

KINDS = ("float", "bool", "text")
AGGREGATES = ("mean", "min", "max", "p5", "frac", "none")
"""How a study summarises a metric over the finished cases of a group: mean / min / max / 5th
percentile of the finite values, fraction of cases where a bool is true, or not at all (text)."""

_SQL = {"float": "REAL", "bool": "INTEGER", "text": "TEXT"}
_DISPLAY = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi)}
"""SI unit -> (unit shown at the surface, scale): angles in degrees outside the code."""


@dataclass(frozen=True)
class Metric:
    """One per-case metric.

    Attributes:
        name: key in ``CaseResult.metrics()`` and the study column name.
        unit: SI unit ("m", "rad", "m/s", "N", "1/s", "-" for ratios, "" for bools and text).
        doc: one sentence: what it measures, over which samples.
        kind: "float", "bool" or "text".
        aggregate: how studies summarise it over cases (see AGGREGATES).
        title: short human name for figure axes and table headers (e.g. "mean GIIM").
        deg_alias: ``metrics()`` also gives the value in degrees under ``<stem>_deg``.
        group: "stability" (static margins), "gait" (locomotion), "case" (status).
    """

    name: str
    unit: str
    doc: str
    kind: str = "float"
    aggregate: str = "mean"
    title: str = ""
    deg_alias: bool = False
    group: str = "stability"

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Metric {self.name}: kind={self.kind!r}, valid {KINDS}")
        if self.aggregate not in AGGREGATES:
            raise ValueError(f"Metric {self.name}: aggregate={self.aggregate!r}, valid {AGGREGATES}")

    @property
    def sql_type(self) -> str:
        return _SQL[self.kind]

    @property
    def display_unit(self) -> str:
        """The unit shown in figures and tables (degrees for angles)."""
        return _DISPLAY.get(self.unit, (self.unit, 1.0))[0]

    @property
    def display_scale(self) -> float:
        """Factor from the SI value to :attr:`display_unit`."""
        return _DISPLAY.get(self.unit, (self.unit, 1.0))[1]

    @property
    def deg_key(self) -> str | None:
        """``metrics()`` key of the value in degrees (``giim_min_rad`` -> ``giim_min_deg``), or None."""
        if not self.deg_alias:
            return None
        return (self.name[:-4] if self.name.endswith("_rad") else self.name) + "_deg"

    def label(self) -> str:
        """Axis label: title and the displayed unit, e.g. "mean GIIM [deg]"."""
        title = self.title or self.name
        unit = self.display_unit
        return f"{title} [{unit}]" if unit and unit != "-" else title


def _contact_fracs() -> tuple[Metric, ...]:
    return tuple(Metric(f"contact_frac_{leg}_{part}", "-",
                        f"fraction of the scored samples in which the {leg} {'foot' if part == 'foot' else 'knee wheel'} "
                        "touches the ground", title=f"{leg} {part} contact fraction", group="gait")
                 for part in ("foot", "knee") for leg in LEGS)


METRICS: tuple[Metric, ...] = (
    Metric("status", "", "\"ok\", \"diverged\" (non-finite state, MuJoCo reset, runaway velocity) or \"error\" "
           "(a bad case)", kind="text", aggregate="none", group="case"),
    Metric("reason", "", "one line saying why a case diverged or errored (empty when ok)", kind="text",
           aggregate="none", group="case"),
    Metric("cog_height_m", "m", "mean height of the whole-body CoM above the local ground (along its normal)",
           title="mean CoG height"),
    Metric("giim_min_rad", "rad", "smallest gravito-inertial inclination margin (GIIM) over the scored samples",
           aggregate="min", title="min GIIM", deg_alias=True),
    Metric("giim_mean_rad", "rad", "mean GIIM over the scored samples", title="mean GIIM", deg_alias=True),
    Metric("giim_p5_rad", "rad", "5th percentile of the GIIM over the scored samples", aggregate="p5",
           title="p5 GIIM"),
    Metric("giam_min", "m/s^2", "smallest gravito-inertial acceleration margin (GIAM)", aggregate="min",
           title="min GIAM"),
    Metric("reward_mean", "rad", "mean of the paper's stability reward", title="mean reward"),
    Metric("base_contact", "", "the base or a drive housing touched the ground in a scored sample (the paper's "
           "failure)", kind="bool", aggregate="frac", title="base contact"),
    Metric("tumbled", "", "the base z axis tilted more than 60 deg from the ground normal at a recorded step",
           kind="bool", aggregate="frac", title="tumbled"),
    Metric("com_drift_m", "m", "largest in-plane CoM displacement from its position at settle_s: sliding, "
           "and also a lean under a compliant hold with the feet stuck (see slip_m for sliding alone)",
           title="CoM drift"),
    # ---- gait metrics (issue 14, section 5); over the samples with t >= settle_s
    Metric("giim_mean_per_s", "rad", "mean over the complete 1 s windows of each window's mean GIIM (the "
           "paper's Fig. 7 statistic)", title="mean GIIM (1 s windows)", group="gait"),
    Metric("giim_window_min_rad", "rad", "mean over the complete 2.7 s windows of each window's smallest GIIM "
           "(the paper's testbed statistic, Fig. 11; NaN below 2.7 s scored)", title="min GIIM (2.7 s windows)",
           group="gait"),
    Metric("giim_switch_dip_rad", "rad", "mean drop of the GIIM over a contact switch: mean GIIM in the 0.1 s "
           "before the switch minus the smallest GIIM within 0.1 s of it (NaN without switches)",
           title="GIIM dip at contact switches", group="gait"),
    Metric("cmd_lin_err_m_s", "m/s", "RMS error of the base's planar velocity against the commanded (vx, vy), "
           "base frame", title="linear command error (RMS)", group="gait"),
    Metric("cmd_yaw_err_rad_s", "rad/s", "RMS error of the base yaw rate against the commanded yaw rate",
           title="yaw command error (RMS)", group="gait"),
    Metric("progress_uphill_m", "m", "CoM displacement along the climb direction from settle_s to the end "
           "(plane: uphill; heightfield terrain: its +x climb axis)", title="uphill progress", group="gait"),
    Metric("progress_m_s", "m/s", "progress_uphill_m divided by the scored time", title="uphill speed",
           group="gait"),
    *_contact_fracs(),
    Metric("switches_per_s", "1/s", "foot and knee contact changes (touch-down or lift-off, all legs) per "
           "second", title="contact switches per second", group="gait"),
    Metric("slip_m", "m", "largest distance a foot or knee wheel slid along the ground while in contact "
           "(tangential velocity of its material point at the contact centroid, integrated); CoM motion and "
           "rolling do not count. Needs the per-limb contact sensors: closed loop, traces, or held postures "
           "with limb_contacts (NaN otherwise)", title="foot/wheel slip", group="gait"),
    Metric("cost_of_transport", "-", "sum over joints of abs(tau qdot), time-averaged, over m g v (v: mean "
           "planar CoM speed; NaN when v < 1 cm/s)", title="cost of transport", group="gait"),
    Metric("torque_sat_frac", "-", "fraction of the scored samples with a joint torque at its actuator limit",
           title="torque saturation fraction", group="gait"),
    Metric("peak_knee_force_n", "N", "largest normal contact force on a knee wheel", aggregate="max",
           title="peak knee contact force", group="gait"),
)
"""Every per-case metric, in column order."""

LEGACY_COLUMNS: dict[str, str] = {"slip_m": "com_drift_m", "contact_slip_m": "slip_m"}
"""Metrics renamed since stores were first written: old column -> the metric its value is now. Before
the rename ``slip_m`` held the CoM drift and ``contact_slip_m`` (when present) the contact slide."""


def upgrade_row(row: dict) -> dict:
    """A stored result row in today's metric names (:data:`LEGACY_COLUMNS`).

    A row written before the rename is an ``ok`` row without a ``com_drift_m`` value (today's engine
    fills it in every ok row): its ``slip_m`` moves to ``com_drift_m`` and its ``contact_slip_m`` (NaN
    if the store predates it) becomes ``slip_m``. Other rows come back as they are; the legacy key
    ``contact_slip_m`` is dropped from every row."""
    out = dict(row)
    legacy = out.pop("contact_slip_m", None)
    drift = out.get("com_drift_m")
    if out.get("status") == "ok" and (drift is None or (isinstance(drift, float) and math.isnan(drift))):
        out["com_drift_m"] = out.get("slip_m", math.nan)
        out["slip_m"] = math.nan if legacy is None else legacy
    return out


BY_NAME: dict[str, Metric] = {m.name: m for m in METRICS}
VALUE_METRICS: tuple[Metric, ...] = tuple(m for m in METRICS if m.kind != "text")
"""The numeric and boolean metrics (what the scorer computes)."""


def metric(name: str) -> Metric:
    """The registered metric called ``name`` (KeyError naming the valid ones otherwise)."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown metric {name!r}; registered: {', '.join(BY_NAME)}") from None


def clean_value(m: Metric, value, ok: bool = True):
    """A metric value as stored: float (NaN when missing) / bool (None when missing or not ok) / str."""
    if m.kind == "text":
        return "" if value is None else str(value)
    if m.kind == "bool":
        return None if value is None or not ok else bool(value)
    if value is None:
        return math.nan
    return float(value)


def aggregate(m: Metric, values: Iterable) -> float:
    """Summary of one metric over cases, by its :attr:`Metric.aggregate` (NaN when no finite value)."""
    if m.aggregate == "none":
        return math.nan
    if m.aggregate == "frac":
        v = [bool(x) for x in values if x is not None]
        return (sum(v) / len(v)) if v else math.nan
    v = np.asarray([math.nan if x is None else x for x in values], float)
    v = v[np.isfinite(v)]
    if not len(v):
        return math.nan
    if m.aggregate == "mean":
        return float(v.mean())
    if m.aggregate == "min":
        return float(v.min())
    if m.aggregate == "max":
        return float(v.max())
    return float(np.percentile(v, 5))


def metrics_markdown() -> str:
    """The metric table of studies/README.md (between its ``metrics:start/end`` markers)."""
    lines = ["| metric | unit | kind | study summary | meaning |", "| --- | --- | --- | --- | --- |"]
    for m in METRICS:
        unit = m.unit or "-"
        if m.display_unit != m.unit:
            unit += f" (shown in {m.display_unit})"
        lines.append(f"| `{m.name}` | {unit} | {m.kind} | {m.aggregate} | {m.doc} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(metrics_markdown())
