#!/usr/bin/env python3
"""Does the second floating-point environment really differ from the default one here?

``make test-portable`` reruns nbval in a second floating-point environment on the same machine,

    GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX NPY_DISABLE_CPU_FEATURES=X86_V3

which moves glibc's libm (CPython's ``math`` and numba-compiled code) and numpy's own SIMD
kernels to other code paths.  That run only means something if the two environments compute
different last bits.  This probe checks it first: it computes a fixed set of numbers in two
subprocesses, one in the current environment and one with the second environment's variables
added, hashes the raw bytes of each result (SHA-256) and says which of them differ:

    math.exp, math.sin, math.tanh   CPython's math module over fixed points (glibc's libm)
    numpy.exp, numpy.tanh           numpy ufuncs over a fixed array (numpy's SIMD kernels or libm)
    numpy.matmul                    a fixed 256 x 256 matrix product (OpenBLAS)
    numba                           exp, sin, tanh in numba-compiled code (libm, as the loop uses)

It prints one line.  It exits 1, with one line saying why, when no probe differs (a CPU without
AVX2/FMA, or no glibc, e.g. macOS or Windows: the variables do nothing there), or when numpy
refuses the environment (NPY_DISABLE_CPU_FEATURES naming a baseline feature, for instance).
OPENBLAS_CORETYPE and every other variable are inherited unchanged by both subprocesses.

Usage:
    fp_probe.py [--env "NAME=VALUE ..."] [--only PROBE,...] [--json]

``--env ""`` makes the second environment the default one: the failure path.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

DEFAULT_ENV = "GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX NPY_DISABLE_CPU_FEATURES=X86_V3"
PROBES = ("math.exp", "math.sin", "math.tanh", "numpy.exp", "numpy.tanh", "numpy.matmul", "numba")
N_POINTS = 20_001  # fixed points per function
TIMEOUT = 300      # seconds per subprocess (numba compiles once in each)


# --------------------------------------------------------------------------- the child
def _points(lo: float, hi: float, n: int = N_POINTS) -> list[float]:
    """n fixed points in [lo, hi]: +, *, / only, each correctly rounded, so the same everywhere."""
    return [lo + (hi - lo) * (i / (n - 1)) for i in range(n)]


def _child(names: list[str]) -> int:
    """Compute the probes named, print {name: sha256} and the context as JSON on stdout."""
    import hashlib
    import math
    import struct
    import warnings

    def sha(data: bytes) -> str:
        return hashlib.sha256(data).hexdigest()

    def sha_floats(vals: list[float]) -> str:
        return sha(struct.pack(f"<{len(vals)}d", *vals))

    out: dict = {"hashes": {}, "notes": []}
    x_exp = _points(-700.0, 700.0)   # exp over its whole finite range
    x_sin = _points(-1000.0, 1000.0)  # several hundred periods: the reduction matters
    x_tanh = _points(-2.0, 2.0)      # where tanh computes (its paths differ in ~0.1% of points)
    fns = {"math.exp": (math.exp, x_exp), "math.sin": (math.sin, x_sin), "math.tanh": (math.tanh, x_tanh)}
    for name in names:
        if name in fns:
            f, xs = fns[name]
            out["hashes"][name] = sha_floats([f(x) for x in xs])
    if not any(n.startswith("numpy") or n == "numba" for n in names):
        print(json.dumps(out))
        return 0

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            import numpy as np
        except Exception as exc:  # numpy refuses NPY_DISABLE_CPU_FEATURES / NPY_ENABLE_CPU_FEATURES
            msg = " ".join(str(exc).split())
            if "Original error was:" in msg:
                msg = msg.split("Original error was:")[-1].strip()
            out["numpy_error"] = msg
            print(json.dumps(out))
            return 3
    for w in caught:  # numpy ignores names it does not dispatch on, with an ImportWarning
        if "CPU_FEATURES" in str(w.message):
            out["notes"].append("numpy: " + " ".join(str(w.message).split()))
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as feats
    out["numpy_simd"] = sorted(k for k, v in feats.items() if v)

    if "numpy.exp" in names:
        out["hashes"]["numpy.exp"] = sha(np.exp(np.array(x_exp)).tobytes())
    if "numpy.tanh" in names:
        out["hashes"]["numpy.tanh"] = sha(np.tanh(np.array(x_tanh)).tobytes())
    if "numpy.matmul" in names:
        i = np.arange(256.0)
        a = ((i[:, None] * 7 + i[None, :] * 13) % 97 - 48) / 17.0  # exact small-integer ratios
        b = ((i[:, None] * 11 + i[None, :] * 5) % 89 - 44) / 13.0
        out["hashes"]["numpy.matmul"] = sha((a @ b).tobytes())
    if "numba" in names:
        try:
            import numba
        except ImportError:
            out["notes"].append("numba: not installed, not probed")
        else:
            @numba.njit(cache=False)
            def kernel(xe, xs, xt):
                r = np.empty(3 * xe.size)
                for k in range(xe.size):
                    r[3 * k] = math.exp(xe[k])
                    r[3 * k + 1] = math.sin(xs[k])
                    r[3 * k + 2] = math.tanh(xt[k])
                return r
            out["hashes"]["numba"] = sha(kernel(np.array(x_exp), np.array(x_sin), np.array(x_tanh)).tobytes())
    print(json.dumps(out))
    return 0


# --------------------------------------------------------------------------- the parent
@dataclass
class Result:
    """What the probe found; ``line`` is the one line it prints, ``ok`` its verdict."""
    ok: bool
    line: str
    differ: list[str] = field(default_factory=list)
    same: list[str] = field(default_factory=list)
    env: dict[str, str] = field(default_factory=dict)
    default: dict = field(default_factory=dict)
    second: dict = field(default_factory=dict)


def parse_env(text: str) -> dict[str, str]:
    """'A=1 B=x,y' -> {'A': '1', 'B': 'x,y'} (shell-like words; every word must be NAME=VALUE)."""
    env = {}
    for word in shlex.split(text or ""):
        name, sep, value = word.partition("=")
        if not sep or not name:
            raise ValueError(f"not NAME=VALUE: {word!r}")
        env[name] = value
    return env


def run_child(names: list[str], extra: dict[str, str], python: str) -> dict:
    env = {**os.environ, **extra}
    env.pop("SSMC_PERTURB_SEED", None)  # never perturbed: the probe compares environments only
    proc = subprocess.run([python, os.path.abspath(__file__), "--child", ",".join(names)],
                          env=env, capture_output=True, text=True, timeout=TIMEOUT)
    try:
        data = json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        tail = (proc.stderr.strip().splitlines() or [f"exit {proc.returncode}, no output"])[-1]
        data = {"crash": f"exit {proc.returncode}: {tail.strip()}"}
    return data


def _describe(env: dict[str, str]) -> str:
    return " ".join(f"{k}={v}" for k, v in env.items()) or "nothing"


def _why_no_difference(env: dict[str, str], default: dict, second: dict) -> str:
    """Why the two environments agree here, as a clause for the failure line."""
    if not env:
        return "the second environment sets no variable, so it is the default environment"
    reasons = []
    system, machine = platform.system(), platform.machine().lower()
    libc = platform.libc_ver()[0]
    if "GLIBC_TUNABLES" in env:
        if system != "Linux" or libc != "glibc":
            reasons.append(f"GLIBC_TUNABLES does nothing on {system} {machine} (no glibc)")
        elif machine not in ("x86_64", "amd64"):
            reasons.append(f"glibc.cpu.hwcaps -AVX2,-FMA names x86 features, this is {machine}")
        else:
            flags = _cpu_flags()
            missing = [f for f in ("avx2", "fma") if flags is not None and f not in flags]
            if missing:
                reasons.append(f"this CPU has no {'/'.join(m.upper() for m in missing)}: "
                               "glibc already takes the paths the tunables select")
    if "NPY_DISABLE_CPU_FEATURES" in env:
        notes = [n for n in second.get("notes", []) if n.startswith("numpy:")]
        if notes:
            reasons.append(notes[0].replace("numpy: During parsing environment variable: "
                                            "'NPY_DISABLE_CPU_FEATURES': ", "numpy ignores it: "))
        elif default.get("numpy_simd") == second.get("numpy_simd"):
            reasons.append("numpy's active SIMD features are the same in both")
    if not reasons:
        reasons.append("libm and numpy take code paths here that give the same bits")
    return "; ".join(reasons)


def _cpu_flags() -> set[str] | None:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return None


def probe(second_env: dict[str, str] | None = None, names: list[str] | tuple[str, ...] = PROBES,
          python: str = sys.executable) -> Result:
    """Compute the probes in the current environment and with ``second_env`` added; compare."""
    env = parse_env(DEFAULT_ENV) if second_env is None else dict(second_env)
    names = list(names)
    unknown = [n for n in names if n not in PROBES]
    if unknown:
        raise ValueError(f"unknown probe(s) {', '.join(unknown)}; known: {', '.join(PROBES)}")
    with ThreadPoolExecutor(2) as pool:  # both subprocesses at once (numba compiles in each)
        fa = pool.submit(run_child, names, {}, python)
        fb = pool.submit(run_child, names, env, python)
        default, second = fa.result(), fb.result()
    res = Result(ok=False, line="", env=env, default=default, second=second)
    desc = _describe(env)
    for label, data in (("default", default), ("second", second)):
        if "numpy_error" in data:
            where = "even in the default environment" if label == "default" else f"under {desc}"
            res.line = f"fp_probe: FAILED -- numpy refuses to start {where}: {data['numpy_error']}"
            return res
        if "crash" in data:
            res.line = f"fp_probe: FAILED -- the probe crashed in the {label} environment ({data['crash']})"
            return res
    ha, hb = default["hashes"], second["hashes"]
    res.differ = [n for n in names if n in ha and n in hb and ha[n] != hb[n]]
    res.same = [n for n in names if n in ha and n in hb and ha[n] == hb[n]]
    if not res.differ:
        res.line = (f"fp_probe: FAILED -- no probe differs between the default environment and {desc} "
                    f"({_why_no_difference(env, default, second)}); a portable run here would only "
                    f"repeat the default one")
        return res
    res.ok = True
    res.line = (f"fp_probe: {len(res.differ)} of {len(res.differ) + len(res.same)} probes differ under "
                f"{desc}: {', '.join(res.differ)}"
                + (f"; the same: {', '.join(res.same)}" if res.same else ""))
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default=DEFAULT_ENV,
                    help='the second environment, "NAME=VALUE ..." (default: %(default)s); "" = none')
    ap.add_argument("--only", default=",".join(PROBES), help="comma-separated probes (default: all)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        return _child([n for n in args.child.split(",") if n])
    try:
        env = parse_env(args.env)
        names = [n.strip() for n in args.only.split(",") if n.strip()]
        res = probe(env, names)
    except (ValueError, subprocess.TimeoutExpired) as exc:
        print(f"fp_probe: FAILED -- {exc}")
        return 2
    if args.json:
        print(json.dumps({"ok": res.ok, "line": res.line, "differ": res.differ, "same": res.same,
                          "env": res.env, "default": res.default, "second": res.second}, indent=1))
    else:
        print(res.line)
    return 0 if res.ok else 1


if __name__ == "__main__":
    sys.exit(main())
