"""The general plots of any safe-SMC problem: phase portraits, time series and safety maps.

They work for any number of states ``n >= 2`` and inputs ``m >= 1``:

* :func:`phase_portrait` -- trajectories in the plane of two coordinates, with ``dX`` and the
  projection of ``D`` (its section for ``n = 2``, its shadow for ``n >= 3``: the points of the
  plane whose line along the other coordinates meets ``D``, sampled);
* :func:`time_series` -- ``||x||``, ``W0`` and, one panel per input, ``sigma`` (with ``phi``)
  and ``u``;
* :func:`plot_map` -- a safety map (:class:`ssmc.maps.SafetyMap`), one colour per verdict
  (:data:`VERDICT_COLORS`), in the plane of two coordinates.

Each returns a pyplot-free :class:`matplotlib.figure.Figure` in the style of
:mod:`ssmc.plotting` (its colours, :func:`ssmc.plotting.figure`), with the legend below the
panels, outside the data and the axis labels.
"""
from __future__ import annotations

import numpy as np

from .errors import SSMCError
from .plotting import COLORS, LABELS, LINESTYLES, figure


#: Colours of runs without a controller role (a qualitative palette, colour-blind safe).
PALETTE = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#000000", "#f0e442")
#: Start markers, one per run (cycled).
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _runs(runs):
    """``runs`` as ``[(trajectory, label, color, marker)]``: a Trajectory, or ``(trajectory, label)``
    or ``(trajectory, label, role)`` with ``role`` a key of :data:`COLORS`."""
    from .trajectory import Trajectory

    if isinstance(runs, Trajectory):
        runs = [runs]
    out = []
    for i, r in enumerate(runs):
        if isinstance(r, Trajectory):
            r = (r, f"run {i + 1}")
        if not (isinstance(r, (tuple, list)) and len(r) in (2, 3) and isinstance(r[0], Trajectory)):
            raise SSMCError(f"runs: entry {i} must be a Trajectory or (trajectory, label[, role]), got {r!r:.80}")
        tr, label = r[0], str(r[1])
        role = r[2] if len(r) == 3 else None
        if role is not None and role not in COLORS:
            raise SSMCError(f"runs: entry {i} has role {role!r}; expected one of {', '.join(COLORS)}")
        color = COLORS[role] if role is not None else PALETTE[i % len(PALETTE)]
        out.append((tr, label, color, MARKERS[i % len(MARKERS)]))
    if not out:
        raise SSMCError("runs: no trajectory to plot")
    return out


def _label(i):
    return rf"$x_{{{i + 1}}}$"


def default_pairs(n):
    """The coordinate pairs :func:`phase_portrait` draws by default: ``(0, 1)`` for ``n = 2``,
    then the pairs of the first three coordinates.

    Parameters
    ----------
    n : int
        The number of states.

    Returns
    -------
    list of tuple of int
        ``[(0, 1)]`` for ``n = 2``, else ``[(0, 1), (0, 2), (1, 2)]``.

    Raises
    ------
    SSMCError
        When ``n < 2``.
    """
    if n < 2:
        raise SSMCError(f"n: a phase portrait needs at least 2 states, got {n}")
    return [(0, 1)] if n == 2 else [(0, 1), (0, 2), (1, 2)]


def unsafe_projection(unsafe, pair, bounds, k=300, k_other=25):
    """The level of ``D`` seen in the plane of ``pair`` over ``bounds`` (2 x 2), on a ``k x k`` grid.

    For ``n = 2`` this is ``D``'s level function ``d``; for ``n >= 3`` the minimum of ``d`` over
    ``k_other`` samples of each other coordinate across ``X`` (at most about ``2e6`` evaluations
    in all): negative where the line through the grid node along the other coordinates meets
    ``D``, up to the sampling.

    Parameters
    ----------
    unsafe : UnsafeSet
        The unsafe set.
    pair : tuple of int
        The two coordinates of the plane.
    bounds : array_like
        The plane's box, shape (2, 2).
    k : int, optional
        Grid points per axis (default 300).
    k_other : int, optional
        The most samples of each other coordinate (default 25).

    Returns
    -------
    G_i, G_j : numpy.ndarray
        The grid's coordinates, shape (k, k) (``meshgrid``, ``"xy"`` indexing).
    L : numpy.ndarray
        The level there, shape (k, k); ``1e3`` where it is not finite (outside ``X``).

    Raises
    ------
    SSMCError
        For ``n >= 3``, when ``X`` is not a box.
    """
    i, j = pair
    n = len(unsafe.states)
    b = np.asarray(bounds, dtype=float)
    gi = np.linspace(b[0, 0], b[0, 1], k)
    gj = np.linspace(b[1, 0], b[1, 1], k)
    Gi, Gj = np.meshgrid(gi, gj, indexing="xy")
    others = [v for v in range(n) if v not in (i, j)]
    if not others:
        P = np.zeros(Gi.shape + (n,))
        P[..., i], P[..., j] = Gi, Gj
        L = unsafe.level_value(P)
    else:
        xb = unsafe.region.bounds_float()
        per = max(3, int(round((2e6 / (k * k)) ** (1 / len(others)))))
        per = min(per, k_other)
        axes = [np.linspace(xb[v, 0], xb[v, 1], per + 2)[1:-1] for v in others]
        samples = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
        L = np.full(Gi.shape, np.inf)
        for s in samples:
            P = np.zeros(Gi.shape + (n,))
            P[..., i], P[..., j] = Gi, Gj
            P[..., others] = s
            L = np.minimum(L, np.where(np.isfinite(v := unsafe.level_value(P)), v, np.inf))
    return Gi, Gj, np.where(np.isfinite(L), L, 1e3)


def _legend_below(fig, handles, ncol=3):
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)


def phase_portrait(manifold, runs, *, pairs=None, bounds=None, k=300, title=None):
    """Trajectories of any problem in the planes of coordinate pairs.

    Every run's start has its own marker; the origin is a black ``+``.  The legend sits below
    the panels.

    Parameters
    ----------
    manifold : SafeManifold
        The manifold the runs used (for ``X`` and ``D``).
    runs : Trajectory or list
        A :class:`~ssmc.trajectory.Trajectory`, or a list of them or of ``(trajectory, label)``
        / ``(trajectory, label, role)`` (``role``: ``"robust"``, ``"nominal"``, ``"smc"``, ...,
        the fixed colours of :data:`COLORS`; otherwise :data:`PALETTE`).
    pairs : list of tuple of int, optional
        Coordinate index pairs, one panel each (default :func:`default_pairs`).
    bounds : array_like, optional
        ``[(lo, hi)] * n`` plotting box (default: ``X`` and every run, with a margin).
    k : int, optional
        Grid resolution for ``D``'s projection (:func:`unsafe_projection`; default 300).
    title : str, optional
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per pair (:func:`ssmc.plotting.figure`).

    Raises
    ------
    SSMCError
        For a bad entry of ``runs`` (or none), a run whose dimension is not the manifold's, a pair
        that is not two distinct coordinates, ``bounds`` that are not n increasing pairs, or
        ``n < 2``.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    items = _runs(runs)
    n = manifold.system.n
    for tr, label, _, _ in items:
        if tr.x.shape[1] != n:
            raise SSMCError(f"runs: {label!r} has {tr.x.shape[1]} states, the manifold has n = {n}")
    pairs = default_pairs(n) if pairs is None else [tuple(int(v) for v in p) for p in pairs]
    for p in pairs:
        if len(p) != 2 or p[0] == p[1] or not all(0 <= v < n for v in p):
            raise SSMCError(f"pairs: {p} is not a pair of distinct coordinates in 0..{n - 1}")
    xb = manifold.region.bounds_float() if manifold.region.is_box else None
    if bounds is None:
        lo = np.min([tr.x.min(axis=0) for tr, *_ in items], axis=0)
        hi = np.max([tr.x.max(axis=0) for tr, *_ in items], axis=0)
        if xb is not None:
            lo, hi = np.minimum(lo, xb[:, 0]), np.maximum(hi, xb[:, 1])
        lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
        pad = 0.05 * np.maximum(hi - lo, 1e-9)
        bounds = np.stack([lo - pad, hi + pad], axis=1)
    bounds = np.asarray(bounds, dtype=float)
    if bounds.shape != (n, 2) or not np.all(bounds[:, 1] > bounds[:, 0]):
        raise SSMCError(f"bounds: expected {n} increasing (lo, hi) pairs, got {bounds.tolist()}")
    fig = figure(figsize=(4.2 * len(pairs) + 0.6, 4.6), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, len(pairs), squeeze=False)[0])
    unsafe = manifold.energy.cbf.unsafe
    for ax, (i, j) in zip(axs, pairs):
        bb = bounds[[i, j]]
        Gi, Gj, L = unsafe_projection(unsafe, (i, j), bb, k=k)
        if np.any(L < 0):
            ax.contourf(Gi, Gj, L, levels=[float(L.min()) - 1.0, 0.0], colors=[COLORS["D"]], zorder=1)
            ax.contour(Gi, Gj, L, levels=[0.0], colors=[COLORS["D_edge"]], linewidths=0.8, zorder=1.1)
        if xb is not None:
            ax.add_patch(Rectangle((xb[i, 0], xb[j, 0]), xb[i, 1] - xb[i, 0], xb[j, 1] - xb[j, 0], fill=False,
                                   edgecolor=COLORS["X"], linestyle=LINESTYLES["X"], linewidth=1.0, zorder=4))
        for tr, label, color, marker in items:
            ax.plot(tr.x[:, i], tr.x[:, j], color=color, lw=1.2, zorder=5)
            ax.plot([tr.x[0, i]], [tr.x[0, j]], marker=marker, color=color, ms=6, ls="none", zorder=6)
        ax.plot([0], [0], marker="+", color="black", ms=9, ls="none", zorder=6)
        ax.set_xlim(*bb[0])
        ax.set_ylim(*bb[1])
        ax.set_xlabel(_label(i))
        ax.set_ylabel(_label(j))
        if n > 2:
            ax.set_title(f"projection on ({_label(i)}, {_label(j)})", fontsize=9)
    handles = [Line2D([], [], color=c, marker=mk, lw=1.2, label=lab) for _, lab, c, mk in items]
    handles.append(Patch(facecolor=COLORS["D"], edgecolor=COLORS["D_edge"],
                         label=r"$\mathcal{D}$" if n == 2 else r"shadow of $\mathcal{D}$"))
    if xb is not None:
        handles.append(Line2D([], [], color=COLORS["X"], ls=LINESTYLES["X"], label=r"$\partial\mathcal{X}$"))
    handles.append(Line2D([], [], color="black", marker="+", ls="none", label="origin"))
    _legend_below(fig, handles, ncol=min(4, len(handles)))
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def time_series(runs, *, tf=None, log_norm=True):
    """``||x(t)||``, ``W0(x(t))`` and, per input ``j``, ``sigma_j`` (with ``phi_j``) and ``u_j``.

    ``runs`` as in :func:`phase_portrait`.  The panels are a grid of two columns: the first row
    holds ``||x||`` (log scale unless ``log_norm=False``) and ``W0``, then one row per input
    with ``sigma_j``/``phi_j`` and ``u_j``.  ``tf``: a dotted vertical line (the transient's
    first zero).  The legend sits below the panels.

    Parameters
    ----------
    runs : Trajectory or list
        As in :func:`phase_portrait`.
    tf : float, optional
        The time of the dotted vertical line (none by default).
    log_norm : bool, optional
        ``||x||`` on a log scale (default True; a linear one when some run reaches 0).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    SSMCError
        For a bad entry of ``runs`` (or none), or runs with different numbers of inputs.
    """
    from matplotlib.lines import Line2D

    items = _runs(runs)
    ms = {tr.u.shape[1] for tr, *_ in items}
    if len(ms) != 1:
        raise SSMCError(f"runs: the runs have different numbers of inputs {sorted(ms)}")
    (m,) = ms
    fig = figure(figsize=(9.0, 2.5 * (m + 1) + 0.6), layout="constrained")
    axs = fig.subplots(m + 1, 2, sharex=True, squeeze=False)
    for tr, label, color, _ in items:
        axs[0, 0].plot(tr.t, tr.norm, color=color, lw=1.0)
        axs[0, 1].plot(tr.t, tr.W0, color=color, lw=1.0)
        for j in range(m):
            axs[j + 1, 0].plot(tr.t, tr.sigma[:, j], color=color, lw=1.0)
            if np.any(tr.phi[:, j] != 0):
                axs[j + 1, 0].plot(tr.t, tr.phi[:, j], color=color, lw=0.9, ls=LINESTYLES["phi"], alpha=0.8)
            axs[j + 1, 1].plot(tr.t, tr.u[:, j], color=color, lw=0.5)
    if log_norm and all(np.all(tr.norm > 0) for tr, *_ in items):
        axs[0, 0].set_yscale("log")
    axs[0, 0].set_ylabel(LABELS["norm"])
    axs[0, 1].set_ylabel(LABELS["W0"])
    sub = (lambda j: f"_{{{j + 1}}}") if m > 1 else (lambda j: "")
    for j in range(m):
        axs[j + 1, 0].set_ylabel(rf"$\sigma{sub(j)}$, $\phi{sub(j)}$")
        axs[j + 1, 1].set_ylabel(rf"$u{sub(j)}$")
    for ax in axs[-1]:
        ax.set_xlabel(LABELS["t"])
    if tf is not None:
        for ax in axs.ravel():
            ax.axvline(tf, color="0.4", lw=0.8, ls=":", zorder=0)
    handles = [Line2D([], [], color=c, lw=1.2, label=lab) for _, lab, c, _ in items]
    if any(np.any(tr.phi != 0) for tr, *_ in items):
        handles.append(Line2D([], [], color="0.3", ls=LINESTYLES["phi"], label=r"$\phi(t)$ (dashed)"))
    if tf is not None:
        handles.append(Line2D([], [], color="0.4", ls=":", label=r"$t_f$"))
    _legend_below(fig, handles, ncol=min(4, len(handles)))
    return fig


#: One colour per verdict code (index = code of :data:`ssmc.verdict.VERDICTS`): safe and
#: converged light grey, entered ``D`` orange, safe not converged purple, numerical failure
#: black, diverged dark red, filter infeasible olive.
VERDICT_COLORS = ("#e5e7e9", "#e67e22", "#a569bd", "#17202a", "#922b21", "#808000")
#: Legend labels of the verdict codes (the text of :data:`ssmc.verdict.VERDICTS`, with symbols).
VERDICT_LABELS = ("safe and converged", r"entered $\mathcal{D}$", "safe, not converged", "numerical failure",
                  "diverged", "filter infeasible")


def _cell_edges(axis):
    a = np.asarray(axis, dtype=float)
    if len(a) < 2:
        raise SSMCError(f"smap: every axis needs at least 2 points to draw cells, got {len(a)}")
    mid = (a[1:] + a[:-1]) / 2
    return np.r_[a[0] - (a[1] - a[0]) / 2, mid, a[-1] + (a[-1] - a[-2]) / 2]


def _projected_verdicts(smap, pair):
    """Per cell of the plane of ``pair``: the most frequent verdict among the included starts
    along the other coordinates (ties: the smaller code; -1 if none is included), whether they
    differ, and whether any changes at ``dt/2``."""
    i, j = pair
    n = len(smap.axes)
    others = [a for a in range(n) if a not in (i, j)]
    V = np.moveaxis(smap.grid(smap.verdict), [i, j] + others, range(n)).reshape(len(smap.axes[i]),
                                                                                len(smap.axes[j]), -1)
    C = np.moveaxis(smap.grid(~smap.consistent & ~smap.excluded), [i, j] + others,
                    range(n)).reshape(V.shape)
    codes = np.arange(len(VERDICT_COLORS))
    counts = (V[..., None] == codes).sum(axis=2)
    top = np.where(counts.sum(axis=2) > 0, np.argmax(counts, axis=2), -1)
    mixed = (counts > 0).sum(axis=2) > 1
    return top, mixed, C.any(axis=2)


def plot_map(manifold, smap, *, pair=(0, 1), title=None, k=300):
    """A safety map's verdicts, cell by cell, with ``D`` and ``dX``.

    Parameters
    ----------
    manifold : SafeManifold
        The problem the map was computed for (for ``X`` and ``D``).
    smap : ssmc.maps.SafetyMap
        From :func:`ssmc.maps.safety_map`.
    pair : tuple of int
        The two coordinates of the plane.  For ``n = 2`` every cell is one start; for
        ``n >= 3`` a cell of the plane stands for the starts along the other coordinates and
        shows their most frequent verdict, with a dot where they differ (and ``D``'s shadow,
        :func:`unsafe_projection`).
    title : str, optional
    k : int
        Grid resolution for ``D``'s projection.

    Returns
    -------
    matplotlib.figure.Figure
        Cells coloured by :data:`VERDICT_COLORS` (cells in the closure of ``D`` blank), an
        ``x`` where the verdict changes at ``dt/2``, ``dX`` dashed, ``D`` yellow, the origin a
        black ``+``; the legend sits below the panel.

    Raises
    ------
    SSMCError
        When the map's dimension is not the manifold's, or ``pair`` is not two distinct
        coordinates.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    n = manifold.system.n
    if len(smap.axes) != n:
        raise SSMCError(f"smap: has {len(smap.axes)} axes, the manifold has n = {n} states; "
                        "pass the manifold the map was computed for")
    pair = tuple(int(v) for v in pair)
    if len(pair) != 2 or pair[0] == pair[1] or not all(0 <= v < n for v in pair):
        raise SSMCError(f"pair: {pair} is not a pair of distinct coordinates in 0..{n - 1}")
    i, j = pair
    top, mixed, changed = _projected_verdicts(smap, pair)
    e1, e2 = _cell_edges(smap.axes[i]), _cell_edges(smap.axes[j])
    bounds = np.array([[e1[0], e1[-1]], [e2[0], e2[-1]]])
    fig = figure(figsize=(5.4, 5.6), layout="constrained")
    ax = fig.subplots()
    cmap = ListedColormap(VERDICT_COLORS, name="ssmc_verdicts")
    norm = BoundaryNorm(np.arange(-0.5, len(VERDICT_COLORS)), len(VERDICT_COLORS))
    mesh = ax.pcolormesh(e1, e2, np.ma.masked_less(top.astype(float), 0).T, cmap=cmap, norm=norm, shading="flat",
                         edgecolors="white", linewidth=0.15, zorder=0.2)
    mesh.set_gid("verdicts")
    Gi, Gj, L = unsafe_projection(manifold.energy.cbf.unsafe, pair, bounds, k=k)
    if np.any(L < 0):
        ax.contourf(Gi, Gj, L, levels=[float(L.min()) - 1.0, 0.0], colors=[COLORS["D"]], zorder=1)
        ax.contour(Gi, Gj, L, levels=[0.0], colors=[COLORS["D_edge"]], linewidths=0.8, zorder=1.1)
    xb = manifold.region.bounds_float() if manifold.region.is_box else None
    if xb is not None:
        ax.add_patch(Rectangle((xb[i, 0], xb[j, 0]), xb[i, 1] - xb[i, 0], xb[j, 1] - xb[j, 0], fill=False,
                               edgecolor=COLORS["X"], linestyle=LINESTYLES["X"], linewidth=1.0, zorder=4))
    A1, A2 = np.meshgrid(smap.axes[i], smap.axes[j], indexing="ij")
    ax.plot(A1[changed], A2[changed], marker="x", color="black", ms=3.2, mew=0.8, ls="none", zorder=6, gid="changed")
    if n > 2:
        ax.plot(A1[mixed], A2[mixed], marker=".", color="black", ms=3.0, ls="none", zorder=6, gid="mixed")
    origin = bool(np.all(bounds[:, 0] <= 0) and np.all(bounds[:, 1] >= 0))
    if origin:
        ax.plot([0], [0], marker="+", color="black", ms=9, ls="none", zorder=6)
    ax.set_xlim(*bounds[0])
    ax.set_ylim(*bounds[1])
    ax.set_xlabel(_label(i))
    ax.set_ylabel(_label(j))
    ax.grid(False)
    if title:
        ax.set_title(title)
    present = sorted(set(top[top >= 0].tolist()))
    handles = [Patch(facecolor=VERDICT_COLORS[c], edgecolor="0.6", label=VERDICT_LABELS[c]) for c in present]
    handles.append(Line2D([], [], marker="x", color="black", ms=4, mew=0.8, ls="none", label=r"verdict changes at $dt/2$"))
    if n > 2:
        handles.append(Line2D([], [], marker=".", color="black", ms=4, ls="none",
                              label="verdicts differ along the other coordinates"))
    handles.append(Patch(facecolor=COLORS["D"], edgecolor=COLORS["D_edge"],
                         label=r"$\mathcal{D}$" if n == 2 else r"shadow of $\mathcal{D}$"))
    if xb is not None:
        handles.append(Line2D([], [], color=COLORS["X"], ls=LINESTYLES["X"], label=r"$\partial\mathcal{X}$"))
    if origin:
        handles.append(Line2D([], [], color="black", marker="+", ls="none", label="origin"))
    _legend_below(fig, handles, ncol=2)
    return fig
