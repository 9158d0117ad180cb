"""What a run records, within a memory budget: how often to record, the record arrays, and the bit-for-bit repeat of a stretch of steps.

A run keeps every ``record_every``-th step; :func:`plan_records` thins the recording when the
time series and the summary would not fit the memory budget (:data:`DEFAULT_MAX_MEMORY`).
:func:`repeat_steps` runs a stretch of a run again with the same loop, for the margin search
of :mod:`ssmc.polygon`.
"""
from __future__ import annotations

import os

import numpy as np

from . import loop_codes, metrics
from .errors import check_count, SSMCError
from .polygon import FINE, SEARCH_BYTES

#: The default memory budget of one run (bytes): a fixed number, so that what is recorded does
#: not depend on the machine.  See :func:`plan_records`.
DEFAULT_MAX_MEMORY = 2 * 2 ** 30

#: A budget must hold at least this many recorded states (the summary reads the start, the end
#: and the last tenth of the run).
MIN_RECORDS = 20


def record_bytes(n, m):
    """Bytes of one recorded step: the time, the state (``n``), ``u``, ``u_nom``, ``sigma`` and
    ``phi`` (``m`` each), ``W0``, ``B``, the gain and the path length since the last record, as
    float64."""
    return 8 * (n + 4 * m + 5)


def row_bytes(n, m):
    return 8 * (16 * n + 8 * m + 32)


def summary_bytes(n, m, rows):
    """An upper bound of the summary's working memory over ``rows`` recorded steps: the margin
    and the item-4 reading evaluate functions :data:`ssmc.metrics.CHUNK` rows at a time.
    Measured with ``tracemalloc``: about 14 float64 temporaries per row for Example 2 (n = 2)
    and 19 for Example 3 (n = 3); the bound allows ``16 n + 8 m + 32``
    (``tests/application/test_faults.py`` checks it).  Plus one repeated stretch of the margin search
    (:func:`ssmc.polygon.margin_every_step`): at most ``FINE + 1`` recorded steps."""
    return min(rows, metrics.CHUNK + 1) * row_bytes(n, m) + (FINE + 1) * record_bytes(n, m)


def fmt_bytes(b):
    """``b`` bytes in words: ``'512 B'``, ``'3.2 MiB'``, ``'134 GiB'``."""
    for unit, size in (("EiB", 2 ** 60), ("PiB", 2 ** 50), ("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20),
                       ("KiB", 2 ** 10)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{int(b)} B"


def machine_memory():
    """This machine's physical memory in bytes, or ``None`` where the OS does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def check_max_memory(max_memory, name="max_memory"):
    """``max_memory`` as a whole number of bytes, refused (:class:`SSMCError`) unless it is at
    least 1 and at most this machine's memory (:func:`machine_memory`): a budget the machine
    cannot hold would let an allocation fail instead of the plan that fits."""
    b = check_count(name, max_memory)
    phys = machine_memory()
    if phys is not None and b > phys:
        raise SSMCError(f"{name}: {fmt_bytes(b)} is more than this machine's memory ({fmt_bytes(phys)}); "
                        f"give at most {fmt_bytes(phys)}, or leave the default ({fmt_bytes(DEFAULT_MAX_MEMORY)})")
    return b


def plan_records(nsteps, record_every, n, m, max_memory=DEFAULT_MAX_MEMORY):
    """How often a run of ``nsteps`` steps can record within ``max_memory`` bytes.

    Returns ``(k, rows, note)``: record every ``k``-th step (``k >= record_every``), ``rows``
    recorded states, and ``None`` or, when the budget forced a larger ``k``, one sentence
    saying so.  The estimate is :func:`record_bytes` and :data:`SEARCH_BYTES` per row plus
    :func:`summary_bytes`; the
    interpreter and the compiled code come on top.  Raises :class:`SSMCError` (with the
    numbers) when the budget cannot hold :data:`MIN_RECORDS` rows and the summary.
    """
    per = record_bytes(n, m) + SEARCH_BYTES
    rows = nsteps // record_every + 1
    need = rows * per + summary_bytes(n, m, rows)
    if need <= max_memory:
        return record_every, rows, None
    full = metrics.CHUNK + 1
    w = row_bytes(n, m)                         # per row, up to `full` rows
    fixed = (FINE + 1) * per                    # one repeated stretch of the margin search
    avail = max_memory - fixed
    fit = max(0, avail) // (per + w)
    if fit > full:
        fit = (avail - full * w) // per
    if fit < MIN_RECORDS + 1:       # (then at least MIN_RECORDS rows, whatever the rounding of k)
        least = fixed + (MIN_RECORDS + 1) * (per + w)
        raise SSMCError(f"max_memory: {fmt_bytes(max_memory)} cannot hold this run's summary ({MIN_RECORDS} recorded "
                        f"steps of {per} bytes and {w} bytes of working memory each, and {fmt_bytes(fixed)} for "
                        f"the margin's repeated stretches); give at least {fmt_bytes(least)} ({least} bytes)")
    k = max(record_every, -(-nsteps // (int(fit) - 1)))

    def fits(kk):
        r = nsteps // kk + 1
        return r * per + summary_bytes(n, m, r) <= max_memory
    while k > record_every and fits(k - 1):      # the smallest k that fits (the estimate above is safe)
        k -= 1
    rows = nsteps // k + 1
    note = (f"recording one step in {k:,}: all {nsteps + 1:,} steps would take {fmt_bytes(need)}, over the memory "
            f"budget of {fmt_bytes(max_memory)} (max_memory); entry into D, the verdict and the barrier margin are "
            f"still taken over every step and every segment between them, the item-4 reading along a nominal run "
            "comes from the recorded steps")
    return k, rows, note


def spare_bytes(rows, n, m, max_memory):
    """What a run recording ``rows`` steps leaves of ``max_memory`` once its records, the
    margin search and the summary are counted as in :func:`plan_records` (never negative): the
    room of the margin search's remembered distances (:func:`ssmc.distance.remembering`)."""
    return max(0, int(max_memory) - rows * (record_bytes(n, m) + SEARCH_BYTES) - summary_bytes(n, m, rows))


def record_arrays(rows, n, m):
    """The loop's record arrays for ``rows`` recorded steps, in the order ``run`` takes them: the
    state (n), ``u``, ``u_nom``, ``sigma``, ``phi`` (m each), ``W0``, ``B``, the gain and the path
    length since the previous record."""
    return [np.zeros((rows, n))] + [np.zeros((rows, m)) for _ in range(4)] + [np.zeros(rows) for _ in range(4)]


def kept_records(code, steps, rec):
    """How many recorded states a run of ``steps`` steps with loop status ``code``, recorded
    every ``rec``-th step, keeps: those up to its last step, or, for a run that failed, up to the
    step before (its last state is not a state of the run)."""
    return max(1, (steps - 1) // rec + 1) if code in loop_codes.FAILED_STATUSES else steps // rec + 1


def repeat_steps(mod, loop, k_start, x_start, count, rec, dt, nsteps, dt_last, div_lo, div_hi, n, m):
    """Repeat steps ``k_start .. k_start + count`` of a run of the generated module ``mod`` with the
    loop arguments ``loop`` (bit for bit: the loop is deterministic), recording every ``rec``-th;
    returns the recorded states, their path lengths, the last state and the path after the last
    record.  A repeat that ends where its run failed records up to the step before."""
    rows = count // rec + 1
    arrays = record_arrays(rows, n, m)
    st2 = np.zeros(len(loop_codes.STATS))
    last = dt_last if k_start + count == nsteps else dt
    xe = mod.run(np.array(x_start), k_start, dt, count, last, *loop, rec, False, 0.0, div_lo, div_hi, *arrays, st2)
    rows = min(rows, kept_records(int(st2[loop_codes.STATS.index("status")]), int(st2[loop_codes.STATS.index("steps")]), rec))
    return arrays[0][:rows], arrays[-1][:rows], xe, float(st2[loop_codes.STATS.index("path_since_record")])

