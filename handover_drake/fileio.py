"""Atomic file writes: nothing is ever half-written, an output folder is one run or none.

Every output file of the package is written to a temporary name in the same
folder and renamed into place, so an interrupted run leaves either the old file
or the new one, never a truncated one. A command's output folder is built as a
temporary sibling (:func:`output_folder`) and renamed into place when the run is
complete, so an interrupted or failed run leaves the previous run untouched (or
no folder at all). A command writing a few files (a model and its summary) stages
them together (:func:`staged_files`).

Every ``OSError`` on writing (permission denied, read-only file system, disk full,
a file in the way) becomes one :class:`~handover_drake.errors.OutputError` naming
the path and the cause (:func:`os_error_message`).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from handover_drake.errors import HandoverError, OutputError

#: What to do about a failed write, by errno.
_HINTS = {
    errno.EACCES: "choose a folder you can write to",
    errno.EPERM: "choose a folder you can write to",
    errno.EROFS: "the file system is read-only; choose another place",
    errno.ENOSPC: "the disk is full; free some space or choose another place",
    errno.EDQUOT: "the disk quota is used up; free some space or choose another place",
    errno.EFBIG: "the file is larger than the system allows; free space or raise the limit",
    errno.ENOTDIR: "a file is in the way of a folder; remove it or choose another place",
    errno.EEXIST: "a file is in the way; remove it or choose another place",
    errno.EISDIR: "a folder is in the way; give a file name",
    errno.ENAMETOOLONG: "use a shorter path",
}


def os_error_message(exc: OSError, path=None, action: str = "write") -> str:
    """One line for a failed file operation: the path, the cause and what to do."""
    target = path if path is not None else (exc.filename or "the output")
    cause = exc.strerror or str(exc) or type(exc).__name__
    hint = _HINTS.get(exc.errno)
    return f"cannot {action} {target}: {cause}" + (f"; {hint}" if hint else "")


def _output_error(exc: OSError, path, action: str = "write") -> OutputError:
    return OutputError(os_error_message(exc, path, action))


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched.
    ``suffix`` (default: the suffix of ``path``) lets writers that insist on an
    extension (``np.savez``, matplotlib) see the right one.
    """
    path = Path(path)
    if path.exists() and path.is_dir():
        raise HandoverError(f"{path} is a folder; give a file name to write to")
    tmp = _temporary_beside(path, path.suffix if suffix is None else suffix)
    try:
        yield tmp
        _put_in_place(tmp, path)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise _output_error(exc, path) from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _temporary_beside(path: Path, suffix: str) -> Path:
    """A new empty file in ``path``'s folder (made if missing), named after ``path``."""
    parent = path.parent if str(path.parent) else Path(".")
    _make_folder(parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp.", suffix=suffix, dir=parent)
    except OSError as exc:
        raise _output_error(exc, path) from None
    os.close(fd)
    return Path(tmp)


def _put_in_place(tmp, path) -> None:
    """Rename ``tmp`` to ``path`` with the usual umask-based mode (mkstemp makes it 0600)."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _unlink_quietly(path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _make_folder(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"cannot write into {folder}: it is a file, not a folder; remove it "
                          "or choose another place")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _output_error(exc, folder, "create folder") from None


def atomic_write(path: str | os.PathLike, writer: Callable[[IO[Any]], None], binary=False):
    """Call ``writer(file)`` on a temporary file, then rename it to ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb" if binary else "w") as f:
        writer(f)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write(path, lambda f: f.write(text))


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (numpy scalars allowed)."""
    write_text(path, json.dumps(obj, indent=2, default=json_default) + "\n")


def json_default(o: Any):
    """``json.dumps(default=...)`` for numpy scalars and arrays and paths."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"cannot write {type(o).__name__} as JSON")


# ---------------------------------------------------------------------------
# Several files, or a whole folder, put in place together
# ---------------------------------------------------------------------------


@contextmanager
def _deferred_interrupts() -> Iterator[None]:
    """Hold SIGINT back while files are renamed into place (delivered afterwards)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextmanager
def staged_files(*paths) -> Iterator[list[Path]]:
    """Yield one temporary path beside each of ``paths``; rename them all into place at the
    end (or remove them all on an error or interruption).

    The temporaries are created at once, so an output that cannot be written fails before
    any long work. A temporary the body did not write is not put in place.
    """
    targets = [Path(p) for p in paths]
    temps: list[Path] = []
    try:
        for path in targets:
            if path.is_dir():
                raise OutputError(f"{path} is a folder; give a file name to write to")
            tmp = _temporary_beside(path, path.suffix)
            os.unlink(tmp)  # the body writes it (writers such as np.savez insist on creating)
            temps.append(tmp)
        yield temps
        with _deferred_interrupts():
            for tmp, path in zip(temps, targets, strict=True):
                if tmp.exists():
                    try:
                        _put_in_place(tmp, path)
                    except OSError as exc:
                        raise _output_error(exc, path) from None
    finally:
        for tmp in temps:
            _unlink_quietly(tmp)


#: Written last into a finished output folder: the command and the files of the run.
MANIFEST_NAME = ".handover-drake-run.json"

#: Text files in which the temporary folder's path is replaced by the final one.
_RELOCATED_SUFFIXES = (".json", ".html", ".csv", ".txt", ".md", ".svg")


def _run_files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.is_file() and p.name != MANIFEST_NAME)


def run_files(out) -> list[str]:
    """The files of the finished run in the folder ``out``, as its manifest lists them
    (paths relative to ``out``)."""
    return list(json.loads((Path(out) / MANIFEST_NAME).read_text())["files"])


def check_output_folder(out) -> Path:
    """Raise :class:`OutputError` unless ``out`` can take a new run: absent, an empty
    folder, or the folder of an earlier run (which the new run replaces as a whole)."""
    out = Path(out)
    if not out.exists():
        if out.is_symlink():
            raise OutputError(f"--out {out} is a dangling symbolic link; remove it or choose "
                              "another folder")
        return out
    if not out.is_dir():
        raise OutputError(f"--out {out} is a file; give a folder for the outputs")
    try:
        entries = sorted(p.name for p in out.iterdir())
    except OSError as exc:
        raise _output_error(exc, out, "read folder") from None
    if not entries:
        return out
    if MANIFEST_NAME in entries:
        try:
            listed = set(json.loads((out / MANIFEST_NAME).read_text())["files"])
        except (OSError, ValueError, KeyError, TypeError):
            listed = None
        if listed is not None:
            extra = [f for f in _run_files(out) if f not in listed]
            if not extra:
                return out
            raise OutputError(
                f"--out {out} holds an earlier run plus files it did not write "
                f"({', '.join(extra[:3])}{', ...' if len(extra) > 3 else ''}); the new run "
                "replaces the folder as a whole: move them away or choose another folder"
            )
    elif "summary.json" in entries:  # a run written before the manifest existed
        return out
    raise OutputError(
        f"--out {out} holds files that are not a handover-drake run "
        f"({', '.join(entries[:3])}{', ...' if len(entries) > 3 else ''}); the run would "
        "replace the folder as a whole: give a new or empty folder"
    )


def _relocate(folder: Path, old: str, new: str) -> None:
    """Replace ``old`` by ``new`` in the run's text files (paths the run wrote into them)."""
    pairs = [(old, new), (json.dumps(old)[1:-1], json.dumps(new)[1:-1])]
    for path in folder.rglob("*"):
        if path.suffix.lower() not in _RELOCATED_SUFFIXES or not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        fixed = text
        for a, b in pairs:
            fixed = fixed.replace(a, b)
        if fixed != text:
            write_text(path, fixed)


def _remove_stale_siblings(out: Path) -> None:
    """Remove temporary folders of ``out`` left by runs that were killed."""
    for p in out.parent.glob(f".{out.name}.partial-*"):
        try:
            pid = int(p.name.rsplit("-", 2)[-2])
        except (ValueError, IndexError):
            continue
        try:
            os.kill(pid, 0)
            continue  # that run is still going
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True)
        except OSError:
            continue


@contextmanager
def output_folder(out, command: str = "") -> Iterator[Path]:
    """Build a command's output folder ``out`` as a temporary sibling; yield its path.

    When the body returns, paths of the temporary folder written into the run's text files
    are replaced by ``out``, a manifest (:data:`MANIFEST_NAME`) listing the run's files is
    written last, and the folder is renamed to ``out`` (an earlier run there is replaced as
    a whole). On an error or interruption the temporary folder is removed and ``out`` is
    untouched. Checks first, before any work: ``out`` can take a run
    (:func:`check_output_folder`) and its parent folder is writable.
    """
    out = Path(out)
    if out.name in ("", ".", ".."):
        out = Path(os.path.abspath(out))
    check_output_folder(out)
    if out.exists() and not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(f"cannot replace {out}: Permission denied; choose a folder you can "
                          "write to")
    parent = out.parent
    _make_folder(parent)
    _remove_stale_siblings(out)
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-{os.getpid()}-",
                                        dir=parent))
    except OSError as exc:
        raise _output_error(exc, out, "create folder") from None
    try:
        os.chmod(staging, 0o777 & ~_umask())
        yield staging
        _relocate(staging, str(staging), str(out))
        write_json(staging / MANIFEST_NAME, {"command": command, "files": _run_files(staging)})
        with _deferred_interrupts():
            _swap_into_place(staging, out)
    except HandoverError as exc:  # name the files as the user will see them
        message = str(exc).replace(str(staging), str(out))
        if message == str(exc):
            raise
        raise type(exc)(message) from None
    except OSError as exc:
        target = str(exc.filename).replace(str(staging), str(out)) if exc.filename else out
        raise _output_error(exc, target) from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _swap_into_place(staging: Path, out: Path) -> None:
    old = None
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        os.rmdir(old)
        os.rename(out, old)
    try:
        os.rename(staging, out)
    except OSError:
        if old is not None:
            os.rename(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
