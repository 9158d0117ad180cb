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
