"""Atomic file writes: a reader sees the old file or the whole new one, never a half-written one.

Every output the CLIs write goes through here, so the rules are the same everywhere:

- `check_output_path` refuses, before any work or any write, an output that is an existing folder,
  lies under a file, or sits in a folder that cannot be written (probed by creating a temp file,
  so it holds for root and read-only mounts too).
- A symlinked output is written through: the symlink's target is replaced atomically and the link
  stays a link (`output_target`).
- Any OSError while writing (disk full, permission, ...) becomes one `OutputError` line; the temp
  file is removed and the old file is kept.
- `atomic_write_many` writes several outputs all-or-nothing: every temp file is written and synced
  before the first is renamed over its target.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path
from typing import IO, Any, Callable, Mapping

from lbmstats.errors import OutputError

Writer = Callable[[IO[Any]], object]


def output_target(path: str | os.PathLike[str]) -> Path:
    """The file a write to `path` replaces: `path` itself, or the final target of a symlink.

    Parameters
    ----------
    path : str or os.PathLike
        The output path as the user gave it; it need not exist.

    Returns
    -------
    pathlib.Path
        `path` unchanged when it is not a symlink, else the symlink's fully resolved target
        (``os.path.realpath``), so that writing there keeps the link a link.
    """
    p = Path(path)
    if p.is_symlink():
        return Path(os.path.realpath(p))
    return p


def _reason(e: OSError) -> str:
    if e.errno == errno.ENOSPC:
        return "no space left on the device"
    if e.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if e.errno == errno.EROFS:
        return "read-only file system"
    if e.errno == errno.EDQUOT:
        return "disk quota exceeded"
    text = (e.strerror or str(e) or type(e).__name__).strip()
    return text.splitlines()[0] if text else type(e).__name__


def check_output_path(path: str | os.PathLike[str], what: str = "output") -> Path:
    """Raise OutputError (one line) unless `path` can be written; return the file a write replaces.

    Checks, without touching an existing file: the target is not a folder, no part of its folder
    path is a file, and the nearest existing folder accepts a new file (a temp file is created and
    removed there). Missing folders are allowed (the write creates them).

    Parameters
    ----------
    path : str or os.PathLike
        The output path to check.
    what : str, default "output"
        What the output is, used as the first word of the error message (e.g. ``"--json"``).

    Returns
    -------
    pathlib.Path
        The file a write to `path` would replace (:func:`output_target`).

    Raises
    ------
    OutputError
        `path` is empty or ends with a path separator, is an existing folder, has a broken
        symlink or a file in its folder path, or the nearest existing folder does not accept a
        new file.
    """
    shown = str(path)
    if shown == "" or shown.endswith(os.sep):
        raise OutputError(f"{what} {shown or repr(shown)}: not a file name")
    target = output_target(path)
    if target.is_dir():
        raise OutputError(f"{what} {shown}: is a folder; give a file name")
    folder = target.parent
    while not folder.exists():
        if folder.is_symlink():  # dangling link in the folder path
            raise OutputError(f"{what} {shown}: folder {folder} is a broken link")
        folder = folder.parent
    if not folder.is_dir():
        raise OutputError(f"{what} {shown}: {folder} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".lbmstats-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f"{what} {shown}: cannot write in folder {folder} ({_reason(e)})") from None
    return target


def usual_file_mode() -> int:
    """The permissions a new file gets from open(): 0666 minus the process umask.

    Returns
    -------
    int
        The permission bits, e.g. ``0o644`` under the common umask ``0o022``.
    """
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def temp_file_beside(target: Path, mode: int | None = None) -> tuple[int, str]:
    """Create a temp file in `target`'s folder, to be renamed or linked over `target`; (fd, path).

    The name is hidden and marked: ``.<target name>.<random>.tmp``. Its permissions are `mode`,
    by default the usual ones (:func:`usual_file_mode`; mkstemp alone gives 0600). The folder must
    exist. Removing the file on failure after this returns is the caller's job; an OSError here
    leaves nothing behind.

    Parameters
    ----------
    target : pathlib.Path
        The file the temp file will later replace; only its folder and name are used.
    mode : int or None, default None
        Permission bits for the temp file; None means :func:`usual_file_mode`.

    Returns
    -------
    fd : int
        An open OS-level file descriptor of the temp file (the caller closes it).
    path : str
        The temp file's path.

    Raises
    ------
    OSError
        The temp file cannot be created or its permissions set (not converted to OutputError).
    """
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        os.fchmod(fd, usual_file_mode() if mode is None else mode)
    except BaseException:
        os.close(fd)
        Path(tmp).unlink(missing_ok=True)
        raise
    return fd, tmp


def _prepare(path: str | os.PathLike[str], what: str) -> tuple[Path, int, str]:
    """Create the folder and a temp file next to the target; (target, fd, temp path)."""
    target = check_output_path(path, what)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temp_file_beside(target)
    except OSError as e:
        raise OutputError(f"{what} {path}: cannot write ({_reason(e)})") from None
    return target, fd, tmp


def _fill(fd: int, tmp: str, write: Writer, mode: str) -> None:
    with os.fdopen(fd, mode) as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


def atomic_write(path: str | os.PathLike[str], write: Writer, mode: str = "wb", what: str = "output") -> Path:
    """Write via `write(fileobj)` to a temp file in the target's folder, fsync, then rename over it.

    The file gets the usual permissions (0666 minus the umask; mkstemp alone would give 0600).
    A symlink at `path` is written through (its target is replaced; the link stays). On any error
    the temp file is removed and the old file is left as it was; an OSError is raised as
    OutputError, one line naming `path` (OutputError is an OSError too).

    Parameters
    ----------
    path : str or os.PathLike
        The output file.
    write : callable
        Called once with the open temp file object; it writes the whole content.
    mode : str, default "wb"
        The mode the temp file is opened in (``"wb"`` for bytes, ``"w"`` for text).
    what : str, default "output"
        What the output is, named in error messages.

    Returns
    -------
    pathlib.Path
        The file that was replaced (the symlink's target when `path` is a symlink).

    Raises
    ------
    OutputError
        `path` fails :func:`check_output_path`, or any OSError happens while writing, syncing or
        renaming; the old file is kept. Other exceptions from `write` propagate unchanged (the
        temp file is removed first).
    """
    target, fd, tmp = _prepare(path, what)
    try:
        _fill(fd, tmp, write, mode)
        os.replace(tmp, target)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OutputError):
            raise
        raise OutputError(f"{what} {path}: cannot write ({_reason(e)}); the old file is kept") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, what: str = "output") -> Path:
    """Atomically replace `path` with `data`.

    Parameters
    ----------
    path : str or os.PathLike
        The output file.
    data : bytes
        The whole new content.
    what : str, default "output"
        What the output is, named in error messages.

    Returns
    -------
    pathlib.Path
        The file that was replaced (see :func:`atomic_write`).

    Raises
    ------
    OutputError
        As :func:`atomic_write`.
    """
    return atomic_write(path, lambda f: f.write(data), what=what)


def atomic_write_many(writes: Mapping[str | os.PathLike[str], Writer], mode: str = "wb",
                      what: Mapping[str | os.PathLike[str], str] | None = None) -> list[Path]:
    """Write several files all-or-nothing: every path is checked, every temp file written and
    synced, and only then are they renamed over their targets. A failure before the renames leaves
    every old file as it was (the renames themselves, in one folder each, do not fail in practice).

    Parameters
    ----------
    writes : mapping of path to callable
        Each output path and the function that writes its whole content to an open file object.
    mode : str, default "wb"
        The mode every temp file is opened in.
    what : mapping of path to str or None, default None
        What each output is, named in its error messages; paths not in it are called "output".

    Returns
    -------
    list of pathlib.Path
        The replaced files, in the order of `writes`.

    Raises
    ------
    OutputError
        Any path fails :func:`check_output_path`, two paths name the same file, or an OSError
        happens while preparing or writing a temp file; then no output was changed and every temp
        file is removed.
    """
    what = dict(what or {})
    paths = list(writes)
    targets = [check_output_path(p, what.get(p, "output")) for p in paths]
    if len({str(t.resolve()) for t in targets}) != len(targets):
        raise OutputError(f"outputs {', '.join(map(str, paths))}: two outputs name the same file")
    prepared: list[tuple[Path, str]] = []
    try:
        for p in paths:
            target, fd, tmp = _prepare(p, what.get(p, "output"))
            prepared.append((target, tmp))
            try:
                _fill(fd, tmp, writes[p], mode)
            except OSError as e:
                raise OutputError(f"{what.get(p, 'output')} {p}: cannot write ({_reason(e)}); "
                                  "no output was changed") from None
        for target, tmp in prepared:
            os.replace(tmp, target)
    except BaseException:
        for _target, tmp in prepared:
            Path(tmp).unlink(missing_ok=True)
        raise
    return [t for t, _ in prepared]
