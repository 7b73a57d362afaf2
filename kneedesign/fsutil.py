"""Atomic file and folder writes, temporaries named after their process, and verified folders.

- Writes go to a temporary path beside the target and are renamed into place.
- Every temporary is named ``.<target>.tmp-<pid>-<host>-<random>`` (``.old-`` for a folder moved aside
  before deletion), so the next run can remove the temporaries of processes that died (SIGKILL) and
  never touches those of live processes or of other machines (`clean_stale_temps`).
- A verified folder carries a manifest of its files' sizes and SHA-256 hashes, written last
  (`write_manifest`); `read_verified_tree` reads it through one open folder descriptor and checks every
  file, so a reader gets the whole folder as it was published or a `DamagedTree`, never a mix.
- The checks of user paths run before anything is read or written (`read_text_input`, `check_out_path`).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import socket
import stat
import tempfile
import threading
import uuid
from pathlib import Path

from .errors import InputFileError, ParameterError

#: Short hash of this machine's name in temporaries (a shared folder may be written from several hosts).
HOST_TAG = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
#: a temporary's name; the suffix (``.tmp``, or ``.tmp.npz`` for writers that add or need an extension) is optional
_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)-(?P<pid>\d+)-(?P<host>[0-9a-f]{8})-[A-Za-z0-9_]+"
                      r"(\.tmp(\.[A-Za-z0-9]+)?)?$")


#: CPython 3.11 keeps the AST constructor's recursion depth in interpreter-wide state (gh-106905), and numpy parses
#: every .npy header of an .npz with ast.literal_eval: two threads reading .npz files at once (the load check's two
#: parts, the decomposition's cache writers) can get a spurious "SystemError: AST constructor recursion depth
#: mismatch" (seen in tests/test_decompose_hulls.py's concurrent writers, Python 3.11.7). `open_npz` holds this.
_NPZ_LOCK = threading.RLock()


@contextlib.contextmanager
def open_npz(path):
    """``np.load(path, allow_pickle=False)`` as a context manager, one thread of the process at a time (see
    _NPZ_LOCK): read what you need inside the ``with``; its members are parsed when indexed."""
    import numpy as np  # lazy: +0.07-0.17 s on import (min of 3: 0.07, load 2); fsutil needs none elsewhere

    with _NPZ_LOCK, np.load(path, allow_pickle=False) as z:
        yield z


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str) -> None:
    """mkstemp makes 0600 files; give them the usual mode (0666 minus the umask)."""
    os.chmod(tmp, 0o666 & ~_umask())


def temp_prefix(name: str, kind: str = "tmp") -> str:
    """Prefix of a temporary beside a file or folder called `name`, owned by this process."""
    return f".{name}.{kind}-{os.getpid()}-{HOST_TAG}-"


def is_temp_name(name: str) -> bool:
    """True for the name of a temporary this module makes (of any process)."""
    return _TEMP_RE.match(name) is not None


def write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=temp_prefix(path.name), suffix=".tmp")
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


def temp_file_beside(path: Path, suffix: str = ".tmp") -> Path:
    """A fresh, closed, empty temporary file next to `path` (for writers that want a file name).

    `suffix` is ``.tmp`` or ``.tmp.<ext>`` for writers that pick the format from the name or append an
    extension (``np.savez`` adds ``.npz`` to a name without it).
    """
    if not re.fullmatch(r"\.tmp(\.[A-Za-z0-9]+)?", suffix):
        raise ValueError(f"temporary suffix {suffix!r}: must be '.tmp' or '.tmp.<ext>'")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=temp_prefix(path.name), suffix=suffix)
    os.close(fd)
    _publish(tmp)
    return Path(tmp)


@contextlib.contextmanager
def replacing(path: Path, suffix: str = ".tmp"):
    """Write a file through a name: yields a temporary beside `path` (see `temp_file_beside`) for the
    caller's writer; it is renamed onto `path` when the block ends, and removed if the block raises."""
    tmp = temp_file_beside(path, suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def link_file(src: Path, dst: Path) -> None:
    """Make `dst` the file `src` (one the caller wrote): a hard link beside `dst` renamed onto it, atomic and
    without a copy; a copy where the file system has no links. A temporary left by a killed process is a
    `clean_stale_temps` name."""
    dst = Path(dst)
    tmp = dst.with_name(temp_prefix(dst.name) + secrets.token_hex(4))
    try:
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)
        os.replace(tmp, dst)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def temp_dir_beside(path: Path) -> Path:
    """A fresh temporary folder next to `path` (same file system, so a rename is atomic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=temp_prefix(path.name)))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700 folders
    return tmp


def _aside(path: Path) -> Path:
    """A fresh name beside `path` to move it to before deleting it (a `clean_stale_temps` name)."""
    return path.with_name(temp_prefix(path.name, "old") + secrets.token_hex(4))


def replace_dir(src: Path, dst: Path) -> None:
    """Move the finished folder `src` to `dst`, replacing an older `dst` as late as possible."""
    src, dst = Path(src), Path(dst)
    old = None
    if dst.is_dir() and not dst.is_symlink() and _exchange(src, dst):  # one atomic step where possible
        _remove(src)
        return
    if dst.exists():
        old = _aside(dst)
        os.replace(dst, old)
    try:
        os.replace(src, dst)
    except BaseException:
        if old is not None:
            os.replace(old, dst)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _exchange(a: Path, b: Path) -> bool:
    """Swap the names `a` and `b` in one atomic step (Linux renameat2 RENAME_EXCHANGE); False where the
    system or the file system cannot."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def publish_dir(src: Path, dst: Path, keep_existing=None) -> bool:
    """Give the complete folder `src` the name `dst` atomically: a reader sees the old or the new folder.

    When `dst` already exists, `keep_existing(dst)` decides: True keeps it and removes `src` (another
    process published first); otherwise the two are swapped in one step (or, where the system cannot,
    the old one is renamed aside first: then a reader may briefly find no `dst`, never a half one) and
    the old one is deleted. Returns True when `src` was published.
    """
    src, dst = Path(src), Path(dst)
    for _ in range(3):
        try:
            os.rename(src, dst)  # fails on an existing non-empty folder instead of merging into it
            return True
        except OSError as e:
            if e.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.EISDIR, errno.ENOTDIR):
                raise
        if keep_existing is not None and keep_existing(dst):
            shutil.rmtree(src, ignore_errors=True)
            return False
        try:
            if _exchange(src, dst):
                _remove(src)  # now the old folder
                return True
        except FileNotFoundError:
            continue  # someone else moved it meanwhile: try again
        old = _aside(dst)
        try:
            os.rename(dst, old)
        except FileNotFoundError:
            continue
        _remove(old)
    shutil.rmtree(src, ignore_errors=True)
    return False


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


# ----------------------------------------------------------------------------- stale temporaries
def pid_alive(pid: int) -> bool:
    """Whether process `pid` runs on this machine (a zombie counts as dead)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat[stat.rindex(")") + 2] != "Z"
    except (OSError, ValueError, IndexError):
        return True


def clean_stale_temps(folder: Path) -> list[Path]:
    """Remove the temporaries (`temp_prefix` names) in `folder` left by dead processes of this machine.

    Only names this module makes are considered; those of live processes and of other hosts stay.
    Returns what was removed.
    """
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        m = _TEMP_RE.match(e.name)
        if m is None or m["host"] != HOST_TAG:
            continue
        pid = int(m["pid"])
        if pid == os.getpid() or pid_alive(pid):
            continue
        _remove(Path(e.path))
        removed.append(Path(e.path))
    return removed


# ----------------------------------------------------------------------------- verified folders
class DamagedTree(Exception):
    """A verified folder is missing its manifest or a file differs from it (one-line reason)."""


def file_digest(data: bytes) -> dict:
    return {"size_bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def tree_files(folder: Path, skip: tuple[str, ...] = (), empty_dirs: bool = False) -> list[str]:
    """Every file below `folder` (posix paths relative to it, sorted). Symbolic links are listed as
    entries and never followed; temporaries and the names in `skip` are left out; with `empty_dirs`,
    empty folders are listed too, with a trailing '/'."""
    folder = Path(folder)
    out = []
    for root, dirs, files in os.walk(folder):
        base = Path(root)
        links = [d for d in dirs if (base / d).is_symlink()]
        dirs[:] = [d for d in dirs if not is_temp_name(d) and d not in links]
        for f in files + links:
            rel = (base / f).relative_to(folder).as_posix()
            if not is_temp_name(f) and rel not in skip:
                out.append(rel)
        if empty_dirs and not files and not dirs and not links and base != folder:
            out.append(base.relative_to(folder).as_posix() + "/")
    return sorted(out)


def write_manifest(folder: Path, name: str, extra: dict | None = None) -> dict:
    """Write `folder/name`: sizes and hashes of every file in `folder` (call it last)."""
    folder = Path(folder)
    files = {rel: file_digest((folder / rel).read_bytes()) for rel in tree_files(folder, skip=(name,))}
    man = {**(extra or {}), "files": files}
    write_text(folder / name, json.dumps(man, indent=1, sort_keys=True) + "\n")
    return man


def _read_at(dir_fd: int, rel: str) -> bytes:
    fd = os.open(rel, os.O_RDONLY | os.O_NOFOLLOW, dir_fd=dir_fd)
    try:
        with os.fdopen(fd, "rb") as fh:
            fd = -1
            return fh.read()
    finally:
        if fd >= 0:
            os.close(fd)


def _safe_rel(rel: str) -> bool:
    p = Path(rel)
    return bool(rel) and not p.is_absolute() and ".." not in p.parts


def read_verified_tree(folder: Path, name: str) -> tuple[dict, dict[str, bytes]]:
    """(manifest, {relative path: bytes}) of a verified folder, read through one folder descriptor.

    Raises FileNotFoundError when `folder` does not exist and DamagedTree when its manifest is missing
    or unreadable or a file is missing or differs from its size or hash. A folder replaced while it is
    read (renamed aside, then deleted) is read again from its new version.
    """
    folder = Path(folder)
    for attempt in range(3):
        dir_fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            try:
                man = json.loads(_read_at(dir_fd, name))
                files = man["files"]
                if not isinstance(files, dict) or not all(isinstance(k, str) and _safe_rel(k) for k in files):
                    raise ValueError("bad file list")
            except FileNotFoundError:
                if attempt < 2 and _replaced(folder, dir_fd):
                    continue
                raise DamagedTree(f"no {name}") from None
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise DamagedTree(f"{name} unreadable ({type(e).__name__})") from None
            data, vanished = {}, False
            for rel, want in files.items():
                try:
                    b = _read_at(dir_fd, rel)
                except FileNotFoundError:
                    vanished = True
                    break
                except OSError as e:
                    raise DamagedTree(f"{rel}: {e.strerror or type(e).__name__}") from None
                got = file_digest(b)
                if not isinstance(want, dict) or got["size_bytes"] != want.get("size_bytes"):
                    raise DamagedTree(f"{rel}: {got['size_bytes']} bytes, {name} says "
                                      f"{want.get('size_bytes') if isinstance(want, dict) else '?'}")
                if got["sha256"] != want.get("sha256"):
                    raise DamagedTree(f"{rel}: content differs from its hash in {name}")
                data[rel] = b
            if vanished:
                if attempt < 2 and _replaced(folder, dir_fd):
                    continue
                raise DamagedTree(f"{rel}: missing")
            return man, data
        finally:
            os.close(dir_fd)
    raise DamagedTree("replaced repeatedly while being read")  # pragma: no cover - three replacements in a row


def _replaced(folder: Path, dir_fd: int) -> bool:
    """True when `folder` now names another folder than the open `dir_fd` (it was replaced)."""
    try:
        a, b = os.stat(folder), os.fstat(dir_fd)
    except OSError:
        return True
    return (a.st_dev, a.st_ino) != (b.st_dev, b.st_ino)


def write_tree(folder: Path, data: dict[str, bytes]) -> None:
    """Write files {relative path: bytes} into the (private, fresh) folder `folder`."""
    folder = Path(folder)
    for rel, b in data.items():
        p = folder / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        with open(p, "wb") as fh:
            fh.write(b)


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
