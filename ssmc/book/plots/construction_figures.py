"""Figures 1-3 of the paper and the set-drawing primitives of chapters 1-5.

Primitives draw *computed* sets on an ``Axes``: every region is a level set of the package's
numeric functions on a grid, never a sketch, and every artist carries a ``gid`` (``"D"``,
``"dX"``, ``"manifold"``, ...) that :func:`find` looks up.  Figures are built without ``pyplot``
(a notebook shows one only where it is glued); call :func:`ssmc.plotting.use_style` first.  The
colours are :mod:`ssmc.plotting`'s: ``D`` yellow, ``dX`` dashed black, ``{sigma = 0}`` black,
``X \\ F`` green, ``dD0`` red; robust blue, nominal red, SMC without ``phi`` green.
"""
from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from ...plotting import COLORS, LABELS, LINESTYLES, figure

#: Colours used only by these figures (the shared ones are in :data:`ssmc.plotting.COLORS`).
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


# --------------------------------------------------------------------------- helpers
def new_figure(nrows=1, ncols=1, figsize=(6.4, 4.8), **kw):
    """A pyplot-free figure and its axes (squeezed like ``plt.subplots``)."""
    fig = figure(figsize=figsize)
    axes = fig.subplots(nrows, ncols, squeeze=True, **kw)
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


def _tag(artist, gid):
    artist.set_gid(gid)
    return artist


def handle(kind, label=None, **kw):
    """A legend proxy for a set or curve drawn by the primitives."""
    label = SET_LABELS.get(kind, kind) if label is None else label
    if kind == "D":
        return Patch(facecolor=COLORS["D"], edgecolor=COLORS["D_edge"], label=label)
    if kind == "XminusF":
        return Patch(facecolor=COLORS["XminusF"], edgecolor="none", label=label)
    if kind in ("F", "U"):
        return Patch(facecolor=EXTRA_COLORS[kind], edgecolor="0.5", label=label)
    if kind == "D0":
        return Patch(facecolor=EXTRA_COLORS["D0_fill"], edgecolor=COLORS["D0"], label=label)
    if kind == "dX":
        return Line2D([], [], color=COLORS["X"], ls=LINESTYLES["X"], label=label)
    if kind == "dD0":
        return Line2D([], [], color=COLORS["D0"], label=label)
    if kind in ("manifold", "ssm"):
        return Line2D([], [], color=COLORS["manifold"], label=label)
    if kind == "manifold_in_F":
        return Line2D([], [], color="0.45", ls=":", label=label)
    if kind == "g0_zero":
        return Line2D([], [], color=EXTRA_COLORS["g0_zero"], ls="-.", label=label)
    return Line2D([], [], label=label, **kw)


# --------------------------------------------------------------------------- set primitives
def draw_D(ax, unsafe, bounds=None, k=500):
    """Fill ``D = {x in X : d(x) < 0}`` yellow (smooth: the level function ``d`` is contoured)."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    d = unsafe.level_value(P)
    d = np.where(np.isfinite(d), d, 1e3)
    if not np.any(d < 0):
        return None
    fill = ax.contourf(X1, X2, d, levels=[float(d.min()) - 1.0, 0.0], colors=[COLORS["D"]], zorder=1)
    _tag(fill, "D")
    edge = ax.contour(X1, X2, d, levels=[0.0], colors=[COLORS["D_edge"]], linewidths=0.8, zorder=1.1)
    _tag(edge, "dD")
    return fill


def draw_X_boundary(ax, region):
    """``dX`` of a 2-D box as a dashed black rectangle."""
    b = region.bounds_float()
    rect = Rectangle((b[0, 0], b[1, 0]), b[0, 1] - b[0, 0], b[1, 1] - b[1, 0], fill=False,
                     edgecolor=COLORS["X"], linestyle=LINESTYLES["X"], linewidth=1.1, zorder=4)
    ax.add_patch(rect)
    return _tag(rect, "dX")


def draw_manifold(ax, manifold, bounds=None, k=600, part="all", **kw):
    """The zero set of ``sigma`` (black contour).

    ``part``: ``"all"``; ``"outside_F"`` (the safe sliding manifold ``S_sf``); ``"inside_F"``
    (drawn grey dotted unless ``kw`` says otherwise).
    """
    b, (X1, X2, P) = _grid(ax, bounds, k)
    S = manifold.numeric("sigma")(P).reshape(X1.shape)
    if part == "all":
        Z = S
    elif part in ("outside_F", "inside_F"):
        inF = manifold.F_contains(P)
        Z = np.ma.masked_where(inF if part == "outside_F" else ~inF, S)
    else:
        raise ValueError(f"part: expected 'all', 'outside_F' or 'inside_F', got {part!r}")
    style = {"colors": [COLORS["manifold"]], "linewidths": 1.5}
    if part == "inside_F":
        style = {"colors": ["0.45"], "linewidths": 1.1, "linestyles": [":"]}
    style.update(kw)
    cs = ax.contour(X1, X2, Z, levels=[0.0], zorder=3, **style)
    return _tag(cs, "manifold" if part != "inside_F" else "manifold_in_F")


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
    return _tag(fill, "XminusF")


def _energy_in_X(energy, P, outside):
    W = energy.numeric("W0")(P)
    return np.where(energy.region.contains(P), W, outside)


def draw_D0_boundary(ax, energy, bounds=None, k=600):
    """``dD0``, ``D0 = {x in X : W0 > 0}``, as a red line."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    Z = _energy_in_X(energy, P, -1.0)
    cs = ax.contour(X1, X2, Z, levels=[0.0], colors=[COLORS["D0"]], linewidths=1.3, zorder=2.5)
    return _tag(cs, "dD0")


def draw_D0(ax, energy, bounds=None, k=600):
    """Fill ``D0`` light red with a red edge."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    Z = _energy_in_X(energy, P, -1.0)
    fill = ax.contourf(X1, X2, Z, levels=[0.0, float(Z.max()) + 1.0], colors=[EXTRA_COLORS["D0_fill"]], zorder=0.8)
    _tag(fill, "D0")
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
    _tag(fill, "F")
    edge = ax.contour(X1, X2, Z, levels=[0.0], colors=["0.4"], linewidths=0.8, zorder=0.7)
    _tag(edge, "dF")
    return fill


def draw_U(ax, energy, bounds=None, k=600):
    """Fill ``U = {W0 <= 0}`` light blue."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    W = energy.numeric("W0")(P)
    fill = ax.contourf(X1, X2, W, levels=[float(W.min()) - 1.0, 0.0], colors=[EXTRA_COLORS["U"]], zorder=0.4)
    return _tag(fill, "U")


def draw_g0_zero(ax, manifold, bounds=None, k=600):
    """The curve ``{g0 = 0}`` (single input: ``g0`` is a scalar), dash-dotted orange."""
    b, (X1, X2, P) = _grid(ax, bounds, k)
    G = manifold.numeric("g0")(P).reshape(X1.shape)
    cs = ax.contour(X1, X2, G, levels=[0.0], colors=[EXTRA_COLORS["g0_zero"]], linewidths=1.2,
                    linestyles=["-."], zorder=3.2)
    return _tag(cs, "g0_zero")


def draw_line(ax, c, bounds=None, label=None):
    """The classical linear manifold ``c . x = 0`` (purple)."""
    b = _bounds_of(ax) if bounds is None else np.asarray(bounds, dtype=float)
    x1 = np.linspace(b[0, 0], b[0, 1], 200)
    (ln,) = ax.plot(x1, -c[0] * x1 / c[1], color=COLORS["classical"], lw=1.6, zorder=3, label=label)
    return _tag(ln, "classical")


def draw_trajectory(ax, trajectory, role, label=None, start=True, **kw):
    """A phase-plane trajectory coloured by controller ``role`` (robust, nominal, smc)."""
    x = np.asarray(trajectory.x)
    style = {"color": TRAJECTORY_COLORS[role], "lw": 1.4, "zorder": 5}
    style.update(kw)
    (ln,) = ax.plot(x[:, 0], x[:, 1], label=label, **style)
    _tag(ln, f"trajectory:{role}")
    if start:
        (dot,) = ax.plot([x[0, 0]], [x[0, 1]], "o", color=style["color"], ms=4, zorder=6)
        _tag(dot, f"start:{role}")
    return ln


def draw_origin(ax):
    (o,) = ax.plot([0], [0], marker="+", color="black", ms=8, zorder=6)
    return _tag(o, "origin")


def scene(ax, example, bounds, k=500, manifold_part=None, X_minus_F=False, dD0=False):
    """The common background: ``D``, ``dX``, optionally ``X \\ F``, ``dD0`` and the manifold."""
    set_limits(ax, bounds)
    handles = []
    if X_minus_F and draw_X_minus_F(ax, example.manifold, bounds, k) is not None:
        handles.append(handle("XminusF"))
    if draw_D(ax, example.energy.cbf.unsafe, bounds, k) is not None:
        handles.append(handle("D"))
    draw_X_boundary(ax, example.energy.region)
    handles.append(handle("dX"))
    if dD0:
        draw_D0_boundary(ax, example.energy, bounds, k)
        handles.append(handle("dD0"))
    if manifold_part == "all":
        draw_manifold(ax, example.manifold, bounds, k, part="all")
        handles.append(handle("manifold"))
    elif manifold_part == "split":
        draw_manifold(ax, example.manifold, bounds, k, part="outside_F")
        draw_manifold(ax, example.manifold, bounds, k, part="inside_F")
        handles += [handle("ssm"), handle("manifold_in_F")]
    draw_origin(ax)
    return handles


# --------------------------------------------------------------------------- Figure 1
def figure1(example, design, classical, smc, robust, bounds=((-0.5, 4.0), (-2.0, 2.0)), k=500):
    """Figure 1: (a) a classical linear manifold (``design``) piercing ``D`` and the unit control
    sliding through ``D``; (b) the safe sliding manifold with SMC without ``phi`` (green) and the
    robust controller with ``phi`` (blue) from one initial state."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.6, 4.4))
    h = scene(a, example, bounds, k)
    draw_line(a, design.c, bounds)
    h.append(Line2D([], [], color=COLORS["classical"], lw=1.6,
                    label=rf"$\sigma_{{\mathrm{{lin}}}} = {design.c[0]:.3g}\,x_1 + x_2 = 0$"))
    draw_trajectory(a, classical, "smc")
    h.append(Line2D([], [], color=COLORS["smc"], label="unit SMC on the linear manifold"))
    a.set_title("(a) classical linear sliding manifold")
    legend_below(a, h)

    h = scene(b, example, bounds, k, manifold_part="split")
    draw_trajectory(b, smc, "smc")
    draw_trajectory(b, robust, "robust")
    h += [Line2D([], [], color=COLORS["smc"], label=r"SMC without $\phi$"),
          Line2D([], [], color=COLORS["robust"], label=r"robust, with $\phi$")]
    b.set_title("(b) safe sliding manifold")
    legend_below(b, h)
    return fig


# --------------------------------------------------------------------------- Figure 2
def figure2(example, bounds=None, k=700):
    """Figure 2: the inclusions ``X ⊃ F ⊇ D0 ⊇ D``, drawn from the sets of Example 2."""
    reg = example.energy.region.bounds_float()
    bounds = reg + np.array([[-0.15, 0.15], [-0.15, 0.15]]) if bounds is None else np.asarray(bounds, dtype=float)
    fig, ax = new_figure(1, 1, figsize=(5.0, 4.8))
    set_limits(ax, bounds)
    draw_X_minus_F(ax, example.manifold, bounds, k)
    draw_F(ax, example.manifold, bounds, k)
    draw_D0(ax, example.energy, bounds, k)
    draw_D(ax, example.energy.cbf.unsafe, bounds, k)
    draw_X_boundary(ax, example.energy.region)
    handles = [handle("dX"), handle("F", label=r"$\mathcal{F} = \{x \in \mathcal{X}: W_0 > -\eta\}$"),
               handle("D0", label=r"$\mathcal{D}_0 = \{x \in \mathcal{X}: W_0 > 0\}$"), handle("D"),
               handle("XminusF")]
    legend_below(ax, handles, ncol=3, bbox_to_anchor=(0.5, -0.13))
    return fig


# --------------------------------------------------------------------------- Figure 3
def figure3(example, bounds=((-3.0, 4.0), (-2.5, 2.5)), k=700):
    """Figure 3: left, ``dX``, ``D`` and ``{grad W0 . e2 = 0}``; right, the zoom on ``X`` with
    ``X \\ F`` green and ``dD0`` red."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.8, 4.4))
    h = scene(a, example, bounds, k, manifold_part="all")
    h[-1] = handle("manifold", label=r"$\{\nabla W_0 \cdot e_2 = 0\}$")
    legend_below(a, h, ncol=3)
    a.set_title(r"(a) $\{\nabla W_0\cdot e_2 = 0\}$ in the plane")
    reg = example.energy.region.bounds_float()
    zoom = reg + np.array([[-0.05, 0.05], [-0.05, 0.05]])
    h = scene(b, example, zoom, max(k, 900), manifold_part="all", X_minus_F=True, dD0=True)
    legend_below(b, h, ncol=3)
    b.set_title(r"(b) zoom on $\mathcal{X}$")
    return fig


# --------------------------------------------------------------------------- chapter 3: U, D0, D
def sets_figure(example, bounds=((-7.0, 7.0), (-7.0, 7.0)), k=700):
    """The sets of Assumption 1 for a 2-D example: (a) ``U`` in the plane, (b) zoom on ``X``."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.6, 4.4))
    reg = example.energy.region.bounds_float()
    zoom = reg + np.array([[-0.1, 0.1], [-0.1, 0.1]])
    for ax, bb in ((a, bounds), (b, zoom)):
        set_limits(ax, bb)
        draw_U(ax, example.energy, bb, k)
        draw_D0(ax, example.energy, bb, k)
        draw_D(ax, example.energy.cbf.unsafe, bb, k)
        draw_X_boundary(ax, example.energy.region)
        draw_origin(ax)
    handles = [handle("U"), handle("D0", label=r"$\mathcal{D}_0 = \{x\in\mathcal{X}: W_0 > 0\}$"),
               handle("D"), handle("dX")]
    legend_below(a, handles, ncol=2)
    a.set_title(r"(a) $\mathcal{U}$ is bounded by $V = \lambda\epsilon - \kappa$ outside $\mathcal{X}$")
    b.set_title(r"(b) zoom on $\mathcal{X}$")
    return fig


# --------------------------------------------------------------------------- chapter 4: where Assumption 2 breaks
def corner_figure(example, connectivity, arcs, trajectory, zoom_b=((1.975, 2.012), (-1.006, -0.985)), k=700):
    """Two zooms where the construction of ``F`` is tight.

    (a) near ``(1.1, 0.7)``: the arc of the unsafe branch outside ``F`` (orange) and the grid
    cells of the extra components of ``S_sf`` (squares of the grid's cell size); (b) near the
    corner ``(2, -1)``: the safe branch, ``X \\ F`` and a robust trajectory recorded at every
    step, with its samples inside ``F`` marked.
    """
    from matplotlib.collections import PatchCollection

    fig, (a, b) = new_figure(1, 2, figsize=(8.8, 4.6))
    za = np.array([[1.0, 1.3], [0.45, 1.0]])
    scene(a, example, za, k, manifold_part="split", X_minus_F=True)
    a.set_aspect("auto")
    for arc in arcs:
        (ln,) = a.plot(arc["points"][:, 0], arc["points"][:, 1], color=EXTRA_COLORS["highlight"], lw=4.0,
                       alpha=0.7, zorder=2.9)
        _tag(ln, "arc_outside_F")
    cb = np.asarray(connectivity["bounds"], dtype=float)
    w, hgt = (cb[:, 1] - cb[:, 0]) / (connectivity["grid"] - 1)
    rects = []
    for i, cells in enumerate(connectivity["points"]):
        if i == connectivity["origin_component"] - 1:
            continue
        rects += [Rectangle((c[0] - w / 2, c[1] - hgt / 2), w, hgt) for c in cells]
    if rects:
        pc = PatchCollection(rects, facecolor="none", edgecolor="black", linewidth=0.7, zorder=4)
        a.add_collection(pc)
        _tag(pc, "extra_component")
    legend_below(a, [handle("XminusF"), handle("D"), handle("ssm"), handle("manifold_in_F"),
                     Line2D([], [], color=EXTRA_COLORS["highlight"], lw=4, alpha=0.7,
                            label=r"unsafe branch outside $\mathcal{F}$"),
                     Patch(facecolor="none", edgecolor="black", label="grid cells of the extra components")])
    a.set_title("(a) a piece of the closed branch lies outside $\\mathcal{F}$")

    zb = np.asarray(zoom_b, dtype=float)
    scene(b, example, zb, k, manifold_part="split", X_minus_F=True)
    b.set_aspect("auto")
    draw_trajectory(b, trajectory, "robust", start=False, lw=0.6, zorder=2.8)
    inF = example.manifold.F_contains(trajectory.x)
    (m,) = b.plot(trajectory.x[inF, 0], trajectory.x[inF, 1], "x", color=EXTRA_COLORS["inF"], ms=6, zorder=7)
    _tag(m, "samples_in_F")
    legend_below(b, [handle("XminusF"), handle("dX"), handle("ssm"), handle("manifold_in_F"),
                     Line2D([], [], color=COLORS["robust"], lw=0.6, label="robust trajectory (every Euler step)"),
                     Line2D([], [], color="black", marker="x", ls="none", label=r"steps inside $\mathcal{F}$")])
    b.set_title(r"(b) the corner $(2, -1)$, where $\mathcal{S}_{\mathrm{sf}}$ touches $\partial\mathcal{F}$")
    return fig


def g0_figure(example, singular, bounds=((0.95, 1.5), (-1.05, 1.05)), k=700):
    """Where ``g0 = d sigma/dx . g`` vanishes near ``X \\ F``, with the singular grid cells outside ``F``."""
    fig, ax = new_figure(1, 1, figsize=(5.2, 5.0))
    h = scene(ax, example, bounds, k, manifold_part="split", X_minus_F=True)
    ax.set_aspect("auto")
    draw_g0_zero(ax, example.manifold, bounds, k)
    from matplotlib.collections import PatchCollection

    pts = np.asarray(singular["singular_points"])
    sb = np.asarray(singular["bounds"], dtype=float)
    w, hgt = (sb[:, 1] - sb[:, 0]) / (singular["grid"] - 1)
    if len(pts):
        pc = PatchCollection([Rectangle((p[0] - w / 2, p[1] - hgt / 2), w, hgt) for p in pts], facecolor="none",
                             edgecolor=EXTRA_COLORS["g0_zero"], linewidth=0.7, zorder=4)
        ax.add_collection(pc)
        _tag(pc, "singular_cells")
    h += [handle("g0_zero"), Patch(facecolor="none", edgecolor=EXTRA_COLORS["g0_zero"],
                                   label=r"grid cells with $g_0 = 0$ outside $\mathcal{F}$")]
    legend_below(ax, h, ncol=2)
    return fig


# --------------------------------------------------------------------------- chapter 5: time plots
def _mark_tf(ax, tf):
    ln = ax.axvline(tf, color="0.35", ls="--", lw=0.9, zorder=0.5)
    _tag(ln, "tf")
    return ln


def lemma1_figure(runs, nominal=None, bands=None, gain=True):
    """Lemma 1 and Theorem 1 along ``runs`` (``[(x0, trajectory)]``, one column each): ``sigma``
    and ``phi``; ``|sigma - phi|`` (log scale, with the Euler ``bands``); ``W0`` (robust, and the
    ``nominal`` trajectories); and, if ``gain``, Lemma 1's gain ``k(t)``; ``t_f`` dashed."""
    ncol = len(runs)
    nrow = 4 if gain else 3
    fig, axes = new_figure(nrow, ncol, figsize=(2.9 * ncol, 2.2 * nrow), sharex="col")
    axes = np.asarray(axes).reshape(nrow, ncol)
    for j, (x0, tr) in enumerate(runs):
        tf = tr.summary.tf
        a, b, c = axes[:3, j]
        (ls,) = a.plot(tr.t, tr.sigma[:, 0], color=COLORS["robust"], label=r"$\sigma(t)$")
        _tag(ls, "sigma")
        (lp,) = a.plot(tr.t, tr.phi[:, 0], color=COLORS["phi"], ls=LINESTYLES["phi"], label=r"$\phi(t)$")
        _tag(lp, "phi")
        a.set_title(rf"$x_0 = ({x0[0]:g}, {x0[1]:g})$")
        err = np.maximum(np.abs(tr.sigma[:, 0] - tr.phi[:, 0]), 1e-9)
        (le,) = b.semilogy(tr.t, err, color=COLORS["robust"], lw=0.8, label=r"$|\sigma - \phi|$")
        _tag(le, "tracking_error")
        if bands is not None:
            (lb,) = b.semilogy(tr.t, bands[j], color="0.25", lw=1.0, label="Euler band")
            _tag(lb, "euler_band")
        (lw,) = c.plot(tr.t, tr.W0, color=COLORS["robust"], label="robust")
        _tag(lw, "W0:robust")
        if nominal is not None:
            (ln,) = c.plot(nominal[j].t, nominal[j].W0, color=COLORS["nominal"], label="nominal")
            _tag(ln, "W0:nominal")
        col = [a, b, c]
        if gain:
            d = axes[3, j]
            (lk,) = d.plot(tr.t, tr.gain, color=COLORS["robust"], lw=0.9)
            _tag(lk, "gain")
            col.append(d)
        for ax in col:
            _mark_tf(ax, tf)
        col[-1].set_xlabel(LABELS["t"])
        if j == 0:
            a.set_ylabel(LABELS["sigma"])
            b.set_ylabel(r"$|\sigma(t) - \phi(t)|$")
            c.set_ylabel(LABELS["W0"])
            if gain:
                col[-1].set_ylabel(r"$k(t, x(t))$")
            a.legend(loc="upper right")
            c.legend(loc="upper right")
            if bands is not None:
                b.legend(loc="lower right")
    return fig


def beta_figure(example, scans, runs, bounds=((0.5, 4.0), (-2.0, 2.0)), k=500):
    """(a) the reaching-phase margin against ``beta`` (``scans``: ``[(x0, TransientDesign)]``, the
    paper's ``beta`` marked); (b) the reaching phases of ``runs`` (``[(beta, trajectory)]``)."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.8, 4.2))
    # one qualitative palette (tab10), skipping the colours the book reserves (nominal red, SMC
    # green, D yellow), split in two disjoint halves: colour and marker mean x0 in (a), beta in (b)
    tab10 = matplotlib.colormaps["tab10"]
    pal_a, pal_b = [tab10(j) for j in (0, 1, 4)], [tab10(j) for j in (5, 6, 9)]
    mk_a, mk_b = ["o", "s", "^"], ["x", "+", "v"]
    styles, styles_b = ["-", "--", ":", "-."], ["--", "-.", "-"]      # (b): none dotted, as {sigma = 0} in F
    for i, (x0, d) in enumerate(scans):
        (ln,) = a.plot(d.scanned[:, 0], d.scanned[:, 1], color=pal_a[i % 3], ls=styles[i % 4],
                       marker=mk_a[i % 3], ms=4, lw=1.2, label=rf"$x_0 = ({x0[0]:g}, {x0[1]:g})$")
        _tag(ln, "margin_scan")
        if d.paper_beta is not None:
            (pm,) = a.plot([d.paper_beta], [d.paper_margin], "*", color="black", ms=10, zorder=5)
            _tag(pm, "paper_beta")
    a.axhline(0.0, color=COLORS["D_edge"], lw=1.0)
    a.plot([], [], "*", color="black", ms=9, ls="none", label=r"paper's $\beta$")
    a.set_xlabel(r"$\beta$")
    a.set_ylabel(r"min. distance to $\partial\mathcal{D}$ on $[0, t_f]$")
    legend_below(a, a.get_legend_handles_labels()[0], ncol=2)
    a.set_title(r"(a) reaching-phase margin against $\beta$")
    scene(b, example, bounds, k, manifold_part="split")
    for i, (beta, tr) in enumerate(runs):
        sel = tr.t <= tr.summary.tf
        n_sel = int(sel.sum())
        ln = b.plot(tr.x[sel, 0], tr.x[sel, 1], color=pal_b[i % 3], ls=styles_b[i % 3], lw=1.4, zorder=5,
                    marker=mk_b[i % 3], ms=6, mew=1.4, markevery=max(1, n_sel // 8), label=rf"$\beta = {beta:g}$")[0]
        _tag(ln, "trajectory:robust")
    legend_below(b, b.get_legend_handles_labels()[0], ncol=3)
    b.set_title(r"(b) reaching phases $[0, t_f]$ for a few $\beta$")
    return fig


def unknown_ic_figure(trajectory, info, t_max=1.0):
    """The remark on ``phi(0) != sigma(0)``: ``sigma`` and ``phi`` over ``[0, t_max]`` and
    ``|sigma - phi|`` (log scale), with the bound ``T`` (as printed and from the comparison
    lemma) and the observed reaching time."""
    fig, (a, b) = new_figure(1, 2, figsize=(8.6, 3.4))
    sel = trajectory.t <= t_max
    t = trajectory.t[sel]
    (ls,) = a.plot(t, trajectory.sigma[sel, 0], color=COLORS["robust"], label=r"$\sigma(t)$")
    _tag(ls, "sigma")
    (lp,) = a.plot(t, trajectory.phi[sel, 0], color=COLORS["phi"], ls=LINESTYLES["phi"], label=r"$\phi(t)$")
    _tag(lp, "phi")
    err = np.maximum(np.abs(trajectory.sigma[sel, 0] - trajectory.phi[sel, 0]), 1e-9)
    (le,) = b.semilogy(t, err, color=COLORS["robust"], lw=0.9, label=r"$|\sigma - \phi|$")
    _tag(le, "tracking_error")
    marks = [("T_paper", info["T_paper"], ":", r"$T$ as printed"),
             ("T_comparison", info["T_comparison"], "--", r"$T$ from the comparison lemma")]
    if info.get("reach_time") is not None:
        marks.append(("reach_time", info["reach_time"], "-", "observed reaching time"))
    for ax in (a, b):
        for gid, val, style, lab in marks:
            ln = ax.axvline(val, color="0.3", ls=style, lw=0.9, label=lab if ax is b else None)
            _tag(ln, gid)
        ax.set_xlabel(LABELS["t"])
    a.set_ylabel(LABELS["sigma"])
    b.set_ylabel(r"$|\sigma(t) - \phi(t)|$")
    a.legend(loc="upper right")
    b.legend(loc="upper right", fontsize=7)
    return fig
