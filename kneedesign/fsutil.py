"""Atomic file and folder writes (write to a temporary path, then rename), and the checks of user paths
that run before anything is read or written (`read_text_input`, `check_out_path`)."""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
import uuid
from pathlib import Path

from .errors import InputFileError, ParameterError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str) -> None:
    """mkstemp makes 0600 files; give them the usual mode (0666 minus the umask)."""
    os.chmod(tmp, 0o666 & ~_umask())


def write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        _publish(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    """Atomic text write (UTF-8), as `write_bytes`."""
    write_bytes(path, text.encode("utf-8"))


def temp_dir_beside(path: Path) -> Path:
    """A fresh temporary folder next to `path` (same file system, so a rename is atomic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.tmp-"))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700 folders
    return tmp


def replace_dir(src: Path, dst: Path) -> None:
    """Move the finished folder `src` to `dst`, replacing an older `dst` as late as possible."""
    src, dst = Path(src), Path(dst)
    old = None
    if dst.exists():
        old = dst.with_name(f".{dst.name}.old-{os.getpid()}")
        os.replace(dst, old)
    try:
        os.replace(src, dst)
    except BaseException:
        if old is not None:
            os.replace(old, dst)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def copy_tree_atomic(src: Path, dst: Path) -> None:
    tmp = temp_dir_beside(dst)
    try:
        shutil.copytree(src, tmp, dirs_exist_ok=True)
        replace_dir(tmp, dst)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# --------------------------------------------------------------------------------- user paths
def read_text_input(path: Path, what: str = "file") -> str:
    """The UTF-8 text of an input file (a leading BOM is dropped); one-line InputFileError otherwise.

    Refused: a missing path, a folder or another non-regular file (a FIFO would block), a file the
    process may not read, and bytes that are not UTF-8. `what` names the file in messages.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if stat.S_ISDIR(mode):
            raise InputFileError(f"{path}: is a folder, expected a {what}")
        if not stat.S_ISREG(mode):
            raise InputFileError(f"{path}: not a regular file, expected a {what}")
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(f"{path}: {what} not found") from None
    except OSError as e:
        raise InputFileError(f"{path}: cannot read ({e.strerror or e})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputFileError(f"{path}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start}); "
                             f"expected a {what}") from None


def check_out_path(path: Path, option: str = "--out", kind: str = "dir", replaced: bool = False) -> Path:
    """Refuse an output path that cannot be written, before anything is written (ParameterError).

    Refused: a path below a file; a folder (`kind="dir"`) that exists as a file, or a file
    (`kind="file"`) that exists as a folder; a folder that is `replaced` as a whole (a build, an
    export) when it is the working directory or holds it (`.`, `..`, `/`); and a path whose nearest
    existing folder cannot be written in.

    Writability is probed by creating and removing an empty folder there, not with `os.access`: as
    root, `os.access` and the kernel ignore permission bits (a folder without write permission *is*
    writable for root, so it is written, as by any other tool run as root), while a read-only file
    system refuses root too, and only a real attempt tells the two apart.
    """
    path = Path(path)
    if kind not in ("dir", "file"):
        raise ValueError(f"kind={kind!r}: 'dir' or 'file'")
    if path.exists():
        if kind == "dir" and not path.is_dir():
            raise ParameterError(f"{option} {path}: exists and is not a folder")
        if kind == "file" and path.is_dir():
            raise ParameterError(f"{option} {path}: is a folder, expected a file name")
    if kind == "dir" and replaced:
        res, cwd = path.resolve(), Path.cwd().resolve()
        if path.name in ("", ".", "..") or res == cwd or res in cwd.parents:
            raise ParameterError(f"{option} {path}: is the working directory or holds it; the output folder "
                                 f"is replaced as a whole, so name a folder inside it (e.g. {option} build/mine)")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        if os.path.lexists(parent):
            raise ParameterError(f"{option} {path}: {parent} is a broken link")
        parent = parent.parent
    if not parent.is_dir():
        raise ParameterError(f"{option} {path}: {parent} is a file, not a folder")
    probe = parent / f".kneedesign-probe-{uuid.uuid4().hex[:12]}"
    try:
        os.mkdir(probe)
    except OSError as e:
        raise ParameterError(f"{option} {path}: cannot write in {parent} ({e.strerror or e})") from None
    os.rmdir(probe)
    return path
