"""Joint-load logs: one frozen `LoadLog` from CSV, NPZ or ROS bags, and an atomic CSV writer.

Column convention (CSV and NPZ keys): ``time_s``; for each leg L in LF, RF, LH, RH and joint J in HAA, HFE, KFE
``{L}_{J}_pos_rad`` and ``{L}_{J}_tau_Nm``; optional contact forces in the world frame
``{L}_knee_force_{x,y,z}_N`` and ``{L}_foot_force_{x,y,z}_N`` (all twelve of a kind or none), and the
optional base orientation ``base_quat_{w,x,y,z}`` (world <- base, used to turn world-frame contact forces
into the legs; without it the base is taken as level). Extra columns are ignored. Arrays are ordered
(T, leg, joint) with legs LF, RF, LH, RH and joints HAA, HFE, KFE. CSV files are UTF-8, with or without
a byte-order mark; lines starting with ``#`` before the header row are notes (``LoadLog.notes``, e.g. the
settle time ``kneedesign record`` left out), kept on a write/read round trip. Joint angles beyond `JOINT_ANGLE_LIMIT_RAD` are refused (degrees in a `_rad` column).
"""

from __future__ import annotations

import csv
import io
import math
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputFileError, ParameterError
from ..fsutil import open_npz, read_text_input, replacing
from ..names import JOINT_NAMES, JOINTS, LEGS
from ..tolerances import ROUNDING_REL
AXES: tuple[str, ...] = ("x", "y", "z")
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
SUPPORTED = (".csv", ".npz") + BAG_SUFFIXES

POS_COLUMNS = tuple(f"{n}_pos_rad" for n in JOINT_NAMES)
TAU_COLUMNS = tuple(f"{n}_tau_Nm" for n in JOINT_NAMES)
KNEE_COLUMNS = tuple(f"{leg}_knee_force_{a}_N" for leg in LEGS for a in AXES)
FOOT_COLUMNS = tuple(f"{leg}_foot_force_{a}_N" for leg in LEGS for a in AXES)
BASE_COLUMNS = ("base_quat_w", "base_quat_x", "base_quat_y", "base_quat_z")
REQUIRED_COLUMNS = ("time_s",) + POS_COLUMNS + TAU_COLUMNS
#: |angle| a joint can reach [rad]. HAA: ANYmal C's stops (anymal.urdf <limit>: LF/LH [-0.72, 0.49],
#: RF/RH [-0.49, 0.72]), taken as +-0.72 on every leg. HFE and KFE: the URDF's +-3 pi is no stop, but a
#: leg does not turn more than a full turn (cables). A larger `_rad` value is most likely in degrees.
JOINT_ANGLE_LIMIT_RAD = {"HAA": 0.72, "HFE": 2 * math.pi, "KFE": 2 * math.pi}
#: slack on those limits: a simulated joint pressed against its stop reads slightly beyond it
JOINT_LIMIT_SLACK_RAD = 0.02


def _as_leg_array(value, n: int, what: str) -> np.ndarray:
    """(T,4,3) float array from an array or a mapping (joint name -> (T,) for angles and torques,
    leg -> (T,3) for forces)."""
    if isinstance(value, Mapping):
        if what in ("pos_rad", "tau_Nm"):
            missing = [j for j in JOINT_NAMES if j not in value]
            if missing:
                raise ParameterError(f"LoadLog.{what}: missing joint {missing[0]!r}")
            arr = np.stack([np.asarray(value[j], float) for j in JOINT_NAMES], axis=-1).reshape(-1, 4, 3)
        else:
            missing = [leg for leg in LEGS if leg not in value]
            if missing:
                raise ParameterError(f"LoadLog.{what}: missing leg {missing[0]!r}")
            arr = np.stack([np.asarray(value[leg], float) for leg in LEGS], axis=1)
    else:
        arr = np.array(value, float)
    if arr.shape != (n, 4, 3):
        raise ParameterError(f"LoadLog.{what}: shape {arr.shape}, expected ({n}, 4, 3)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class LoadLog:
    """Recorded joint loads of the four legs.

    Attributes:
        time_s: (T,) sample times [s], strictly increasing.
        pos_rad: (T, 4, 3) joint angles [rad], legs LF, RF, LH, RH x joints HAA, HFE, KFE (or a mapping
            joint name -> (T,)).
        tau_Nm: (T, 4, 3) joint torques [N m], same layout.
        knee_force_N: optional (T, 4, 3) ground contact force on each knee wheel, world frame [N].
        foot_force_N: optional (T, 4, 3) ground contact force on each foot, world frame [N].
        base_quat_wxyz: optional (T, 4) unit quaternion world <- base (w, x, y, z).
        source: where the log came from (file name), for messages.
        notes: lines about the log (the CSV's ``#`` lines before its header), e.g. what was left out.
    """

    time_s: np.ndarray
    pos_rad: np.ndarray
    tau_Nm: np.ndarray
    knee_force_N: np.ndarray | None = None
    foot_force_N: np.ndarray | None = None
    base_quat_wxyz: np.ndarray | None = None
    source: str = field(default="")
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        notes = (self.notes,) if isinstance(self.notes, str) else tuple(self.notes)
        if any("\n" in n or "\r" in n for n in notes):
            raise ParameterError("LoadLog.notes: one line per note (no line breaks)")
        object.__setattr__(self, "notes", tuple(str(n) for n in notes))
        t = np.array(self.time_s, float).reshape(-1)
        if t.size == 0:
            raise ParameterError("LoadLog.time_s: no samples")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("LoadLog.time_s: must be finite and strictly increasing")
        t.setflags(write=False)
        object.__setattr__(self, "time_s", t)
        n = t.size
        object.__setattr__(self, "pos_rad", _as_leg_array(self.pos_rad, n, "pos_rad"))
        object.__setattr__(self, "tau_Nm", _as_leg_array(self.tau_Nm, n, "tau_Nm"))
        for name in ("knee_force_N", "foot_force_N"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _as_leg_array(v, n, name))
        if self.base_quat_wxyz is not None:
            qt = np.array(self.base_quat_wxyz, float)
            if qt.shape != (n, 4):
                raise ParameterError(f"LoadLog.base_quat_wxyz: shape {qt.shape}, expected ({n}, 4)")
            norm = np.linalg.norm(qt, axis=1)
            if np.any(norm < 1e-9):
                raise ParameterError("LoadLog.base_quat_wxyz: zero quaternion")
            # renormalise only rows that are off unit length: dividing a unit quaternion by its own
            # norm moves it by an ulp, so a log would not survive a write/read round trip unchanged
            qt = qt / np.where(np.abs(norm - 1.0) > ROUNDING_REL, norm, 1.0)[:, None]
            qt.setflags(write=False)
            object.__setattr__(self, "base_quat_wxyz", qt)

    @property
    def n_samples(self) -> int:
        return int(self.time_s.size)

    def pos_dict(self) -> dict[str, np.ndarray]:
        """Joint name (``LF_HAA`` ...) -> (T,) angle [rad]."""
        flat = self.pos_rad.reshape(self.n_samples, 12)
        return {n: flat[:, i] for i, n in enumerate(JOINT_NAMES)}

    def tau_dict(self) -> dict[str, np.ndarray]:
        """Joint name (``LF_HAA`` ...) -> (T,) torque [N m]."""
        flat = self.tau_Nm.reshape(self.n_samples, 12)
        return {n: flat[:, i] for i, n in enumerate(JOINT_NAMES)}

    def scaled(self, factor: float) -> "LoadLog":
        """The same log with every load (torques and contact forces) multiplied by `factor`."""
        f = float(factor)
        return LoadLog(
            self.time_s,
            self.pos_rad,
            self.tau_Nm * f,
            None if self.knee_force_N is None else self.knee_force_N * f,
            None if self.foot_force_N is None else self.foot_force_N * f,
            self.base_quat_wxyz,
            self.source,
            self.notes,
        )

    def columns(self) -> dict[str, np.ndarray]:
        """Column name -> (T,) values, in the CSV order."""
        n = self.n_samples
        out: dict[str, np.ndarray] = {"time_s": self.time_s}
        pos, tau = self.pos_rad.reshape(n, 12), self.tau_Nm.reshape(n, 12)
        for i, name in enumerate(JOINT_NAMES):
            out[f"{name}_pos_rad"] = pos[:, i]
            out[f"{name}_tau_Nm"] = tau[:, i]
        for cols, arr in ((KNEE_COLUMNS, self.knee_force_N), (FOOT_COLUMNS, self.foot_force_N)):
            if arr is not None:
                flat = arr.reshape(n, 12)
                for i, c in enumerate(cols):
                    out[c] = flat[:, i]
        if self.base_quat_wxyz is not None:
            for i, c in enumerate(BASE_COLUMNS):
                out[c] = self.base_quat_wxyz[:, i]
        return out


# ----------------------------------------------------------------------------------------------- readers


def _missing(path: Path, names: list[str], what: str = "column") -> InputFileError:
    more = f" (and {len(names) - 1} more)" if len(names) > 1 else ""
    return InputFileError(f"{path}: missing {what} {names[0]!r}{more}")


def _optional_group(path: Path, have, cols: tuple[str, ...], what: str = "column") -> bool:
    present = [c for c in cols if c in have]
    if not present:
        return False
    missing = [c for c in cols if c not in have]
    if missing:
        raise _missing(path, missing, what)
    return True


def _check_time(path: Path, t: np.ndarray, where) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputFileError(
            f"{path}: {where(i)}: time_s {float(t[i])!r} is not after the previous sample {float(t[i - 1])!r} (time must increase)"
        )


def _check_quat(path: Path, q: np.ndarray | None, where) -> None:
    if q is None:
        return
    bad = np.flatnonzero(np.abs(np.linalg.norm(q, axis=1) - 1.0) > 1e-3)
    if bad.size:
        i = int(bad[0])
        raise InputFileError(f"{path}: {where(i)}: base_quat_w/x/y/z is not a unit quaternion (norm "
                             f"{float(np.linalg.norm(q[i])):.6g})")


def _check_angles(path: Path, pos: np.ndarray, where, label) -> None:
    """Refuse joint angles (T, 4, 3) beyond `JOINT_ANGLE_LIMIT_RAD`, naming the column (`label(joint)`)."""
    limit = np.array([JOINT_ANGLE_LIMIT_RAD[j] for j in JOINTS]) + JOINT_LIMIT_SLACK_RAD
    over = np.abs(pos) > limit
    if not over.any():
        return
    flat = over.reshape(len(pos), 12)
    k = int(np.flatnonzero(flat.any(axis=0))[0])  # first offending column
    i = int(np.argmax(np.abs(pos.reshape(len(pos), 12)[:, k])))
    lim = limit[k % 3] - JOINT_LIMIT_SLACK_RAD
    raise InputFileError(
        f"{path}: {label(JOINT_NAMES[k])}: {float(pos.reshape(len(pos), 12)[i, k]):.6g} at {where(i)} is beyond "
        f"the joint's range, valid [-{lim:.4g}, {lim:.4g}] rad ({int(flat[:, k].sum())} of {len(pos)} samples; "
        "degrees in a _rad column?)")


def _build(path: Path, cols: Mapping[str, np.ndarray], knee: bool, foot: bool, base: bool,
           notes: tuple[str, ...] = ()) -> LoadLog:
    n = cols["time_s"].size
    stack = lambda names: np.stack([cols[c] for c in names], axis=-1).reshape(n, 4, 3)  # noqa: E731
    return LoadLog(
        time_s=cols["time_s"],
        pos_rad=stack(POS_COLUMNS),
        tau_Nm=stack(TAU_COLUMNS),
        knee_force_N=stack(KNEE_COLUMNS) if knee else None,
        foot_force_N=stack(FOOT_COLUMNS) if foot else None,
        base_quat_wxyz=np.stack([cols[c] for c in BASE_COLUMNS], axis=-1) if base else None,
        source=str(path),
        notes=notes,
    )


def _split_notes(text: str) -> tuple[tuple[str, ...], str, int]:
    """(notes, the rest of the text, lines taken off): the leading ``#`` lines of a CSV log."""
    notes: list[str] = []
    rest = text.lstrip("\ufeff")
    while rest.startswith("#"):
        line, _, rest = rest.partition("\n")
        notes.append(line[1:].strip().rstrip("\r"))
    return tuple(notes), rest, len(notes)


def read_csv(path: str | os.PathLike) -> LoadLog:
    """Read a CSV joint-load log (header row, comma separated, see module doc).

    Raises:
        InputFileError: unreadable or not UTF-8 text, missing column, non-numeric or non-finite value (file
            line and column), ragged row, no samples, time not strictly increasing (file line), or a
            joint angle beyond its range (column).
    """
    path = Path(path)
    notes, text, skip = _split_notes(read_text_input(path, "CSV load log"))
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None:
            raise InputFileError(f"{path}: empty file (expected a header row with 'time_s', ...)")
        header = [h.strip() for h in header]
        seen: set[str] = set()
        for h in header:
            if h in seen and h:
                raise InputFileError(f"{path}: line {skip + 1}: duplicate column {h!r}")
            seen.add(h)
        missing = [c for c in REQUIRED_COLUMNS if c not in seen]
        if missing:
            raise _missing(path, missing)
        knee = _optional_group(path, seen, KNEE_COLUMNS)
        foot = _optional_group(path, seen, FOOT_COLUMNS)
        base = _optional_group(path, seen, BASE_COLUMNS)
        wanted = (list(REQUIRED_COLUMNS) + (list(KNEE_COLUMNS) if knee else []) + (list(FOOT_COLUMNS) if foot else [])
                  + (list(BASE_COLUMNS) if base else []))
        index = [header.index(c) for c in wanted]
        rows: list[list[str]] = []
        lines: list[int] = []
        for row in reader:
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise InputFileError(
                    f"{path}: line {skip + reader.line_num}: {len(row)} fields, the header has {len(header)}"
                )
            rows.append([row[i] for i in index])
            lines.append(skip + reader.line_num)
    except csv.Error as err:
        raise InputFileError(f"{path}: line {skip + reader.line_num + 1}: not CSV text ({err})") from None
    if not rows:
        raise InputFileError(f"{path}: no data rows after the header")
    try:
        data = np.array(rows, dtype=float)
    except ValueError:
        data = None
    if data is None or not np.all(np.isfinite(data)):
        for r, row in enumerate(rows):
            for k, cell in enumerate(row):
                try:
                    ok = np.isfinite(float(cell))
                except ValueError:
                    ok = False
                if not ok:
                    raise InputFileError(
                        f"{path}: line {lines[r]}, column {index[k] + 1} ({wanted[k]!r}): "
                        f"non-numeric value {cell.strip()!r} (expected a finite number)"
                    )
    _check_time(path, data[:, 0], lambda i: f"line {lines[i]}")
    _check_quat(path, np.column_stack([data[:, wanted.index(c)] for c in BASE_COLUMNS]) if base else None,
                lambda i: f"line {lines[i]}")
    _check_angles(path, data[:, 1:13].reshape(-1, 4, 3), lambda i: f"line {lines[i]}",
                  lambda joint: f"column '{joint}_pos_rad'")
    return _build(path, {c: data[:, k] for k, c in enumerate(wanted)}, knee, foot, base, notes)


_ARRAY_KEYS = ("pos_rad", "tau_Nm", "knee_force_N", "foot_force_N", "base_quat_wxyz")


def read_npz(path: str | os.PathLike) -> LoadLog:
    """Read an NPZ log: either the CSV column names as 1-D arrays, or ``time_s`` plus (T,4,3) arrays
    ``pos_rad``, ``tau_Nm`` and optionally ``knee_force_N``, ``foot_force_N``.

    Raises:
        InputFileError: missing key, non-numeric or non-finite value (key and sample), wrong length,
            or time not strictly increasing (sample index).
    """
    path = Path(path)
    try:
        with open_npz(path) as z:
            raw = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as err:
        raise InputFileError(f"{path}: not a readable .npz file ({err})") from None
    if "time_s" not in raw:
        raise _missing(path, ["time_s"], "key")

    def numeric(key: str) -> np.ndarray:
        a = raw[key]
        if a.dtype.kind not in "fiu":
            raise InputFileError(f"{path}: key {key!r}: non-numeric values (dtype {a.dtype})")
        a = a.astype(float)
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            raise InputFileError(f"{path}: key {key!r}, sample {int(bad[0][0])}: non-finite value {a[tuple(bad[0])]!r}")
        return a

    t = numeric("time_s").reshape(-1)
    n = t.size
    if n == 0:
        raise InputFileError(f"{path}: key 'time_s' has no samples")
    if "pos_rad" in raw or "tau_Nm" in raw:
        missing = [k for k in ("pos_rad", "tau_Nm") if k not in raw]
        if missing:
            raise _missing(path, missing, "key")
        arrays = {}
        for k in _ARRAY_KEYS:
            if k in raw:
                a = numeric(k)
                want = (n, 4) if k == "base_quat_wxyz" else (n, 4, 3)
                if a.shape != want:
                    raise InputFileError(f"{path}: key {k!r}: shape {a.shape}, expected {want}")
                arrays[k] = a
        _check_time(path, t, lambda i: f"sample {i}")
        _check_quat(path, arrays.get("base_quat_wxyz"), lambda i: f"sample {i}")
        _check_angles(path, arrays["pos_rad"], lambda i: f"sample {i}", lambda joint: f"key 'pos_rad' ({joint})")
        return LoadLog(t, source=str(path), **arrays)
    missing = [c for c in REQUIRED_COLUMNS if c not in raw]
    if missing:
        raise _missing(path, missing, "key")
    knee = _optional_group(path, raw, KNEE_COLUMNS, "key")
    foot = _optional_group(path, raw, FOOT_COLUMNS, "key")
    base = _optional_group(path, raw, BASE_COLUMNS, "key")
    cols = {"time_s": t}
    for c in (REQUIRED_COLUMNS[1:] + (KNEE_COLUMNS if knee else ()) + (FOOT_COLUMNS if foot else ())
              + (BASE_COLUMNS if base else ())):
        a = numeric(c).reshape(-1)
        if a.size != n:
            raise InputFileError(f"{path}: key {c!r}: {a.size} samples, 'time_s' has {n}")
        cols[c] = a
    _check_time(path, t, lambda i: f"sample {i}")
    _check_quat(path, np.column_stack([cols[c] for c in BASE_COLUMNS]) if base else None, lambda i: f"sample {i}")
    _check_angles(path, np.stack([cols[c] for c in POS_COLUMNS], axis=-1).reshape(-1, 4, 3),
                  lambda i: f"sample {i}", lambda joint: f"key '{joint}_pos_rad'")
    return _build(path, cols, knee, foot, base)


def read_bag(path: str | os.PathLike, topic: str = "/joint_states") -> LoadLog:
    """Read `sensor_msgs/JointState` messages on `topic` from a ROS 1 (.bag) or ROS 2 (.db3, .mcap or bag
    directory) recording. Joint names are ANYmal's (``LF_HAA`` ...); other joints are ignored.

    ``time_s`` is the header stamp (the bag receive time when the stamp is zero) minus the first one, so a
    log starts at 0 s. No contact forces are read from bags.

    Raises:
        InputFileError: unreadable bag, topic absent (lists the topics present), wrong message type, a
            message without one of the twelve joints or without efforts, or stamps going backwards.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise InputFileError(f"{path}: file not found")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as err:  # rosbags raises several unrelated classes for corrupt input
        raise InputFileError(f"{path}: not a readable ROS bag ({' '.join(map(str, err.args)) or type(err).__name__})") from None
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            topics = sorted({f"{c.topic} [{c.msgtype}]" for c in reader.connections})
            raise InputFileError(f"{path}: no topic {topic!r}; the bag has: {', '.join(topics) or 'no topics'}")
        wrong = [c.msgtype for c in conns if c.msgtype != "sensor_msgs/msg/JointState"]
        if wrong:
            raise InputFileError(f"{path}: topic {topic!r} carries {wrong[0]}, expected sensor_msgs/msg/JointState")
        times, pos, tau = [], [], []
        for k, (conn, t_ns, raw) in enumerate(reader.messages(connections=conns)):
            msg = reader.deserialize(raw, conn.msgtype)
            names = list(msg.name)
            where = {n: i for i, n in enumerate(names)}
            missing = [n for n in JOINT_NAMES if n not in where]
            if missing:
                raise InputFileError(f"{path}: topic {topic!r}, message {k}: no joint {missing[0]!r} in name[]")
            p, e = np.asarray(msg.position, float), np.asarray(msg.effort, float)
            if p.size != len(names) or e.size != len(names):
                raise InputFileError(
                    f"{path}: topic {topic!r}, message {k}: position/effort lengths {p.size}/{e.size}, "
                    f"name has {len(names)}"
                )
            idx = [where[n] for n in JOINT_NAMES]
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            times.append(stamp if stamp > 0 else 1e-9 * t_ns)
            pos.append(p[idx])
            tau.append(e[idx])
    finally:
        reader.close()
    if not times:
        raise InputFileError(f"{path}: topic {topic!r} has no messages")
    t = np.asarray(times) - times[0]
    pos_a, tau_a = np.asarray(pos), np.asarray(tau)
    for name, arr in (("position", pos_a), ("effort", tau_a)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            raise InputFileError(f"{path}: topic {topic!r}, message {int(bad[0][0])}: non-finite {name}")
    _check_time(path, t, lambda i: f"topic {topic!r}, message {i}")
    n = t.size
    _check_angles(path, pos_a.reshape(n, 4, 3), lambda i: f"message {i}",
                  lambda joint: f"topic {topic!r}, joint {joint!r} position")
    return LoadLog(t, pos_a.reshape(n, 4, 3), tau_a.reshape(n, 4, 3), source=str(path))


def read_log(path: str | os.PathLike, topic: str = "/joint_states") -> LoadLog:
    """Read a log, dispatching on the suffix (.csv, .npz, .bag, .db3, .mcap, or a ROS 2 bag directory)."""
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return read_bag(path, topic)
        raise InputFileError(f"{path}: a directory that is not a ROS 2 bag (no metadata.yaml)")
    if not path.exists():
        raise InputFileError(f"{path}: file not found")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_csv(path)
    if suffix == ".npz":
        return read_npz(path)
    if suffix in BAG_SUFFIXES:
        return read_bag(path, topic)
    raise InputFileError(f"{path}: unknown log format {suffix!r}; supported: {', '.join(SUPPORTED)}")


# ----------------------------------------------------------------------------------------------- writer


def write_csv(log: LoadLog, path: str | os.PathLike) -> Path:
    """Write `log` as CSV (its notes as ``#`` lines, then columns in the conventional order, 17 significant
    digits) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = log.columns()
    data = np.column_stack(list(cols.values()))
    with replacing(path) as tmp:
        with open(tmp, "w", newline="") as f:
            f.writelines(f"# {n}\n" for n in log.notes)
            f.write(",".join(cols) + "\n")
            np.savetxt(f, data, fmt="%.17g", delimiter=",")
    return path
