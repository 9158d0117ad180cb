"""Files the package writes: whole or not at all.

Every file the package writes (figures, maps, generated modules, stored results) goes through
:func:`write_atomic`: the bytes are written to a temporary name in the same directory, flushed
to the disk and renamed over the target.  A failed or interrupted write (a full disk, a signal)
leaves the old file or nothing, never a cut one, and removes its temporary file.

* :func:`write_atomic` -- write bytes or text atomically;
* :func:`private_tempdir` -- a private temporary directory, or an :class:`SSMCError` naming
  what to set when there is none;
* :func:`describe_os_error` -- an ``OSError`` as one line naming the path.
"""
from __future__ import annotations

import atexit
import errno
import os
import shutil
import tempfile

from .errors import SSMCError

__all__ = ["write_atomic", "private_tempdir", "describe_os_error", "FULL_ERRNOS"]

#: ``errno`` values of a disk (or quota) that is full.
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


#: The process's umask, read once: a new file gets the mode ``open`` would give it.
_UMASK = os.umask(0)
os.umask(_UMASK)


def write_atomic(path, data):
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically; return ``path``.

    The data go to a new temporary file next to ``path`` (next to the file it links to, if
    ``path`` is a symbolic link), created exclusively (``tempfile.mkstemp``: never a name that
    exists, never through a link), with the old file's permissions or, for a new file, those
    ``open`` would give.  They are flushed and ``fsync``-ed, and the temporary file is renamed
    over the target (:func:`os.replace`, atomic on POSIX and Windows within one filesystem).
    On any failure -- an ``OSError`` such as a full disk or a directory that vanished, or an
    interruption (``KeyboardInterrupt``, the CLI's SIGTERM) -- the temporary file is removed and
    the exception propagates, an ``OSError`` naming ``path``.
    """
    path = os.fspath(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    target = os.path.realpath(path) if os.path.islink(path) else os.path.abspath(path)
    directory, name = os.path.split(target)
    tmp = None
    try:
        try:
            mode = os.stat(target).st_mode & 0o7777
        except OSError:
            mode = 0o666 & ~_UMASK
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
        try:
            os.chmod(tmp, mode)
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException as exc:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        if isinstance(exc, OSError):
            exc.filename = path            # the user's name, not the temporary one
            exc.filename2 = None
        raise
    return path


def private_tempdir(prefix, purpose):
    """A new private temporary directory (``tempfile.mkdtemp``) for ``purpose``, removed when the
    process exits.

    With no usable temporary directory at all (``TMPDIR`` and ``/tmp`` missing or read-only),
    an :class:`SSMCError` says what ``purpose`` needed and to set ``TMPDIR``.
    """
    try:
        path = tempfile.mkdtemp(prefix=prefix)
    except (OSError, FileNotFoundError) as exc:
        raise SSMCError(f"{purpose}: no writable temporary directory ({describe_os_error(exc)}); "
                        "set TMPDIR to a writable directory") from None
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


def describe_os_error(exc):
    """``OSError`` ``exc`` as ``'<reason>: <path>'`` (or the reason alone when it names no path)."""
    reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    name = getattr(exc, "filename", None)
    return f"{reason}: {name}" if name else reason
