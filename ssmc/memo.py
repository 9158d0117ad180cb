"""A disk cache of results that depend only on the package, the machine and a design's inputs (``ssmc.memo``).

Some results are the same in every process that computes them: :func:`ssmc.paper.check_rows`
(60 rows, about half a minute of optimisation and simulation) has no input but the package's
code, and a design's checks (:func:`ssmc.checks.check_design`, the design hypotheses of every
run, ``c4``, the refusals of a barrier's construction, the smoothness of an expression with kinks)
have no input but the design.  :func:`cached` stores such a result once, in :func:`directory`
(``$SSMC_MEMO_DIR``, else :func:`ssmc.codegen.cache_dir` ``/memo``), under a key that is a hash
of everything the result can depend on:

* the text of every ``.py`` file of the package (as it is when this module is imported);
* the versions of Python, numpy, scipy, sympy and numba;
* this machine's floating-point behaviour: the processor, the environment variables that
  select library code paths (``GLIBC_TUNABLES``, ``NPY_DISABLE_CPU_FEATURES``,
  ``OPENBLAS_CORETYPE``), and a probe -- a hash of the last bits of libm's and numpy's
  results at fixed points and of a matrix product, which differ where their code paths do.

A result of a user's design is keyed, besides, by :func:`canonical` of the objects it is computed
from (sympy's exact ``srepr`` of every expression and the numbers the objects were built with), so
two processes that build the same design share its results and a design that differs in one
input never reads another's.

So a stored result is what this code computes on this machine (a bit-for-bit claim on one
machine, which is what the project allows), and a second floating-point environment reads and
writes its own entries.  A result is never read or written while a digits perturbation is active
(:func:`ssmc.digits.active_seed`): the study must see the perturbed computation.

Files are sealed like the generated modules (a first line with the hash of the rest), hold the
full key they were stored under (a file copied or renamed onto another key is refused), and are
written atomically, so a damaged, cut or misplaced file is detected, named in a one-line notice
and recomputed.  The warnings a computation gave are stored with its value and given again when
it is read back.  ``SSMC_MEMO=off`` switches the cache off for a process.
"""
from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import platform
import sys
import warnings
from pathlib import Path

__all__ = ["cached", "stored", "key", "canonical", "directory", "enabled", "fingerprint", "describe_machine"]

_PACKAGE = Path(__file__).resolve().parent


def _package_text():
    h = hashlib.sha256()
    for p in sorted(_PACKAGE.rglob("*.py")):
        h.update(str(p.relative_to(_PACKAGE)).encode() + b"\x00")
        h.update(p.read_bytes() + b"\x00")
    return h.hexdigest()


#: The package's code as it was when this module was imported.
_PACKAGE_HASH = _package_text()


def _cpu():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("model name", "Model", "Hardware")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe_machine():
    """The processor and numpy's best SIMD kernels here, e.g. ``"AMD EPYC; numpy AVX512_ICL
    (numpy 2.4.6)"``: what a record of where something ran names (``dev/digits_study.py``,
    ``dev/execute.py``).

    Returns
    -------
    str
    """
    import numpy as np

    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        best = [d for d in __cpu_dispatch__ if __cpu_features__.get(d)]
    except ImportError:
        best = []
    return f"{_cpu()}; numpy {best[-1] if best else 'baseline'} (numpy {np.__version__})"


_PROBE = []


def _fp_probe():
    """A hash of results whose last bits depend on libm's and numpy's code paths (computed
    once per process)."""
    if not _PROBE:
        _PROBE.append(_compute_fp_probe())
    return _PROBE[0]


def _compute_fp_probe():
    import numpy as np

    xs = [0.1 + 0.37 * k for k in range(200)]
    vals = [f(x) for x in xs for f in (math.exp, math.log, math.sin, math.cos, math.tanh, math.atan)]
    a = np.linspace(-3.0, 3.0, 4001)
    arrs = [np.tanh(a), np.exp(a), np.sin(a), np.log1p(np.abs(a)), np.sqrt(np.abs(a))]
    m = np.sin(np.arange(64.0 * 64.0)).reshape(64, 64)
    arrs.append((m @ m).ravel())
    h = hashlib.sha256(np.array(vals).tobytes())
    for v in arrs:
        h.update(np.ascontiguousarray(v).tobytes())
    return h.hexdigest()


def fingerprint():
    """A short hash of this machine's floating-point behaviour: the processor architecture and
    the last bits of libm's and numpy's results at fixed points and of a matrix product.  Two
    environments with the same fingerprint compute those bits alike; another CPU, libm or set of
    numpy kernels (``NPY_DISABLE_CPU_FEATURES``, ``GLIBC_TUNABLES``) almost always changes it.
    The book records the fingerprint of the environment that executed its notebooks
    (``book/executed_on.json``, ``dev/execute.py``).

    Returns
    -------
    str
        16 hexadecimal digits, computed once per process.
    """
    if not _FINGERPRINT:
        _FINGERPRINT.append(hashlib.sha256((platform.machine() + "\x00" + _fp_probe()).encode()).hexdigest()[:16])
    return _FINGERPRINT[0]


_FINGERPRINT = []
_MACHINE = []


def _machine():
    if not _MACHINE:
        import numba
        import numpy
        import scipy
        import sympy

        parts = [sys.version, numpy.__version__, scipy.__version__, sympy.__version__, numba.__version__,
                 platform.machine(), platform.system(), _cpu(), _fp_probe()]
        parts += [f"{v}={os.environ.get(v, '')}" for v in ("GLIBC_TUNABLES", "NPY_DISABLE_CPU_FEATURES",
                                                           "OPENBLAS_CORETYPE")]
        _MACHINE.append("\x00".join(parts))
    return _MACHINE[0]


def key(name, *parts):
    """The cache key of result ``name`` with extra ``parts`` (strings): the package's code, the
    libraries' versions and this machine's floating-point behaviour, hashed.

    Parameters
    ----------
    name : str
        The result's name.
    *parts : object
        What else the result depends on (converted with ``str``).

    Returns
    -------
    str
        24 hexadecimal digits.
    """
    return _full_key(name, parts)[:24]


def _full_key(name, parts):
    text = "\x00".join([name, _PACKAGE_HASH, _machine(), *map(str, parts)])
    return hashlib.sha256(text.encode()).hexdigest()


def canonical(*objects):
    """A text that determines ``objects`` exactly: what a result computed from them is keyed by.

    Sympy expressions and matrices are written by ``sympy.srepr`` (exact: symbols with their
    assumptions, rationals as fractions, floats with all their digits); numbers by ``repr``; arrays
    by their dtype, shape and values; sequences and dicts element by element; the package's
    objects (systems, regions, barriers, energy functions, manifolds) by the inputs they were built
    from.  Two objects built from the same inputs give the same text in any process.

    Parameters
    ----------
    *objects : object
        Sympy objects, numbers, strings, None, numpy arrays, lists, tuples, dicts of these, and
        objects with a ``canonical_inputs()`` method (the package's regions, systems, barriers,
        energy functions and manifolds: the inputs they were built from).

    Returns
    -------
    str

    Raises
    ------
    TypeError
        For an object of another type: a result is never keyed by an object's identity.
    """
    return "(" + ",".join(_canonical(o) for o in objects) + ")"


def _canonical(o):
    import numpy as np
    import sympy as sp

    if o is None or isinstance(o, (bool, str)):
        return repr(o)
    if isinstance(o, (np.integer, np.floating, np.bool_)):
        return f"{type(o).__name__}:{o!r}"
    if isinstance(o, (int, float)):
        return repr(o)
    if isinstance(o, numbers.Number) and not isinstance(o, sp.Basic):   # Fraction, Decimal, complex
        return f"{type(o).__module__}.{type(o).__qualname__}:{o!r}"
    if isinstance(o, (sp.Basic, sp.MatrixBase)):
        return sp.srepr(o)
    if isinstance(o, np.ndarray):
        return f"array({o.dtype.str},{o.shape},{o.tolist()!r})"
    if isinstance(o, (list, tuple)):
        inner = ",".join(map(_canonical, o))
        return f"[{inner}]" if isinstance(o, list) else f"({inner})"
    if isinstance(o, dict):
        items = sorted(o.items(), key=lambda kv: repr(kv[0]))
        return "{" + ",".join(f"{_canonical(k)}:{_canonical(v)}" for k, v in items) + "}"
    inputs = getattr(o, "canonical_inputs", None)     # the package's objects: what they were built from
    if callable(inputs):
        return type(o).__name__ + canonical(*inputs())
    raise TypeError(f"memo.canonical: no canonical text for a {type(o).__name__}")


def enabled():
    """Whether results are read and written: not with ``SSMC_MEMO=off``, not while a digits
    perturbation is active.

    Returns
    -------
    bool

    Raises
    ------
    SSMCError
        When ``SSMC_MEMO`` is set to something other than on/off (``on``, ``1``, ``yes``,
        ``true``; ``off``, ``0``, ``no``, ``false``; case and spaces ignored).
    """
    from . import digits

    value = os.environ.get("SSMC_MEMO", "").strip().lower()
    if value in ("off", "0", "no", "false"):
        return False
    if value not in ("", "on", "1", "yes", "true"):
        from .errors import SSMCError

        raise SSMCError(f"SSMC_MEMO: expected on or off, got {os.environ['SSMC_MEMO']!r}; unset it to keep "
                        "results on disk, SSMC_MEMO=off to compute them in every process")
    return digits.active_seed() is None


# Values are JSON with tuples kept apart from lists and non-finite floats spelled out, so a
# value read back equals the value stored (floats by their shortest repr, which round-trips).
def _encode(v):
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, int):
        return {"int": str(v)}
    if isinstance(v, float):
        return v if math.isfinite(v) else {"float": repr(v)}
    if isinstance(v, tuple):
        return {"tuple": [_encode(x) for x in v]}
    if isinstance(v, list):
        return [_encode(x) for x in v]
    if isinstance(v, dict) and all(isinstance(k, str) for k in v):
        return {"dict": {k: _encode(x) for k, x in v.items()}}
    from .errors import SSMCError

    raise SSMCError(f"memo: cannot store a value of type {type(v).__name__}; "
                    "return None, bool, int, float, str, or lists, tuples and str-keyed dicts of these")


def _decode(v):
    if isinstance(v, list):
        return [_decode(x) for x in v]
    if isinstance(v, dict):
        (tag, x), = v.items()
        if tag == "int":
            return int(x)
        if tag == "float":
            return float(x)
        if tag == "tuple":
            return tuple(_decode(y) for y in x)
        return {k: _decode(y) for k, y in x.items()}
    return v


SEAL = "ssmc-memo-sha256: "
_KEEP = 12   # entries kept per name (older ones, of earlier code, are removed)


def _read(path, full_key):
    """``(True, (value, warnings))`` stored at ``path`` under ``full_key``, or ``(False, reason)``
    when it is missing, damaged or stored under another key."""
    try:
        text = path.read_text()
    except (FileNotFoundError, NotADirectoryError):
        return False, None
    except (OSError, UnicodeDecodeError) as exc:
        return False, f"could not be read ({exc})"
    head, _, body = text.partition("\n")
    if not (head.startswith(SEAL) and head[len(SEAL):] == hashlib.sha256(body.encode()).hexdigest()):
        return False, "failed verification (damaged or incomplete)"
    try:
        entry = json.loads(body)
        if not (isinstance(entry, dict) and set(entry) == {"key", "value", "warnings"}):
            return False, "is not an entry of this cache"
        if entry["key"] != full_key:
            return False, "was stored under another key (copied or renamed)"
        return True, (_decode(entry["value"]), [tuple(w) for w in entry["warnings"]])
    except (ValueError, TypeError, AttributeError) as exc:
        return False, f"did not decode ({type(exc).__name__})"


#: Memo directories that are files: said once per process, then not tried again.
_UNWRITABLE = set()


def _write(path, full_key, value, caught=()):
    from .codegen import notice

    body = json.dumps({"key": full_key, "value": _encode(value), "warnings": [list(w) for w in caught]},
                      allow_nan=False, separators=(",", ":"))
    from .files import write_atomic

    if path.parent in _UNWRITABLE:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, SEAL + hashlib.sha256(body.encode()).hexdigest() + "\n" + body)
    except OSError as exc:   # a full or read-only disk: the result stands, it is just not kept
        if path.parent.exists() and not path.parent.is_dir():
            _UNWRITABLE.add(path.parent)    # said once: every later result would fail the same way
            notice(f"could not store {path.name}: {path.parent} is not a directory (SSMC_MEMO_DIR, or the memo "
                   f"directory of the cache); results are recomputed in every process until it is one")
            return
        notice(f"could not store {path.name} in {path.parent} ({exc.strerror or exc}); "
                "it will be recomputed next time")
        return
    def mtime(p):
        try:
            return p.stat().st_mtime
        except OSError:   # removed meanwhile by another process
            return 0.0
    old = sorted(path.parent.glob(path.name.split("-")[0] + "-*.json"), key=mtime)
    for p in old[:-_KEEP]:
        try:
            p.unlink()
        except OSError:
            pass


def directory():
    """Where the results are kept: ``$SSMC_MEMO_DIR`` when set (``make nbval`` and ``make
    test-portable`` start each run on an empty one, so the notebooks' outputs are computed, not
    read), else ``memo`` in :func:`ssmc.codegen.cache_dir`.

    Returns
    -------
    pathlib.Path
    """
    own = os.environ.get("SSMC_MEMO_DIR", "").strip()
    if own:
        return Path(own)
    from .codegen import cache_dir

    return Path(cache_dir()) / "memo"


def _path(name, parts):
    full = _full_key(name, parts)
    return directory() / f"{name}-{full[:24]}.json", full


#: The warning categories a stored computation's warnings are given again with (others are
#: given again as UserWarning).
def _category(name):
    from .errors import SSMCWarning

    return {"SSMCWarning": SSMCWarning, "RuntimeWarning": RuntimeWarning}.get(name, UserWarning)


def _replay(caught):
    from .errors import warn

    for category, message in caught:
        warn(message, _category(category))


def stored(name, *parts, default=None):
    """The value :func:`cached` stored for ``(name, *parts)``, or ``default`` when none is
    stored, the file is damaged, or the cache is off (:func:`enabled`).  Computes nothing.

    Parameters
    ----------
    name : str
        The result's name.
    *parts : object
        What else it depends on, as given to :func:`cached`.
    default : object, optional
        What to return when nothing is stored (default None).

    Returns
    -------
    object

    Raises
    ------
    SSMCError
        When ``SSMC_MEMO`` is refused (:func:`enabled`).
    """
    if not enabled():
        return default
    ok, value = _read(*_path(name, parts))
    return value[0] if ok else default


def cached(name, compute, *parts, refresh=False):
    """``compute()``, stored on disk under :func:`key` ``(name, *parts)`` and read back by later
    processes.

    Parameters
    ----------
    name : str
        The result's name (letters, digits, ``.`` and ``_``); the file is ``<name>-<key>.json``.
    compute : callable
        Returns the value: ``None``, bool, int, float, str, and lists, tuples and str-keyed dicts
        of these.
    *parts : str
        Anything else the value depends on (none for a result of the package alone).
    refresh : bool
        Compute afresh and store the result, whatever is stored.

    Returns
    -------
    value
        Equal to ``compute()``'s value, tuples and lists as they were.  The warnings ``compute()``
        gave are given again when the value is read back.
    """
    if not enabled():
        return compute()
    from .codegen import notice

    path, full = _path(name, parts)
    if not refresh:
        ok, value = _read(path, full)
        if ok:
            _replay(value[1])
            return value[0]
        if value is not None:
            notice(f"cached result {path.name} {value}; recomputed")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        value = compute()
    kept = [(type(w.message).__name__ if isinstance(w.message, Warning) else w.category.__name__, str(w.message))
            for w in caught]
    _write(path, full, value, kept)
    from .errors import warn

    for w in caught:      # given to the caller as they came, from the caller's line
        warn(w.message, w.category)
    return value
