"""Atomic file writes: a temporary file in the same folder, then a rename.

Temporaries are made by :mod:`tempfile` (``O_CREAT | O_EXCL``, so never through a planted
symlink, and a fresh random name, so two runs into one folder never collide), are given the
mode the umask asks for (mkstemp's 0600 would make every output private), and are removed on
every exit path: an exception or Ctrl-C inside the block removes its own, and
:func:`remove_temporaries` removes whatever this process still has open, for a signal handler
(SIGTERM) that cannot unwind the stack.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

from ..errors import PointsliceError

#: Temporaries of this process not yet renamed into place: path -> is a directory.
_LIVE: dict[str, bool] = {}
_LOCK = threading.Lock()


def _register(path, is_dir=False):
    with _LOCK:
        _LIVE[str(path)] = is_dir


def _release(path):
    with _LOCK:
        _LIVE.pop(str(path), None)


def _discard(path, is_dir=False):
    try:
        if is_dir:
            shutil.rmtree(path, ignore_errors=True)
        else:
            os.unlink(path)
    except OSError:
        pass
    _release(path)


def remove_temporaries():
    """Remove every temporary file or folder this process still holds; returns how many.

    Safe to call from a signal handler: it takes no lock that the interrupted code might hold
    for long, and ignores files already gone.
    """
    items = list(_LIVE.items())
    for path, is_dir in items:
        _discard(path, is_dir)
    return len(items)


def live_temporaries():
    """The temporaries this process holds now (for tests)."""
    return sorted(_LIVE)


def file_mode():
    """0o666 less the process umask: what ``open(path, 'w')`` would have given."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _folder(path: Path):
    """Make ``path``'s folder; refuse one that is a symlink (a planted link would send the
    file elsewhere)."""
    parent = path.parent
    if parent.is_symlink():
        raise PointsliceError(f"{parent}: is a symbolic link; refusing to write through it")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PointsliceError(f"{path}: cannot write here ({exc.strerror or exc})") from None
    return parent


def _cannot_write(path, exc):
    return PointsliceError(f"{path}: cannot write ({exc.strerror or exc})")


@contextmanager
def atomic_write(path, mode="w"):
    """Open a temporary file next to ``path``; it replaces ``path`` only if the block succeeds."""
    path = Path(path)
    parent = _folder(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise PointsliceError(f"{path}: cannot write here ({exc.strerror or exc})") from None
    _register(tmp)
    try:
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.replace(tmp, path)  # replaces a symlink at ``path`` itself, never its target
        _release(tmp)
    except OSError as exc:
        _discard(tmp)
        raise _cannot_write(path, exc) from None
    except BaseException:
        _discard(tmp)
        raise


@contextmanager
def atomic_path(path):
    """A temporary path for a library that writes a file by name (rhino3dm).

    The name lies in a private folder (mkdtemp, mode 0700) next to ``path``, so nobody else
    can plant anything there; after the block the file gets the umask's mode and is renamed
    to ``path``, and the folder is removed on every exit path.
    """
    path = Path(path)
    parent = _folder(path)
    try:
        tmpdir = tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise PointsliceError(f"{path}: cannot write here ({exc.strerror or exc})") from None
    _register(tmpdir, is_dir=True)
    tmp = Path(tmpdir) / path.name
    try:
        yield tmp
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except OSError as exc:
        raise _cannot_write(path, exc) from None
    finally:
        _discard(tmpdir, is_dir=True)
