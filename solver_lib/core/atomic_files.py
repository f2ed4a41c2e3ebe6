"""Atomic file output: write beside the target, then rename into place.

An interrupted or failed write never leaves a truncated file, and never touches an existing one.
"""

import contextlib
import os
import tempfile

__all__ = ["check_output_path", "atomic_path", "atomic_open"]


def _new_file_mode(path):
    """The mode ``open(path, "w")`` would give: an existing file's, else 0o666 less the umask
    (mkstemp makes its files 0o600)."""
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path in ``path``'s directory that replaces ``path`` when the block succeeds.

    The temporary name keeps ``path``'s suffix, so writers that choose a format by extension
    (meshio, numpy's ``.npz`` rule) behave as for ``path``. On an exception, including
    KeyboardInterrupt, the temporary file is removed and ``path`` is left as it was.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)
    stem, suffix = os.path.splitext(base)
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".part{suffix}", dir=directory)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _new_file_mode(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path, mode="w", **kwargs):
    """``open`` for writing whose file appears at ``path`` only once the block succeeds."""
    if not any(c in mode for c in "wx"):
        raise ValueError(f"atomic_open writes files; mode must contain 'w' or 'x', got {mode!r}")
    with atomic_path(path) as tmp:
        with open(tmp, mode.replace("x", "w"), **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


def check_output_path(path, option, suffixes):
    """Raise ValueError unless ``path`` can be written: right extension, an existing writable
    directory, not a directory itself. Nothing is created or changed."""
    suffixes = (suffixes,) if isinstance(suffixes, str) else tuple(suffixes)
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{option} {path}: is a directory; give a file name ending in {' or '.join(suffixes)}")
    if not path.lower().endswith(suffixes):
        raise ValueError(f"{option} {path}: the file name must end in {' or '.join(suffixes)}")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise ValueError(f"{option} {path}: directory {directory} does not exist")
    try:  # the one reliable test of writability (access() says yes to root, no to some ACLs)
        fd, probe = tempfile.mkstemp(prefix=".framefield-probe-", dir=directory)
    except OSError as exc:
        raise ValueError(f"{option} {path}: cannot write in {directory} ({exc.strerror})") from None
    os.close(fd)
    os.remove(probe)
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise ValueError(f"{option} {path}: the existing file is read-only")
