"""The store of generated modules: the cache directory, sealed files, verification, loading and installing.

A generated module (:func:`ssmc.codegen.generate_source`, with the backend's runtime import) is
written to the cache directory (:func:`cache_dir`) under a name made of a hash of everything it
depends on (:func:`model_key`), sealed (its first line carries the hash of the rest) and
verified before every import; a damaged file is regenerated with one line on stderr
(:func:`notice`).  The same source is imported with ``jit = numba.njit(cache=True)`` (the
compiled loop; numba caches only functions defined in files, which is why the code is written to
disk) or with ``jit`` the identity (the same loop as plain Python, the reference).  The module
holds the parallel driver of :mod:`ssmc.batch` too (``run_batch``), so this store is the one
writer of generated modules.  :func:`module_text` and :func:`install` carry a module to a
machine that has the package but not the model (a Dask worker).
"""
from __future__ import annotations

import errno
import hashlib
import importlib.util
import os
import re
import shutil
import sys
from pathlib import Path

import sympy as sp

import ssmc.codegen.fill as fill          # read at call time: TEMPLATE_SOURCE (tests edit it)
import ssmc.codegen.snippets as snippets  # read at call time: CLOSED_FORM_M (tests lower it)
from .. import digits
from ..errors import SSMCError

#: Bump when the template changes so stale cached modules are never used.
TEMPLATE_VERSION = "13"


class ModuleCache:
    """What this process keeps of the generated code, so that each model is loaded once.

    Attributes
    ----------
    modules : dict
        ``(model key, backend) -> module``: the generated modules loaded (or installed) so far.
    fallback : dict
        ``cache directory -> private temporary directory`` for a cache that could not be used.

    :meth:`clear` forgets both, so that the next load looks at the cache directory (and
    verifies what it finds) afresh.
    """

    def __init__(self):
        self.modules, self.fallback = {}, {}

    def clear(self):
        """Forget every loaded module and fallback directory of this process."""
        self.modules.clear()
        self.fallback.clear()


#: The one :class:`ModuleCache` of this process.
cache = ModuleCache()


def notice(message):
    """One line on stderr (the cache's repairs and fallbacks; never a traceback)."""
    print(f"ssmc: {message}", file=sys.stderr)


#: A cache directory with less free space than this is not used: a generated module and numba's
#: compilations of it take a few MiB, and a write cut by a full disk must never be the outcome.
MIN_FREE_BYTES = 64 * 2 ** 20


def _cache_home():
    return os.environ.get("SSMC_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "ssmc")


def cache_dir():
    """Where generated modules live: ``$SSMC_CACHE_DIR`` or ``~/.cache/ssmc``, created if it is
    missing (also when it vanished during a run).  If it cannot be created or written (a
    read-only place, a file in its way, a HOME that cannot be written) or has less than
    :data:`MIN_FREE_BYTES` free, a private temporary directory is used instead, with a one-line
    notice."""
    d = _cache_home()
    if d in cache.fallback:
        return cache.fallback[d]
    try:
        if os.path.exists(d) and not os.path.isdir(d):
            raise NotADirectoryError(errno.ENOTDIR, "a file is in its place")
        Path(d).mkdir(parents=True, exist_ok=True)
        probe = Path(d) / f".probe{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        free = shutil.disk_usage(d).free
        if free < MIN_FREE_BYTES:
            raise OSError(errno.ENOSPC, f"only {free // 1024} KiB free, {MIN_FREE_BYTES // 2 ** 20} MiB needed")
        return d
    except OSError as exc:
        return _fall_back(d, exc)


def _fall_back(d, exc):
    """Use a private temporary directory instead of the cache directory ``d`` for this process."""
    from ..files import private_tempdir

    alt = private_tempdir("ssmc-cache-", f"cache directory {d}")
    notice(f"cache directory {d} is not usable ({exc.strerror or exc}); using {alt} for this process")
    cache.fallback[d] = alt
    return alt


_HASH_LINE = "# ssmc-source-sha256: "


def _sealed(body):
    """``body`` with a first line carrying the hash of the rest (verified before every import)."""
    return _HASH_LINE + hashlib.sha256(body.encode()).hexdigest() + "\n" + body


def verified(path):
    """Whether the module file at ``path`` is complete: its first line's hash matches the rest."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return False
    head, _, body = text.partition("\n")
    return head.startswith(_HASH_LINE) and head[len(_HASH_LINE):] == hashlib.sha256(body.encode()).hexdigest()


def call_compiled(fn, *args, also=()):
    """Call ``fn``, a function of a generated module; if it is compiled and its first call fails
    while numba loads its on-disk cache (a damaged ``.nbi``/``.nbc`` file), drop numba's cached
    compilations of its module (and of the modules in ``also``) and call it again, once, with a
    one-line notice.  A failure that repeats is a real error and is raised."""
    try:
        return fn(*args)
    except Exception as exc:
        if not hasattr(fn, "py_func"):     # interpreted: nothing cached to drop
            raise
        import inspect

        paths = [Path(inspect.getsourcefile(fn.py_func))] + [Path(p) for p in also]
        notice(f"numba's cache of {paths[0].name} did not load ({type(exc).__name__}: {exc}); recompiled")
        for p in paths:
            _drop_numba_cache(p)
        return fn(*args)


def _drop_numba_cache(path):
    """Remove numba's cached compilations of the module at ``path`` (they belong to its source)."""
    pycache = path.parent / "__pycache__"
    for f in pycache.glob(path.stem + ".*"):
        try:
            f.unlink()
        except OSError:
            pass


def _import(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


#: The generator as it was when imported (this package, the codes and the runtime the generated
#: modules import): the key must describe the generator that is running, not a later edit of
#: its files (another process would otherwise store old output under the new key).
_GENERATOR_SOURCE = "\x00".join(p.read_text() for p in sorted(Path(__file__).parent.glob("*.py")) + [
    Path(__file__).parent.parent / "loop_codes.py", Path(__file__).parent.parent / "codegen_runtime.py"])


def model_key(manifold):
    """A hash of everything the generated module depends on: the expressions, ``F``, the
    generator's files and the template (:mod:`ssmc.loop_template`)."""
    parts = [_GENERATOR_SOURCE, fill.TEMPLATE_SOURCE, TEMPLATE_VERSION, repr(snippets.CLOSED_FORM_M)]
    parts += _design_parts(manifold)
    if digits.active_seed() is not None:     # the module's numbers are perturbed (ssmc.digits)
        parts.append(f"perturbed by seed {digits.active_seed()}")
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]


def _design_parts(manifold):
    """The design's part of :func:`model_key`: sympy's exact text of its expressions, kept on the
    manifold (they are immutable, and every batch chunk and map asks for the key)."""
    parts = manifold.__dict__.get("_model_key_parts")
    if parts is None:
        sys_, e = manifold.system, manifold.energy
        parts = [sp.srepr(v) for v in (sys_.f, sys_.g, sys_.delta, sys_.Delta_g, sys_.rho, tuple(sys_.states))]
        parts += [sp.srepr(v) for v in (e.split.inner, e.split.outer, e.cbf.split.inner, e.cbf.split.outer,
                                        e.cbf.unsafe.level, tuple(manifold.region.constraints))]
        parts += [manifold.F_kind, repr(manifold.eta), manifold.sigma_from, sp.srepr(manifold.sigma.inner),
                  sp.srepr(manifold.sigma.outer)]
        manifold.__dict__["_model_key_parts"] = parts
    return parts


def _module_name(digest, backend):
    return f"ssmc_model_{digest}_{backend}"


#: The name of a generated module file: ``ssmc_model_<model_key>_<backend>``.
_MODULE_NAME = re.compile(r"^ssmc_model_(?P<digest>[0-9a-f]{20})_(?P<backend>numba|python)$")


def write_sealed(path, body):
    """Write ``body`` sealed (:func:`_sealed`) to ``path`` atomically (:func:`ssmc.files.write_atomic`),
    dropping numba's cache of the old file first: a process reading ``path`` sees the old file or
    the new, never a part.  Returns the path written: when the cache's disk is full, the
    partial file is removed and the module goes to the private fallback directory instead
    (:func:`cache_dir`, with its one-line notice)."""
    from ..files import FULL_ERRNOS, write_atomic

    path = Path(path)
    _drop_numba_cache(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)   # it may have vanished since cache_dir()
        write_atomic(path, _sealed(body))
    except OSError as exc:
        if exc.errno not in FULL_ERRNOS or _cache_home() in cache.fallback:
            raise
        path = Path(_fall_back(_cache_home(), exc)) / path.name
        write_atomic(path, _sealed(body))
    return path


def _backend_body(manifold, backend):
    """The generated source of ``manifold`` with the runtime import of ``backend``."""
    return fill.generate_source(manifold).replace(fill.runtime_import() + "\n", fill.runtime_import(backend) + "\n", 1)


def load(manifold, backend="numba"):
    """The generated module for ``manifold``; ``backend`` is ``"numba"`` or ``"python"``."""
    if backend not in ("numba", "python"):
        raise SSMCError(f"backend: expected 'numba' or 'python', got {backend!r}")
    digest = model_key(manifold)
    key = (digest, backend)
    if key in cache.modules:
        return cache.modules[key]
    d = Path(cache_dir())
    fname = _module_name(digest, backend)
    path = d / f"{fname}.py"

    def write():
        nonlocal path
        path = write_sealed(path, _backend_body(manifold, backend))
    if not path.exists():
        write()
    elif not verified(path):
        notice(f"cached module {path.name} failed verification (damaged or incomplete); regenerated")
        write()
    try:
        mod = _import(path, fname)
    except Exception as exc:   # a module that verifies but does not import: regenerate once
        notice(f"cached module {path.name} did not import ({type(exc).__name__}); regenerated")
        write()
        mod = _import(path, fname)
    cache.modules[key] = mod
    return mod


def module_text(manifold, backend="numba"):
    """The generated module of ``manifold`` as text, to be run where the model is not built.

    Parameters
    ----------
    manifold : SafeManifold
        The problem whose loop is wanted.
    backend : {"numba", "python"}
        As in :func:`load`.

    Returns
    -------
    name : str
        The module's name, ``ssmc_model_<model_key>_<backend>`` (the hash of everything it
        depends on, :func:`model_key`).
    text : str
        The file's text, sealed: its first line carries the hash of the rest
        (:func:`install` checks it before writing or importing anything).
    """
    mod = load(manifold, backend)
    path = Path(mod.__file__)
    if verified(path):
        return mod.__name__, path.read_text()
    # damaged after it was imported: the module itself is sound, send a fresh copy
    return mod.__name__, _sealed(_backend_body(manifold, backend))


def install(name, text):
    """Import the generated module ``name`` from its sealed ``text`` (:func:`module_text`).

    The counterpart of :func:`load` on a machine that has the package but not the model (a
    Dask worker): ``text`` is written atomically into this process's :func:`cache_dir` unless
    the file there already holds exactly ``text`` (so numba's on-disk cache of it is reused),
    then imported.  The module is cached per process like :func:`load`'s.

    Raises
    ------
    SSMCError
        If ``name`` is not a generated module's name or ``text`` does not verify against its
        own seal (a truncated or altered transfer).
    """
    mt = _MODULE_NAME.match(name) if isinstance(name, str) else None
    if mt is None:
        raise SSMCError(f"name: {name!r} is not a generated module's name (ssmc_model_<20 hex digits>_numba|python); "
                        "pass the name returned by codegen.module_text")
    head, _, body = text.partition("\n") if isinstance(text, str) else ("", "", "")
    if not (head.startswith(_HASH_LINE) and head[len(_HASH_LINE):] == hashlib.sha256(body.encode()).hexdigest()):
        raise SSMCError(f"text: the source of {name} does not match its seal (damaged or incomplete in transfer); "
                        "send the text returned by codegen.module_text unchanged")
    key = (mt["digest"], mt["backend"])
    if key in cache.modules:
        return cache.modules[key]
    path = Path(cache_dir()) / f"{name}.py"
    try:
        same = path.read_text() == text
    except (OSError, UnicodeDecodeError):
        same = False
    if not same:
        path = write_sealed(path, body)
    mod = _import(path, name)
    cache.modules[key] = mod
    return mod
