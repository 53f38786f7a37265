"""Files the host writes, opened so that nothing already on disk is lost by
mistake or by someone else's design:

- an output that is one of the inputs (the same path, a symbolic link to
  it, a hard link of it) is refused before anything is opened;
- two outputs that are one file are refused (`cbla log -o x.log --jsonl x.log`);
- a name that is a symbolic link is never written through (O_NOFOLLOW), and
  a regular file with other hard links is not truncated: a link planted in
  an output folder cannot make the host overwrite its target;
- SQLite opens its database by name, so the file is opened here first
  (O_NOFOLLOW, checked on the open descriptor) and the connection is kept
  only if SQLite opened that very file (open_sqlite): a link put in its
  place between the check and SQLite's open is refused, not followed.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import stat
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from cbla.errors import OutputFileError, SameFileError


def same_file(a: Path, b: Path) -> bool:
    """True when `a` and `b` name one file: the same path once symbolic links
    are resolved, or two hard links of one inode. A path that does not exist
    yet is the same as another only by its resolved name."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def check_distinct(inputs: Sequence[tuple[str, Path]], outputs: Sequence[tuple[str, Path]]) -> None:
    """SameFileError when an output is one of the inputs or two outputs are one file."""
    for out_name, out in outputs:
        for in_name, src in inputs:
            if same_file(src, out):
                raise SameFileError(
                    f"{out_name} {out} is the {in_name} {src}: writing it would destroy what is being read "
                    "(name another output file)"
                )
    for i, (name_a, a) in enumerate(outputs):
        for name_b, b in outputs[i + 1 :]:
            if same_file(a, b):
                raise SameFileError(f"{name_a} {a} and {name_b} {b} are the same file: each needs its own")


def _refuse_links(path: Path, st: os.stat_result) -> None:
    if stat.S_ISLNK(st.st_mode):
        raise OutputFileError(f"{path} is a symbolic link: not written through it (remove it or name another file)")
    if stat.S_ISREG(st.st_mode) and st.st_nlink > 1:
        raise OutputFileError(
            f"{path} has {st.st_nlink} hard links: not overwritten, that would change the other names too "
            "(remove it or name another file)"
        )


def check_writable_name(path: Path) -> None:
    """Refuse a symbolic link or a multiply linked file at `path` now: a
    courtesy check only, the name can change right after (open_output and
    open_sqlite check the file they opened)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as e:
        raise OutputFileError(f"cannot create {path}: {e.strerror or e}") from None
    _refuse_links(path, st)


def make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputFileError(f"cannot create {path}: {e.strerror or e}") from None


def _open_nofollow(path: Path, flags: int) -> tuple[int, os.stat_result]:
    """`path` opened with `flags`, never through a symbolic link, and checked
    on the open descriptor: one name of a regular file (or a character
    device, a pipe); the descriptor and its fstat."""
    make_parent(path)
    flags |= os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as e:
        if os.path.islink(path):
            _refuse_links(path, os.lstat(path))
        raise OutputFileError(f"cannot create {path}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        _refuse_links(path, st)
        if not stat.S_ISREG(st.st_mode) and not stat.S_ISCHR(st.st_mode) and not stat.S_ISFIFO(st.st_mode):
            raise OutputFileError(f"cannot create {path}: not a regular file")
    except BaseException:
        os.close(fd)
        raise
    return fd, st


def open_output(path: Path, binary: bool = False) -> IO:
    """`path` opened for writing from its start, never through a symbolic
    link and never truncating a file that has other hard links; OutputFileError
    (exit 7) with the reason when it cannot be."""
    fd, st = _open_nofollow(path, os.O_WRONLY)
    try:
        if stat.S_ISREG(st.st_mode):
            os.ftruncate(fd, 0)
        if binary:
            return os.fdopen(fd, "wb")
        return os.fdopen(fd, "w", encoding="utf-8", newline="")
    except BaseException:
        os.close(fd)
        raise


@contextlib.contextmanager
def replaced_atomically(
    path: Path, binary: bool = False, keep_partial: bool = True, refuse_links: bool = False
) -> Iterator[IO]:
    """A file written under a temporary name in `path`'s folder and renamed
    over `path` when the block ends. A block that raises before writing
    anything leaves `path` as it was; one that raises after writing keeps
    what was written (records: `cbla decode`) unless `keep_partial` is
    False (an image, whose first half is no image): then `path` keeps its
    old content and the temporary file is removed. rename() replaces the
    name itself, so a symbolic link there is replaced, never followed; with
    `refuse_links` a symbolic link or a file with other hard links at
    `path` is refused up front instead, as open_output refuses them (one
    planted later is still only replaced)."""
    make_parent(path)
    if os.path.isdir(path):
        raise OutputFileError(f"cannot create {path}: is a folder")
    if refuse_links:
        check_writable_name(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    except OSError as e:
        raise OutputFileError(f"cannot create {path}: {e.strerror or e}") from None
    f = os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8", newline="")
    keep = False
    try:
        try:
            yield f
            keep = True
        except BaseException:
            keep = keep_partial and f.tell() > 0
            raise
        finally:
            try:
                f.close()
                if keep:
                    os.chmod(tmp, 0o644)
                    os.replace(tmp, path)
            except OSError as e:
                keep = False
                raise OutputFileError(f"cannot write {path}: {e.strerror or e}") from None
    finally:
        if not keep:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _descriptors_on(st: os.stat_result) -> int:
    """How many of this process's open descriptors are on the file `st`
    describes (device and inode)."""
    folder = "/proc/self/fd" if os.path.isdir("/proc/self/fd") else "/dev/fd"
    n = 0
    for name in os.listdir(folder):
        try:
            other = os.fstat(int(name))
        except (OSError, ValueError):  # listdir's own descriptor, closed by now
            continue
        n += (other.st_dev, other.st_ino) == (st.st_dev, st.st_ino)
    return n


def open_sqlite(path: Path) -> tuple[sqlite3.Connection, int]:
    """A SQLite connection on `path` (created when missing, an existing
    database used as it is), and the descriptor this opened first and that
    must stay open until the connection is closed.

    SQLite opens the database by its name. So the file is opened here
    first, as open_output opens (O_NOFOLLOW, one name of a regular file,
    checked on the descriptor), and SQLite then opens the name: the
    connection is kept only if SQLite's descriptor is on the same file (one
    more descriptor of this process on that device and inode). A symbolic
    or hard link put at `path` between the two opens gives SQLite another
    file: refused (OutputFileError, exit 7) before anything is written. The
    first descriptor is closed only after the connection (closing a
    descriptor of a file drops every POSIX lock the process holds on it,
    SQLite's included)."""
    fd, st = _open_nofollow(path, os.O_RDWR)
    try:
        if not stat.S_ISREG(st.st_mode):
            raise OutputFileError(f"cannot create {path}: not a regular file (a database needs one)")
        before = _descriptors_on(st)
        try:
            conn = sqlite3.connect(path, check_same_thread=False)
        except sqlite3.Error as e:
            raise OutputFileError(f"cannot create {path}: {e}") from None
        try:
            if _descriptors_on(st) <= before:
                raise OutputFileError(
                    f"{path} was replaced while it was being opened (a link or another file put in its "
                    "place): not written (remove it or name another file)"
                )
        except BaseException:
            conn.close()
            raise
    except BaseException:
        os.close(fd)
        raise
    return conn, fd


def save_png(fig: Any, path: Path, refuse_links: bool = False, **savefig: Any) -> None:
    """A matplotlib figure written as a PNG beside `path` and renamed over it
    once whole (replaced_atomically): a crash or Ctrl-C while it is written
    leaves the previous image, and a half-written image is never kept. A
    symbolic link at `path` is replaced, or with `refuse_links` refused (as
    a multiply linked file is); OutputFileError when it cannot be written."""
    with replaced_atomically(path, binary=True, keep_partial=False, refuse_links=refuse_links) as f:
        try:
            fig.savefig(f, format="png", **savefig)
        except OSError as e:  # a full disk, a file-size limit
            raise OutputFileError(f"cannot write {path}: {e.strerror or e}") from None
