"""Atomic product folders: a command writes into a temporary folder beside ``--out`` and
renames it into place only when every product is written.

What a reader of ``--out`` can find is therefore the old products or the complete new ones,
never a mix, whatever stops the run (an error, a full disk, SIGINT, SIGTERM, SIGKILL):

- the new products are written into ``.<name>.kiseki-<pid>-<random>`` in the same parent
  folder (same file system, so the rename is atomic);
- on success, when ``--out`` already exists, the two folders are swapped in one step
  (Linux ``renameat2(RENAME_EXCHANGE)``) and the old one, now under the temporary name, is
  removed; where that call is missing, ``--out`` is renamed aside, the new folder renamed in
  and the old one removed (a kill between the two renames leaves the old products under
  ``.<name>.kiseki-old-<pid>``, which the next run puts back);
- on failure the temporary folder is removed and ``--out`` is left as it was.

Policy: a folder that kiseki wrote (it holds :data:`MARKER`) or an empty folder is replaced
as a whole; any other non-empty folder is refused unless ``force`` is given, so that a
mistyped ``--out`` never deletes someone's files.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import secrets
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path

from kiseki._version import __version__
from kiseki.errors import InputError

#: The file that marks a folder as kiseki's products (JSON: command, version, status).
MARKER = ".kiseki-products"
_TMP_TAG = ".kiseki-"
_OLD_TAG = ".kiseki-old-"
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def is_products_folder(path: Path) -> bool:
    """True when ``path`` is a folder kiseki wrote (it holds :data:`MARKER`)."""
    return (path / MARKER).is_file()


def check_replaceable(out: str | os.PathLike[str], force: bool = False) -> Path:
    """The output folder ``out`` as a path, after checking it may be (re)written.

    It must not be a file; an existing folder must be empty, kiseki's products, or
    ``force`` given. Its parent is created if missing and must be writable."""
    if str(out).strip() == "":
        raise InputError("must name a folder", field="--out")
    path = Path(os.path.abspath(out))  # "." and "x/.." named by what they are
    if path.exists() and not path.is_dir():
        raise InputError(f"'{out}' exists and is not a folder", field="--out")
    if path.is_dir() and not force and not is_products_folder(path) and any(path.iterdir()):
        raise InputError(f"'{out}' holds files kiseki did not write; it would be replaced "
                         "as a whole: choose another folder or give --force", field="--out")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = parent / f"{_TMP_TAG}probe-{os.getpid()}-{secrets.token_hex(4)}"
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise InputError(f"cannot write to '{out}' ({exc.strerror or exc})",
                         field="--out") from None
    return path


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux renameat2); False where unavailable."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError, TypeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                   ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


def _recover(path: Path) -> None:
    """Put back old products that an interrupted two-step swap left aside, and remove the
    temporary folders of runs that are no longer alive."""
    parent = path.absolute().parent
    if not parent.is_dir():
        return
    for p in parent.glob(f".{path.name}{_TMP_TAG}*"):
        pid = p.name[len(f".{path.name}{_TMP_TAG}"):].removeprefix("old-").split("-")[0]
        if pid.isdigit() and _alive(int(pid)):
            continue
        if p.name.startswith(f".{path.name}{_OLD_TAG}") and not path.exists():
            os.rename(p, path)
        else:
            shutil.rmtree(p, ignore_errors=True)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _commit(tmp: Path, path: Path) -> None:
    """Move the finished folder ``tmp`` to ``path`` (replacing an old one as a whole)."""
    if not path.exists():
        os.rename(tmp, path)
        return
    if _exchange(tmp, path):
        shutil.rmtree(tmp, ignore_errors=True)  # now the old products
        return
    old = path.absolute().parent / f".{path.name}{_OLD_TAG}{os.getpid()}"
    os.rename(path, old)
    os.rename(tmp, path)
    shutil.rmtree(old, ignore_errors=True)


def _blocked():
    """SIGINT and SIGTERM held back while the folders are swapped (main thread only)."""
    try:
        return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    except (AttributeError, ValueError, OSError):
        return None


@contextlib.contextmanager
def staged_folder(out: str | os.PathLike[str], command: str | None = None,
                  force: bool = False) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``out``; on a clean exit it becomes ``out``.

    On any exception (including ``KeyboardInterrupt`` from SIGINT or SIGTERM) the temporary
    folder is removed and an existing ``out`` is left untouched; the exception goes on. When
    an error (not an interruption) stops a run whose ``out`` did not exist, ``out`` is made
    with only ``summary.json``: ``{"status": "failed", "error": ...}``, so a script that
    looks for the folder finds why it holds no products."""
    path = check_replaceable(out, force)
    _recover(path)
    tmp = path.absolute().parent / f".{path.name}{_TMP_TAG}{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    try:
        yield tmp
        (tmp / MARKER).write_text(json.dumps(
            {"kiseki_version": __version__, "command": command}) + "\n", encoding="utf-8")
        previous = _blocked()
        try:
            _commit(tmp, path)
        finally:
            if previous is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    except Exception as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if not path.exists():
            with contextlib.suppress(OSError):
                _failed(path, command, exc)
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _failed(path: Path, command: str | None, exc: Exception) -> None:
    """``path`` holding only a ``summary.json`` that says the run failed, and why."""
    tmp = path.absolute().parent / f".{path.name}{_TMP_TAG}{os.getpid()}-failed"
    tmp.mkdir()
    summary = {"kiseki_version": __version__, **({"command": command} if command else {}),
               "status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    (tmp / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    (tmp / MARKER).write_text(json.dumps(
        {"kiseki_version": __version__, "command": command, "status": "failed"}) + "\n",
        encoding="utf-8")
    os.rename(tmp, path)
