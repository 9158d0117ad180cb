"""The drawing primitives every figure module of the book shares.

Every set is a level set of the package's numeric functions on a grid, never a sketch; most
artists carry a ``gid`` (``"D"``, ``"dX"``, ``"manifold"``, ...) that :func:`find` looks up.  No
``pyplot``; call :func:`ssmc.plotting.use_style` first.  Colours: :mod:`ssmc.plotting`'s.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from ...plotting import COLORS, LABELS, LINESTYLES, figure

#: Colours used only by the book's figures (the shared ones are in :data:`ssmc.plotting.COLORS`).
EXTRA_COLORS = {
    "F": "#d5d8dc",          # the set F (Figure 2), light grey
    "U": "#d6eaf8",          # the sublevel set U = {W0 <= 0}, light blue
    "D0_fill": "#f5b7b1",    # D0 filled (Figure 2), light red
    "g0_zero": "#d35400",    # {g0 = 0}, dark orange
    "highlight": "#e67e22",  # arcs of {sigma = 0} that break Assumption 2
    "inF": "black",          # trajectory samples inside F
}

#: Legend labels of the sets.
SET_LABELS = {
    "D": r"$\mathcal{D}$",
    "dX": r"$\partial\mathcal{X}$",
    "manifold": r"$\{\sigma = 0\}$",
    "ssm": r"$\mathcal{S}_{\mathrm{sf}} = \{\sigma = 0\} \setminus \mathcal{F}$",
    "manifold_in_F": r"$\{\sigma = 0\} \cap \mathcal{F}$",
    "XminusF": r"$\mathcal{X} \setminus \mathcal{F}$",
    "dD0": r"$\partial\mathcal{D}_0$",
    "D0": r"$\mathcal{D}_0$",
    "F": r"$\mathcal{F}$",
    "U": r"$\mathcal{U} = \{W_0 \leq 0\}$",
    "g0_zero": r"$\{g_0 = 0\}$",
}

TRAJECTORY_COLORS = {"robust": COLORS["robust"], "nominal": COLORS["nominal"], "smc": COLORS["smc"]}
#: Line styles of several runs of one controller.
RUN_STYLES = ("-", "--", ":", "-.")


# --------------------------------------------------------------------------- figures and legends
def new_figure(nrows=1, ncols=1, figsize=(6.4, 4.8), mosaic=None, constrained=False, **kw):
    """A pyplot-free figure and its axes: squeezed like ``plt.subplots``, or by name for a ``mosaic``;
    ``constrained``: a constrained layout, set once the axes exist (room for legends under them)."""
    fig = figure(figsize=figsize)
    axes = fig.subplot_mosaic(mosaic, **kw) if mosaic is not None else fig.subplots(nrows, ncols, squeeze=True, **kw)
    if constrained:
        fig.set_layout_engine("constrained")
    return fig, axes


def find(container, gid):
    """Artists with ``gid`` in a figure or an axes (collections, lines, patches, texts)."""
    axes = container.axes if isinstance(container, Figure) else [container]
    out = []
    for ax in axes:
        for art in list(ax.collections) + list(ax.lines) + list(ax.patches) + list(ax.texts):
            if art.get_gid() == gid:
                out.append(art)
    return out


def set_limits(ax, bounds, equal=True):
    b = np.asarray(bounds, dtype=float)
    ax.set_xlim(*b[0])
    ax.set_ylim(*b[1])
    if equal:
        ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(LABELS["x1"])
    ax.set_ylabel(LABELS["x2"])


def legend_below(ax, handles, ncol=2, **kw):
    """A legend under the axes (constrained layout makes room for it)."""
    style = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.14), "ncol": ncol, "fontsize": 8}
    style.update(kw)
    return ax.legend(handles=handles, **style)


def tagged(artist, gid):
    """``artist``, its gid set to ``gid``."""
    artist.set_gid(gid)
    return artist


#: The legend proxy of each set or curve: a patch for a filled set (``facecolor``), else a line.
PROXIES = {
    "D": dict(facecolor=COLORS["D"], edgecolor=COLORS["D_edge"]),
    "XminusF": dict(facecolor=COLORS["XminusF"], edgecolor="none"),
    "F": dict(facecolor=EXTRA_COLORS["F"], edgecolor="0.5"),
    "U": dict(facecolor=EXTRA_COLORS["U"], edgecolor="0.5"),
    "D0": dict(facecolor=EXTRA_COLORS["D0_fill"], edgecolor=COLORS["D0"]),
    "dX": dict(color=COLORS["X"], ls=LINESTYLES["X"]),
    "dD0": dict(color=COLORS["D0"]),
    "manifold": dict(color=COLORS["manifold"]),
    "ssm": dict(color=COLORS["manifold"]),
    "manifold_in_F": dict(color="0.45", ls=":"),
    "g0_zero": dict(color=EXTRA_COLORS["g0_zero"], ls="-."),
}


def handle(kind, label=None):
    """The legend proxy of ``kind`` (:data:`PROXIES`), labelled :data:`SET_LABELS` unless ``label``."""
    style = PROXIES[kind]
    label = SET_LABELS[kind] if label is None else label
    return Patch(label=label, **style) if "facecolor" in style else Line2D([], [], label=label, **style)


# --------------------------------------------------------------------------- sets in the plane
def mesh(bounds, k=500):
    """``(X1, X2, points)`` of a ``k x k`` grid over ``bounds = [[x1lo, x1hi], [x2lo, x2hi]]``."""
    b = np.asarray(bounds, dtype=float)
    X1, X2 = np.meshgrid(np.linspace(b[0, 0], b[0, 1], k), np.linspace(b[1, 0], b[1, 1], k))
    return X1, X2, np.stack([X1, X2], axis=-1)


def _bounds_of(ax):
    return np.array([ax.get_xlim(), ax.get_ylim()])


def _grid(ax, bounds, k):
    """``bounds`` (default: the axes' limits) and :func:`mesh` over them."""
    b = _bounds_of(ax) if bounds is None else np.asarray(bounds, dtype=float)
    return b, mesh(b, k)


def draw_D(ax, unsafe, bounds=None, k=500):
    """Fill ``D = {x in X : d(x) < 0}`` yellow (the level function ``d`` is contoured)."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    d = unsafe.level_value(P)
    d = np.where(np.isfinite(d), d, 1e3)
    if not np.any(d < 0):
        return None
    fill = ax.contourf(X1, X2, d, levels=[float(d.min()) - 1.0, 0.0], colors=[COLORS["D"]], zorder=1)
    tagged(fill, "D")
    edge = ax.contour(X1, X2, d, levels=[0.0], colors=[COLORS["D_edge"]], linewidths=0.8, zorder=1.1)
    tagged(edge, "dD")
    return fill


def draw_X_boundary(ax, region):
    """``dX`` of a 2-D box as a dashed black rectangle."""
    b = region.bounds_float()
    rect = Rectangle((b[0, 0], b[1, 0]), b[0, 1] - b[0, 0], b[1, 1] - b[1, 0], fill=False,
                     edgecolor=COLORS["X"], linestyle=LINESTYLES["X"], linewidth=1.1, zorder=4)
    ax.add_patch(rect)
    return tagged(rect, "dX")


def draw_manifold(ax, manifold, bounds=None, k=600, part="all", tag=True, **kw):
    """The zero set of ``sigma``, black (``part``: ``"all"``, ``"outside_F"`` = ``S_sf``, or
    ``"inside_F"``, grey dotted); ``kw`` override the style; ``tag=False``: no gid."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    S = manifold.numeric("sigma")(P).reshape(X1.shape)
    if part == "all":
        Z = S
    elif part in ("outside_F", "inside_F"):
        inF = manifold.F_contains(P)
        Z = np.ma.masked_where(inF if part == "outside_F" else ~inF, S)
    else:
        raise ValueError(f"part: expected 'all', 'outside_F' or 'inside_F', got {part!r}")
    style = {"colors": [COLORS["manifold"]], "linewidths": 1.5, "zorder": 3}
    if part == "inside_F":
        style = {"colors": ["0.45"], "linewidths": 1.1, "linestyles": [":"], "zorder": 3}
    style.update(kw)
    cs = ax.contour(X1, X2, Z, levels=[0.0], **style)
    return tagged(cs, "manifold" if part != "inside_F" else "manifold_in_F") if tag else cs


def draw_X_minus_F(ax, manifold, bounds=None, k=600):
    """Fill ``X \\ F`` green (``F = {x in X : W0 > -eta}``, or ``D0``; nothing for ``F = X``)."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    inX = manifold.region.contains(P)
    if manifold.F_kind == "X" or not np.any(inX):
        return None
    level = 0.0 if manifold.F_kind == "D0" else -manifold.eta
    W = manifold.energy.numeric("W0")(P)
    Z = np.where(inX, W - level, 1.0)
    if not np.any(Z <= 0):
        return None
    fill = ax.contourf(X1, X2, Z, levels=[float(Z.min()) - 1.0, 0.0], colors=[COLORS["XminusF"]], zorder=0.5)
    return tagged(fill, "XminusF")


def _energy_in_X(energy, P, outside):
    W = energy.numeric("W0")(P)
    return np.where(energy.region.contains(P), W, outside)


def draw_D0_boundary(ax, energy, bounds=None, k=600):
    """``dD0``, ``D0 = {x in X : W0 > 0}``, as a red line."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    Z = _energy_in_X(energy, P, -1.0)
    cs = ax.contour(X1, X2, Z, levels=[0.0], colors=[COLORS["D0"]], linewidths=1.3, zorder=2.5)
    return tagged(cs, "dD0")


def draw_D0(ax, energy, bounds=None, k=600):
    """Fill ``D0`` light red with a red edge."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    Z = _energy_in_X(energy, P, -1.0)
    fill = ax.contourf(X1, X2, Z, levels=[0.0, float(Z.max()) + 1.0], colors=[EXTRA_COLORS["D0_fill"]], zorder=0.8)
    tagged(fill, "D0")
    draw_D0_boundary(ax, energy, b, k)
    return fill


def draw_F(ax, manifold, bounds=None, k=600):
    """Fill ``F`` light grey."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    inF = manifold.F_contains(P)
    if manifold.F_kind == "X":
        Z = np.where(inF, 1.0, -1.0)
    else:
        level = 0.0 if manifold.F_kind == "D0" else -manifold.eta
        Z = np.where(manifold.region.contains(P), manifold.energy.numeric("W0")(P) - level, -1.0)
    fill = ax.contourf(X1, X2, Z, levels=[0.0, float(Z.max()) + 1.0], colors=[EXTRA_COLORS["F"]], zorder=0.6)
    tagged(fill, "F")
    edge = ax.contour(X1, X2, Z, levels=[0.0], colors=["0.4"], linewidths=0.8, zorder=0.7)
    tagged(edge, "dF")
    return fill


def draw_U(ax, energy, bounds=None, k=600):
    """Fill ``U = {W0 <= 0}`` light blue."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    W = energy.numeric("W0")(P)
    fill = ax.contourf(X1, X2, W, levels=[float(W.min()) - 1.0, 0.0], colors=[EXTRA_COLORS["U"]], zorder=0.4)
    return tagged(fill, "U")


def draw_g0_zero(ax, manifold, bounds=None, k=600):
    """The curve ``{g0 = 0}`` (single input: ``g0`` is a scalar), dash-dotted orange."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    G = manifold.numeric("g0")(P).reshape(X1.shape)
    cs = ax.contour(X1, X2, G, levels=[0.0], colors=[EXTRA_COLORS["g0_zero"]], linewidths=1.2,
                    linestyles=["-."], zorder=3.2)
    return tagged(cs, "g0_zero")


def draw_line(ax, c, bounds=None, label=None):
    """The classical linear manifold ``c . x = 0`` (purple)."""
    b = _bounds_of(ax) if bounds is None else np.asarray(bounds, dtype=float)
    x1 = np.linspace(b[0, 0], b[0, 1], 200)
    (ln,) = ax.plot(x1, -c[0] * x1 / c[1], color=COLORS["classical"], lw=1.6, zorder=3, label=label)
    return tagged(ln, "classical")


def draw_trajectory(ax, trajectory, role, label=None, start=True, **kw):
    """A phase-plane trajectory coloured by controller ``role`` (robust, nominal, smc)."""
    x = np.asarray(trajectory.x)
    style = {"color": TRAJECTORY_COLORS[role], "lw": 1.4, "zorder": 5}
    style.update(kw)
    (ln,) = ax.plot(x[:, 0], x[:, 1], label=label, **style)
    tagged(ln, f"trajectory:{role}")
    if start:
        (dot,) = ax.plot([x[0, 0]], [x[0, 1]], "o", color=style["color"], ms=4, zorder=6)
        tagged(dot, f"start:{role}")
    return ln


def draw_origin(ax):
    (o,) = ax.plot([0], [0], marker="+", color="black", ms=8, zorder=6)
    return tagged(o, "origin")


def scene(ax, manifold, bounds, k=500, manifold_part=None, X_minus_F=False, dD0=False, manifold_label=None):
    """The common background and its legend handles: ``D``, ``dX``, optionally ``X \\ F``, ``dD0``
    and ``{sigma = 0}`` (``manifold_part``: ``"all"``, ``"outside_F"`` or ``"split"``)."""
    energy = manifold.energy
    set_limits(ax, bounds)
    handles = []
    if X_minus_F and draw_X_minus_F(ax, manifold, bounds, k) is not None:
        handles.append(handle("XminusF"))
    if draw_D(ax, energy.cbf.unsafe, bounds, k) is not None:
        handles.append(handle("D"))
    draw_X_boundary(ax, energy.region)
    handles.append(handle("dX"))
    if dD0:
        draw_D0_boundary(ax, energy, bounds, k)
        handles.append(handle("dD0"))
    if manifold_part == "all":
        draw_manifold(ax, manifold, bounds, k, part="all")
        handles.append(handle("manifold"))
    elif manifold_part == "outside_F":
        draw_manifold(ax, manifold, bounds, k, part="outside_F")
        handles.append(handle("ssm", label=manifold_label))
    elif manifold_part == "split":
        draw_manifold(ax, manifold, bounds, k, part="outside_F")
        draw_manifold(ax, manifold, bounds, k, part="inside_F")
        handles += [handle("ssm"), handle("manifold_in_F")]
    draw_origin(ax)
    return handles


# --------------------------------------------------------------------------- signals against time
def mark_tf(ax, tf, gid=None, color="0.4", ls=":", lw=0.8, zorder=0):
    """``t_f`` (or any time) as a vertical line."""
    return tagged(ax.axvline(tf, color=color, ls=ls, lw=lw, zorder=zorder), gid)


def draw_signal(ax, t, y, color, label=None, bins=1500, band=True, alpha=0.3, min_per_bin=50, **kw):
    """``y(t)`` of a chattering signal, binned: with ``band``, each bin's mean (the local average) and
    min-max band, in at most ``bins`` bins of at least ``min_per_bin`` samples (so the mean does not
    follow the bin's parity); else each bin's maximum (an error on a log axis).  Short: as it is."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(t)
    if band:
        bins = min(bins, n // min_per_bin)
    if (band and bins < 50) or (not band and n <= 2 * bins):
        return ax.plot(t, y, color=color, label=label, **kw)
    edges = np.linspace(0, n, bins + 1).astype(int)
    idx = edges[:-1]
    if not band:
        return ax.plot(t[idx], np.maximum.reduceat(y, idx), color=color, label=label, **kw)
    lo = np.minimum.reduceat(y, idx)
    hi = np.maximum.reduceat(y, idx)
    cnt = np.diff(edges)
    mean = np.add.reduceat(y, idx) / cnt
    tm = np.add.reduceat(t, idx) / cnt
    ax.fill_between(tm, lo, hi, color=color, alpha=alpha, lw=0)
    return ax.plot(tm, mean, color=color, label=label, **kw)
