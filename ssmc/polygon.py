"""Safety on the whole Euler polygon of a run: the barrier margin over every segment, and the first crossing into ``D`` between two steps.

The Euler solution is the polygon through the steps.  :func:`margin_every_step` searches it
from the recorded states of a run (any ``record_every``), repeating bit for bit the stretches
that could hold the minimum or a crossing; :func:`margin_from_records` does the same when
every step is recorded, looking the stretches up instead.  :func:`polygon_end` says where the
polygon of a run that failed ends.  Used by :func:`ssmc.simulation.simulate` and
:mod:`ssmc.batch`.
"""
from __future__ import annotations

import numpy as np

from . import loop_codes, metrics
from .errors import SSMCError

#: A stretch of a run that could hold the minimum is repeated recording every step if it has
#: at most ``FINE`` steps, else split into ``SPLIT`` recorded pieces (and those refined again).
FINE, SPLIT = 4096, 64

#: Segments between two steps are searched this many at a time (their pieces are the working
#: memory of :func:`ssmc.metrics.polygon_minimum`).
_SEGMENTS = 256

#: Bytes per recorded step of the margin search (:func:`margin_every_step`): the signed
#: distance, the step index, the path length and the bound of each stretch, and a flag.
SEARCH_BYTES = 40


def polygon_end(code, steps, x_end, path_tail, X, rec):
    """Where the Euler polygon of a run ends, as ``(step, state, path since the last record)``:
    at its last state ``x_end``, unless that is not finite or escaped the divergence box (the
    escaping step is not followed); then at its last recorded state, ``X[-1]`` (``X`` recorded
    every ``rec``-th step)."""
    if np.all(np.isfinite(x_end)) and code != loop_codes.STATUS_DIVERGED:
        return steps, np.asarray(x_end, dtype=float), float(path_tail)
    return (len(X) - 1) * rec, X[-1], 0.0


class _Search:
    """The state of one search of :func:`margin_every_step`: the best exact margin so far and
    the first crossing, refined level by level."""

    def __init__(self, unsafe, margin, slack, segment, best, entry):
        self.unsafe, self.margin, self.slack, self.segment = unsafe, margin, slack, segment
        # best: the smallest exact (refined) margin so far, where (a fractional step) and the state.
        # The bounds below come from sampled distances, which exceed the exact ones by sample_gap at
        # most: slack
        self.best = best
        self.entry = entry          # the crossing, the limit

    def wanted(self, low, ka):
        """Which stretches with lower bound ``low``, starting at step ``ka``, could matter."""
        best, entry, slack = self.best, self.entry, self.slack
        return (self.margin and low < best[0] + slack) | ((low < slack) & (ka < entry[1]))

    def segments(self, kk, xx, ssd):
        """The single steps among the stretches of one level: their segments."""
        unsafe, margin, best, entry = self.unsafe, self.margin, self.best, self.entry
        one = np.flatnonzero(np.diff(kk) == 1)
        if not len(one):
            return
        a, b = xx[one], xx[one + 1]
        # lower bounds of the rows (from their sampled distances, refined where they could be below
        # the best), then of the segments (Lipschitz and concavity, ssmc.metrics)
        lower = metrics.lower_bounds(unsafe, xx, ssd, best[0] if margin else -np.inf)
        low, _ = metrics.piece_bounds(a, b, lower[one], lower[one + 1])
        c_min = (low < best[0]) if margin else np.zeros(len(one), dtype=bool)
        c_in = (low <= 0) & (kk[one] < entry[1]) & (ssd[one] > 0) & (ssd[one + 1] > 0)
        c_all = np.flatnonzero(c_min | c_in)
        # in chunks of _SEGMENTS (a bounded working memory), the most promising first
        c_all = c_all[np.argsort(low[c_all], kind="stable")]
        for lo in range(0, len(c_all), _SEGMENTS):
            c = np.sort(c_all[lo:lo + _SEGMENTS])
            keep = (c_in[c] & (kk[one[c]] < entry[1])) | (c_min[c] & (low[c] < best[0]))
            c = c[keep]
            if not len(c):
                continue
            self.chunk(kk, one, a, b, c, c_in, c_min, xx)

    def chunk(self, kk, one, a, b, c, c_in, c_min, xx):
        """One chunk ``c`` of the segments ``one`` of a level: its crossing and its minimum."""
        unsafe, margin, best, entry = self.unsafe, self.margin, self.best, self.entry
        # the exact values at the segments' ends, once per step
        ends, where = np.unique(np.concatenate([one[c], one[c] + 1]), return_inverse=True)
        v_end, f_end = metrics.exact_signed(unsafe, xx[ends])
        vA, vB = v_end[where[:len(c)]], v_end[where[len(c):]]
        fA, fB = f_end[where[:len(c)]], f_end[where[len(c):]]
        e = np.flatnonzero(c_in[c] & (kk[one[c]] < entry[1]))
        if len(e):
            hit = metrics.polygon_entry(unsafe, a[c[e]], b[c[e]], vA[e], vB[e], fA[e], fB[e])
            if hit is not None:
                k = float(kk[one[c[e[hit[0]]]]]) + hit[1]
                if entry[0] is None or k < entry[0]:
                    entry[0] = k
                    entry[1] = int(kk[one[c[e[hit[0]]]]])
        mm = np.flatnonzero(c_min[c])
        if margin and len(mm):
            found = metrics.polygon_minimum(unsafe, a[c[mm]], b[c[mm]], vA[mm], vB[mm], fA[mm], fB[mm], best[0])
            if found is not None:
                best[:] = [found[0], float(kk[one[c[mm[found[1]]]]]) + found[2]]

    def refine(self, ks, state, sd, P):
        """Repeat, at a finer recording, the stretches of one level that could matter."""
        lb = (sd[:-1] + sd[1:] - P) / 2
        cand = np.flatnonzero(self.wanted(lb, ks[:-1]) & (np.diff(ks) > 1))
        runs, c = [], 0
        while c < len(cand):                # runs of at most SPLIT consecutive stretches
            a = e = int(cand[c])
            c += 1
            while c < len(cand) and cand[c] == e + 1 and e + 1 - a < SPLIT:
                e = int(cand[c])
                c += 1
            runs.append((float(lb[a:e + 1].min()), a, e))
        for low, a, e in sorted(runs):      # the most promising first: the best falls sooner
            if not self.wanted(low, int(ks[a])):
                continue
            self.repeat(int(ks[a]), int(ks[e + 1]), state(a), state(e + 1))

    def repeat(self, ka, kb, xa, xb):
        """Repeat steps ``ka .. kb`` (from ``xa``; they must end at ``xb``) and search them."""
        unsafe, margin, best = self.unsafe, self.margin, self.best
        count = kb - ka
        # at most FINE + 1 rows per repeat (the memory budget counts one), and finer at every
        # level (a run of at most SPLIT stretches of s steps has count <= SPLIT s, so
        # r <= ceil(s / SPLIT) < s): it ends
        r = max(1, -(-count // FINE))
        Xs, Ls, xe, tail = self.segment(ka, xa, count, r)
        if not np.array_equal(xe, xb):
            raise SSMCError(f"simulate: repeating steps {ka}..{kb} did not reproduce the recorded state "
                            f"({xe.tolist()} != {np.asarray(xb).tolist()}); the loop is not deterministic here")
        sub_k = ka + r * np.arange(len(Xs), dtype=np.int64)
        sub_x, sub_p = Xs, np.asarray(Ls[1:], dtype=float)
        if sub_k[-1] != kb:
            sub_k = np.append(sub_k, kb)
            sub_x = np.vstack([Xs, xb])
            sub_p = np.append(sub_p, tail)
        ssd = metrics.signed_distances(unsafe, sub_x)
        if margin:
            near = np.flatnonzero(metrics.margin_bounds(unsafe, ssd)[0] <= best[0])   # could be below best
            if len(near):
                v, q = metrics.min_margin(unsafe, sub_x[near])
                q = int(near[q])
                if v < best[0] or (v == best[0] and sub_k[q] < best[1]):
                    best[:] = [float(v), float(sub_k[q])]
        self.segments(sub_k, sub_x, ssd)
        if r > 1:
            self.refine(sub_k, lambda j, sx=sub_x: sx[j], ssd, sub_p)


def margin_every_step(unsafe, X, L, rec, steps, x_end, path_tail, segment, *, margin=True, entry_before=None,
                      sd=None):
    """The smallest barrier margin over the Euler polygon of a run recorded every ``rec``-th
    step (every segment between two steps, not only the steps), and the first point where the
    polygon enters ``D`` between two steps outside it.

    Returns ``(value, k, entry)``: the margin and where it occurs as a fractional step ``k``
    (the point ``x_k + (k - floor k)(x_{k+1} - x_k)``; ``nan`` and ``None`` when ``margin`` is
    false), and the first crossing into ``D`` on a segment whose two steps lie outside it, as a
    fractional step before ``entry_before`` (the first step inside ``D``, if any), or ``None``.
    ``sd``: the sampled signed distances of the rows of ``X``, when the caller has them.

    The signed distance to ``dD`` is 1-Lipschitz, so along a stretch of the run between two
    known states ``a`` and ``b`` whose path has length ``P`` (``L``, measured by the loop at
    every step) no state is closer than ``(sd(a) + sd(b) - P) / 2``.  Stretches whose bound is
    below the smallest exact margin found so far (or below 0 before ``entry_before``: they could
    cross ``D``), with the slack of :func:`ssmc.metrics.sample_gap` for the sampled distances,
    are repeated bit for bit by ``segment`` (the same loop from the stretch's first state) at a
    finer recording, until every step of the stretches that remain is recorded.  The states of
    every level are measured exactly by :func:`ssmc.metrics.min_margin` (not only the one
    nearest the samples, which need not be the nearest to ``dD``), and the segments between two
    consecutive steps that could hold a smaller value, or a crossing, by
    :func:`ssmc.metrics.polygon_minimum` and :func:`ssmc.metrics.polygon_entry`; the smallest
    exact value is kept (the earliest on a tie).
    The repeat of each stretch must end at the state the run recorded there (checked).  The
    search keeps about 40 bytes per recorded step (:data:`SEARCH_BYTES`) and one repeat of at
    most ``FINE + 1`` recorded steps at a time.
    """
    x_end = np.asarray(x_end, dtype=float)
    ks = np.arange(len(X), dtype=np.int64) * rec
    sd = metrics.signed_distances(unsafe, X) if sd is None else np.asarray(sd, dtype=float)
    P = np.asarray(L[1:], dtype=float)
    if ks[-1] != steps:                     # the final state, after the last record
        ks = np.append(ks, steps)
        sd = np.append(sd, metrics.signed_distances(unsafe, x_end[None, :]))
        P = np.append(P, path_tail)
    slack = 2 * metrics.sample_gap(unsafe) + 1e-9
    top = lambda j: X[j] if j < len(X) else x_end   # noqa: E731
    best = [-np.inf, None]
    if margin:
        v, i = metrics.min_margin(unsafe, X)
        best = [float(v), float(ks[i])]
        if len(ks) > len(X):
            v = metrics.min_margin(unsafe, x_end[None, :])[0]
            if v < best[0]:
                best = [float(v), float(ks[-1])]
    entry = [None, steps + 1 if entry_before is None else int(entry_before)]   # the crossing, the limit
    search = _Search(unsafe, margin, slack, segment, best, entry)
    if rec == 1:
        search.segments(ks, np.vstack([X, x_end[None, :]]) if len(ks) > len(X) else X, sd)
    search.refine(ks, top, sd, P)
    return (best[0] if margin else np.nan), (best[1] if margin else None), entry[0]


def margin_from_records(unsafe, X, x_end, k_end, entry_before):
    """:func:`margin_every_step` for a run that recorded every step, ``X`` (a run that failed:
    up to its last finite state), whose polygon ends at step ``k_end`` in ``x_end``
    (:func:`polygon_end`): the stretches are looked up in the records instead of repeated.
    Returns ``(value, k, entry)`` as :func:`margin_every_step` does."""
    Xp = X if k_end == len(X) - 1 else np.vstack([X, x_end[None, :]])
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Xp, axis=0), axis=1))])
    A = 1 if len(Xp) <= FINE else FINE // 16

    def recorded(k_start, x_start, count, rec):
        """Steps ``k_start .. k_start + count`` of the records, every ``rec``-th."""
        rows = Xp[k_start:k_start + count + 1:rec]
        P_rows = np.diff(path[k_start:k_start + count + 1:rec], prepend=0.0)
        last = k_start + (len(rows) - 1) * rec
        return rows, P_rows, Xp[k_start + count], float(path[k_start + count] - path[last])

    anchors = Xp[::A]
    P_anchor = np.diff(path[::A], prepend=0.0)
    last = (len(anchors) - 1) * A
    return margin_every_step(unsafe, anchors, P_anchor, A, len(Xp) - 1, Xp[-1],
                             float(path[len(Xp) - 1] - path[last]), recorded, entry_before=entry_before)
