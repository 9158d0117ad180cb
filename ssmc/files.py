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
import threading

from .systems import SSMCError

__all__ = ["write_atomic", "private_tempdir", "describe_os_error", "FULL_ERRNOS"]

#: ``errno`` values of a disk (or quota) that is full.
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def write_atomic(path, data):
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically; return ``path``.

    The data go to ``.<name>.tmp<pid>-<thread>`` next to ``path`` (next to the file it links
    to, if ``path`` is a symbolic link), are flushed and ``fsync``-ed, and the
    temporary file is renamed over ``path`` (:func:`os.replace`, atomic on POSIX and Windows
    within one filesystem).  On any failure -- an ``OSError`` such as a full disk, or an
    interruption (``KeyboardInterrupt``, the CLI's SIGTERM) -- the temporary file is removed
    and the exception propagates, with ``filename`` set to ``path`` when the OS gave none.
    """
    path = os.fspath(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    # through a symbolic link to the file it names (the link stays a link); the temporary name
    # is this process's and this thread's own
    target = os.path.realpath(path) if os.path.islink(path) else os.path.abspath(path)
    directory, name = os.path.split(target)
    tmp = os.path.join(directory, f".{name}.tmp{os.getpid()}-{threading.get_ident()}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = path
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
