"""What the commands of the command line share: strict JSON out, and sizes in.

:mod:`ssmc.cli` (``check``, ``simulate``, ``figures``) and :mod:`ssmc.cli_map` (``map``) both
sit on this module, so neither imports the other's internals.
"""
from __future__ import annotations

import json
import math
import re

from .errors import SSMCError


def strict(v):
    """``v`` with every non-finite float replaced by ``None`` (JSON has no NaN or Infinity)."""
    import numpy as np

    if isinstance(v, dict):
        return {k: strict(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [strict(x) for x in v]
    if isinstance(v, np.ndarray):
        return strict(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def dumps(obj, **kw):
    """Strict JSON: a non-finite number becomes null (the verdict and reason say why)."""
    return json.dumps(strict(obj), allow_nan=False, **kw)


_BYTES = re.compile(r"^\s*(\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*([KMGT]i?B?|B)?\s*$", re.I)


def parse_bytes(text):
    """``'2GiB'``, ``'512M'``, ``'1.5 GiB'`` or ``'1000000'`` as a number of bytes (K, M, G, T
    are powers of 1024, with or without ``iB``)."""
    mm = _BYTES.match(str(text))
    if not mm:
        raise SSMCError(f"--max-memory: expected a size such as 2GiB, 512MiB or 1000000 (bytes), got {text!r}")
    value = float(mm.group(1))
    unit = (mm.group(2) or "B").upper()[0]
    b = value * {"B": 1, "K": 2 ** 10, "M": 2 ** 20, "G": 2 ** 30, "T": 2 ** 40}[unit]
    if not 1 <= b < 2 ** 62:
        raise SSMCError(f"--max-memory: must be between 1 byte and 4 EiB, got {text!r}")
    from .records import check_max_memory

    return check_max_memory(int(b), "--max-memory")


#: The safety filters' options of ``simulate`` and ``map``: option, parameter of
#: :class:`ssmc.filters.SafetyFilter`, and whether it must be positive (else: any finite number).
FILTER_OPTIONS = (("--cbf-alpha", "cbf_alpha", True), ("--issf-eps", "issf_eps", True),
                  ("--tissf-eps0", "tissf_eps0", True), ("--tissf-rate", "tissf_rate", False),
                  ("--cbf-tol", "a_tol", None))


def add_filter_options(p):
    """The safety filters' options (:data:`FILTER_OPTIONS` and ``--robust-term``) on the parser ``p``."""
    g = p.add_argument_group("safety filters (--controller cbf-qp, robust-cbf, issf or tissf)")
    g.add_argument("--cbf-alpha", type=float, metavar="A", help="alpha > 0 of alpha(psi) = alpha psi (default 1)")
    g.add_argument("--issf-eps", type=float, metavar="E", help="ISSf's eps > 0 (issf; default 1)")
    g.add_argument("--tissf-eps0", type=float, metavar="E0", help="eps0 > 0 of eps(psi) = eps0 exp(rate psi) (tissf; default 1)")
    g.add_argument("--tissf-rate", type=float, metavar="R", help="rate of eps(psi) = eps0 exp(rate psi) (tissf; default 1)")
    g.add_argument("--cbf-tol", type=float, metavar="T",
                   help="an active constraint with ||L_g psi|| <= T is infeasible (default 1e-9)")
    g.add_argument("--robust-term", action="store_true",
                   help="add the unit-vector robust term (no phi) to the CLF law before filtering (tier B)")


def filter_kwargs(args):
    """The safety filter's parameters given on the command line, checked (one line naming the
    option for a bad value, or for a filter option given with another law)."""
    from .errors import check_number
    from .filters import FILTERS

    out = {}
    for option, name, positive in FILTER_OPTIONS:
        v = getattr(args, name if name != "a_tol" else "cbf_tol")
        if v is None:
            continue
        if positive is None:
            out[name] = check_number(option, v, nonnegative=True)
        else:
            out[name] = check_number(option, v, positive=positive)
    if args.robust_term:
        out["robust_term"] = True
    if out and args.controller not in FILTERS:
        given = [o for o, n, _ in FILTER_OPTIONS if n in out] + (["--robust-term"] if args.robust_term else [])
        raise SSMCError(f"{', '.join(given)}: options of a safety filter (--controller {', '.join(FILTERS)}), not of "
                        f"--controller {args.controller}")
    for option, name, owner in (("--issf-eps", "issf_eps", "issf"), ("--tissf-eps0", "tissf_eps0", "tissf"),
                                ("--tissf-rate", "tissf_rate", "tissf")):
        if name in out and args.controller != owner:
            raise SSMCError(f"{option}: an option of --controller {owner}, not of --controller {args.controller}")
    return out
