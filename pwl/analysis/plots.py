"""Figures of a run directory: the paper's Figures 1-3, the stiffness, the packing.

Contract
--------
* A run is given as a :class:`pwl.analysis.runs.Run` (:func:`pwl.run`,
  :func:`pwl.load_run`), a run directory's path, or the column view
  :class:`~pwl.analysis.rundir.RunData` (:func:`pwl.analysis.rundir.load_run`:
  CSV columns become numpy arrays, float with ``nan`` for empty fields; the
  text columns ``kind``, ``cause``, ``status``, ``j``, ``method`` stay strings).
* Every figure function ``figure_*(data, stem=None, *, ax=None)`` draws
  its figure and returns the :class:`matplotlib.figure.Figure`.  With ``ax``
  it draws into the given axes (a pair of axes for the two-panel figures)
  and returns their figure; without it, it makes a new figure that no
  pyplot state holds (a notebook shows it as the cell's value).  With
  ``stem`` (an output path without suffix) it also writes ``stem.png`` and
  ``stem.svg``.  Nothing here selects a matplotlib backend or shows a window.
* :func:`plot_run` writes all figures into ``RUNDIR/figures`` (or ``outdir``)
  and returns the paths written, in order.
* Pure helpers, tested on their own: :func:`fit_parabola` (least-squares
  ``y = c2 x^2 + c1 x + c0`` and its R^2), :func:`classify` (the regions of
  the paper's Figure 3), :func:`last_cycle` (the pieces of the last full
  loop), :func:`has_full_cycle`, :func:`slip_points` (stick-to-slip events oriented so that
  ``Vs >= 0`` per travelled load).

Conventions (docs/formats.md): ``gamma = dLx/Lx0 - dLy/Ly0``; ``dsig`` and
``k`` in F/L, shown as ``dsig/P0`` and ``k/Kn``; ``V*`` is per unit gamma, so
on unloading branches every ``V*`` has the opposite sign of the motion per
travelled load -- Figure 3 multiplies each event by ``sign(vs)`` (a contact
that starts to slide has ``Vs >= 0`` per travelled load), which leaves the
sign of ``dk_eq30 = -Kt vt vs sgn_dt`` unchanged.  The ``Vs = 0`` line uses
the disk-disk ``mu`` (walls are frictionless by default).

Limitation: a run directory keeps only its last checkpoint, so the packing
picture shows the end state of the run.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from pwl.analysis.rundir import RunData, load_run
from pwl.tolerances import TIME_TIE

__all__ = ["fit_parabola", "classify", "last_cycle", "has_full_cycle", "cycle_note", "FULL_CYCLE_REVERSALS",
           "slip_points", "as_data", "end_state_geometry",
           "figure_loop", "figure_ms", "figure_slip_events", "figure_stiffness",
           "figure_packing", "plot_run"]

LOAD_COLOUR, UNLOAD_COLOUR = "tab:red", "tab:blue"
SOFT_COLOUR, HARD_COLOUR = "tab:red", "tab:blue"
GAMMA_LABEL = "γ = ΔLx/Lx0 − ΔLy/Ly0"
DSIG_LABEL = "Δσ / P0"
#: Reversals that bound a full loop: the third-last and the last of three.
FULL_CYCLE_REVERSALS = 3


# ---------------------------------------------------------------- pure helpers

def fit_parabola(x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, float]:
    """Least-squares ``y = c[0] x^2 + c[1] x + c[2]``.

    Parameters
    ----------
    x, y : array_like, shape (n,)
        At least 3 points with distinct ``x``.

    Returns
    -------
    c : ndarray, shape (3,)
        The coefficients, highest power first.
    r2 : float
        ``1 - SS_res/SS_tot`` (1.0 when ``y`` is constant and fitted exactly).
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    c = np.polyfit(x, y, 2)
    res = y - np.polyval(c, x)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ss_res = float(np.sum(res ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)
    return c, r2


def classify(x: float, y: float, a: float) -> str:
    """Region of the paper's Figure 3 of a point ``(x, y) = (Vt sgnDt, Vn)``.

    Since ``Vs = (mu Kn / Kt)(y + a x)``, the point is ``"non-sliding"``
    when ``y + a x < 0`` (Vs < 0); otherwise Eq. 30, ``dk = -Kt x Vs``,
    makes it ``"softening"`` for ``x > 0`` and ``"hardening"`` for
    ``x < 0`` (``x == 0`` counts as hardening: dk = 0).

    Parameters
    ----------
    x, y : float
        ``Vt sgnDt`` and ``Vn`` of a contact.
    a : float
        ``Kt / (mu Kn)``.

    Returns
    -------
    str
        ``"non-sliding"``, ``"softening"`` or ``"hardening"``.
    """
    if y + a * x < 0:
        return "non-sliding"
    return "softening" if x > 0 else "hardening"


def _reversal_times(events: dict) -> np.ndarray:
    """Sorted ``t`` of the ``reversal`` rows of an events column dict (empty without them)."""
    if "kind" not in events or "t" not in events:
        return np.array([])
    return np.sort(events["t"][events["kind"] == "reversal"])


def has_full_cycle(data: RunData) -> bool:
    """Whether the run holds a full loop: at least :data:`FULL_CYCLE_REVERSALS` reversals.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).

    Returns
    -------
    bool
        False when :func:`last_cycle` falls back on all the pieces.
    """
    return bool(_reversal_times(as_data(data).events).size >= FULL_CYCLE_REVERSALS)


def cycle_note(data: RunData) -> str:
    """A sentence for a run without a full cycle ("" for a run with one).

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).

    Returns
    -------
    str
        ``"RUNDIR has no full cycle (K reversals; a loop needs 3): ..."``,
        which ``pwl report`` and ``pwl plot`` print as a note.
    """
    data = as_data(data)
    if has_full_cycle(data):
        return ""
    k = _reversal_times(data.events).size
    n = data.pieces["t0"].size if "t0" in data.pieces else 0
    where = data.rundir if data.rundir is not None else "the run"
    return (f"{where} has no full cycle ({k} reversal{'s' * (k != 1)}; a loop needs "
            f"{FULL_CYCLE_REVERSALS}): the loop, the stiffness and the cycle's energy use all its {n} "
            f"piece{'s' * (n != 1)}")


def _cycle_title(data: RunData, what: str) -> str:
    """``what`` over the last full cycle, or over the whole run when there is none."""
    return f"{what} over the last full cycle" if has_full_cycle(data) else f"{what}: no full cycle, all pieces"


def last_cycle(data: RunData) -> np.ndarray:
    """Indices of the pieces of the last full loop (between the 3rd-last and last reversal).

    With fewer than three reversals (no complete loop, :func:`has_full_cycle`)
    all pieces are returned.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).

    Returns
    -------
    ndarray of int, shape (n,)
        Row numbers of the pieces table, increasing.
    """
    data = as_data(data)
    p = data.pieces
    n = p["t0"].size if "t0" in p else 0
    t_rev = _reversal_times(data.events)
    if t_rev.size < FULL_CYCLE_REVERSALS:
        return np.arange(n)
    ta, tb = t_rev[-3], t_rev[-1]
    eps = TIME_TIE * max(1.0, abs(tb))
    return np.nonzero((p["t0"] >= ta - eps) & (p["t1"] <= tb + eps))[0]


def slip_points(data: RunData) -> dict:
    """Stick-to-slip events oriented per travelled load: ``x = Vt sgnDt``, ``y = Vn``.

    Each row is multiplied by ``sign(vs)`` (``+1`` where ``vs == 0``), so
    every point has ``Vs >= 0``; ``dk_eq30`` and ``dk_exact`` are unchanged.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).

    Returns
    -------
    dict of str to ndarray
        ``x``, ``y``, ``vs``, ``dk_eq30``, ``dk_exact``, each of shape
        ``(n,)``, one entry per ``stick_to_slip`` row.
    """
    ev = as_data(data).events
    if "kind" not in ev:
        empty = np.zeros(0)
        return {"x": empty, "y": empty, "vs": empty, "dk_eq30": empty, "dk_exact": empty}
    m = ev["kind"] == "stick_to_slip"
    vs = ev["vs"][m]
    s = np.where(vs < 0, -1.0, 1.0)
    return {"x": s * ev["vt"][m] * ev["sgn_dt"][m], "y": s * ev["vn"][m], "vs": s * vs,
            "dk_eq30": ev["dk_eq30"][m], "dk_exact": ev["dk_exact"][m]}


def _loading(p: dict, idx) -> np.ndarray:
    return p["dsig1"][idx] > p["dsig0"][idx]


def _paths(stem: str | os.PathLike) -> list[Path]:
    """``[stem.png, stem.svg]``."""
    stem = Path(stem)
    return [stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".svg")]


def _save(fig: Figure, stem: str | os.PathLike) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (150 dpi) and ``stem.svg``; returns the two paths."""
    out = _paths(stem)
    out[0].parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out[0], dpi=150)
    fig.savefig(out[1])
    return out


def as_data(run: Any) -> RunData:
    """The column view of a run, as the figure functions read it.

    Parameters
    ----------
    run : Run, RunData or path
        A :class:`pwl.analysis.runs.Run`, a :class:`RunData`, or a run directory.

    Returns
    -------
    RunData
    """
    if isinstance(run, RunData):
        return run
    if isinstance(run, (str, os.PathLike)):
        return load_run(Path(run))
    if hasattr(run, "data") and callable(run.data):
        return run.data()
    raise TypeError(f"expected a pwl Run, RunData or a run directory, got {type(run).__name__}")


def _axes(ax: Any, n: int, figsize: tuple[float, float]) -> tuple[Figure, list[Axes]]:
    """``n`` axes to draw into: ``ax`` as given (one Axes, or a sequence of ``n``), or a new figure's."""
    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        axes = fig.subplots(1, n, squeeze=False)[0]
        return fig, list(axes)
    given = [ax] if isinstance(ax, Axes) else list(ax)
    if len(given) != n or not all(isinstance(a, Axes) for a in given):
        raise TypeError(f"ax: expected {'one matplotlib Axes' if n == 1 else f'a sequence of {n} Axes'}, "
                        f"got {ax!r}")
    root: Any = given[0].figure
    while not isinstance(root, Figure):  # axes of a subfigure: its root figure
        root = root.figure
    return root, given


def _done(fig: Figure, stem: str | os.PathLike | None) -> Figure:
    if stem is not None:
        _save(fig, stem)
    return fig


def _legend(ax, **kwargs) -> None:
    """A legend, where the axes have labelled artists (a run without pieces has none)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def _branch_runs(mask: np.ndarray):
    """(start, stop) of the maximal runs of equal values in a boolean array."""
    if mask.size == 0:
        return []
    cut = np.nonzero(mask[1:] != mask[:-1])[0] + 1
    edges = np.concatenate([[0], cut, [mask.size]])
    return list(zip(edges[:-1], edges[1:]))


# ---------------------------------------------------------------- Figure 1

def figure_loop(data: Any, stem: str | os.PathLike | None = None, *, ax: Axes | None = None) -> Figure:
    """Figure 1: dsig/P0 against gamma over the last full cycle, with a parabola per side.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).
    stem : path, optional
        Also write ``stem.png`` and ``stem.svg``.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    data = as_data(data)
    p, p0 = data.pieces, data.pressure
    idx = last_cycle(data)
    load = _loading(p, idx)
    fig, (ax,) = _axes(ax, 1, (6.4, 4.8))
    for side, colour, name in ((True, LOAD_COLOUR, "loading"), (False, UNLOAD_COLOUR, "unloading")):
        sel = idx[load == side]
        if sel.size == 0:
            continue
        segs = np.stack([np.column_stack([p["gamma0"][sel], p["dsig0"][sel] / p0]),
                         np.column_stack([p["gamma1"][sel], p["dsig1"][sel] / p0])], axis=1)
        # (matplotlib's stub wants a sequence of segments; the (n, 2, 2) array is one)
        ax.add_collection(LineCollection(segs, colors=colour, linewidths=2.0,  # type: ignore[arg-type]
                                         label=f"{name} (exact path)"))
        gx = np.concatenate([p["gamma0"][sel], p["gamma1"][sel]])
        gy = np.concatenate([p["dsig0"][sel], p["dsig1"][sel]]) / p0
        if np.unique(gx).size >= 3:
            c, r2 = fit_parabola(gx, gy)
            xs = np.linspace(gx.min(), gx.max(), 200)
            ax.plot(xs, np.polyval(c, xs), "--", color="k" if side else "0.45", lw=1.2,
                    label=f"{name} parabola fit, R² = {r2:.5f}")
    ax.autoscale_view()
    ax.set_xlabel(GAMMA_LABEL)
    ax.set_ylabel(DSIG_LABEL)
    ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 3))
    ax.set_title(_cycle_title(data, "Stress-strain loop"))
    _legend(ax, fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    return _done(fig, stem)


# ---------------------------------------------------------------- Figure 2

def figure_ms(data: Any, stem: str | os.PathLike | None = None, *, ax: Axes | None = None) -> Figure:
    """Figure 2: Ms against cycle time t (step function) over just over one cycle.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).
    stem : path, optional
        Also write ``stem.png`` and ``stem.svg``.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    data = as_data(data)
    p, ev = data.pieces, data.events
    t_end = float(np.nanmax(p["t1"])) if p["t1"].size else 0.0
    t_start = max(0.0, t_end - 1.1)
    sel = np.nonzero(p["t1"] >= t_start)[0]
    fig, (ax,) = _axes(ax, 1, (6.4, 4.0))
    if sel.size:
        edges = np.concatenate([p["t0"][sel], [p["t1"][sel[-1]]]])
        edges[0] = max(edges[0], t_start)
        ax.stairs(p["ms"][sel], edges, color="k", lw=1.3, label="Ms (exact)")
    t_rev = ev["t"][ev["kind"] == "reversal"] if "kind" in ev else np.array([])
    first = True
    for t in t_rev[(t_rev >= t_start) & (t_rev <= t_end)]:
        ax.axvline(t, ls="--", color="tab:gray", lw=1.0, label="extremum of Δσ" if first else None)
        first = False
    if t_end > t_start:  # a run without pieces has no time axis to span
        ax.set_xlim(t_start, t_end)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("cycle time t  (Δσ = A sin 2πt)")
    ax.set_ylabel("Ms = sliding / closed frictional contacts")
    ax.set_title("Fraction of sliding contacts")
    _legend(ax, fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    return _done(fig, stem)


# ---------------------------------------------------------------- Figure 3

def _slip_panel(ax, pts, dk, a, name):
    x, y = pts["x"], pts["y"]
    n = x.size
    soft, hard = int(np.sum(dk < 0)), int(np.sum(dk > 0))
    xl = 1.1 * float(np.max(np.abs(x))) if n and np.max(np.abs(x)) > 0 else 1.0
    yl = 1.1 * float(np.max(np.abs(y))) if n and np.max(np.abs(y)) > 0 else 1.0
    xs = np.array([-xl, xl])
    # regions: Vs < 0 below the line y = -a x; softening x > 0 above it; hardening x < 0 above it
    ax.fill_between(xs, -a * xs, -yl * 10, color="0.85", label="non-sliding (Vs < 0)", zorder=0)
    ax.fill_between([0, xl], [0, -a * xl], yl * 10, color=SOFT_COLOUR, alpha=0.08,
                    label="softening (Vt sgnDt > 0)", zorder=0)
    ax.fill_between([-xl, 0], [a * xl, 0], yl * 10, color=HARD_COLOUR, alpha=0.08,
                    label="hardening (Vt sgnDt < 0, Vs > 0)", zorder=0)
    ax.plot(xs, -a * xs, "k-", lw=1.0, label="Vs = 0: Vn = −(Kt/μKn) Vt sgnDt")
    ax.axvline(0, color="k", lw=0.5, ls=":")
    ax.scatter(x[dk < 0], y[dk < 0], s=14, c=SOFT_COLOUR, label=f"Δk < 0 ({soft})", zorder=3)
    ax.scatter(x[dk > 0], y[dk > 0], s=14, c=HARD_COLOUR, label=f"Δk > 0 ({hard})", zorder=3)
    other = ~((dk < 0) | (dk > 0))
    if np.any(other):
        ax.scatter(x[other], y[other], s=14, c="0.4", marker="x", label=f"Δk = 0 ({int(other.sum())})",
                   zorder=3)
    ax.set_xlim(-xl, xl)
    ax.set_ylim(-yl, yl)
    def frac(c):
        return (c / n if n else 0.0)
    ax.set_title(f"{name}: soft {frac(soft):.2f}, hard {frac(hard):.2f}  (n = {n})", fontsize=10)
    ax.set_xlabel("Vt* sgnDt  (L per unit |γ|)")
    ax.set_ylabel("Vn*  (L per unit |γ|)")
    ax.ticklabel_format(style="sci", scilimits=(-2, 3))
    ax.legend(fontsize=6.5, loc="lower left")


def figure_slip_events(data: Any, stem: str | os.PathLike | None = None, *,
                       ax: Sequence[Axes] | None = None) -> Figure:
    """Figure 3: stick-to-slip events in the (Vt sgnDt, Vn) plane, by Eq. 30 and by the exact dk.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).
    stem : path, optional
        Also write ``stem.png`` and ``stem.svg``.
    ax : sequence of two matplotlib.axes.Axes, optional
        Draw into these two axes (left, right panel); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    data = as_data(data)
    mat = data.packing.material
    a = mat.kt / (mat.mu * mat.kn) if mat.mu > 0 and mat.kn > 0 else np.inf
    pts = slip_points(data)
    fig, axes = _axes(ax, 2, (11, 4.8))
    _slip_panel(axes[0], pts, pts["dk_eq30"], a, "Δk of Eq. 30")
    _slip_panel(axes[1], pts, pts["dk_exact"], a, "exact Δk")
    if ax is None:
        fig.suptitle("Stick-to-slip events (V* oriented so that Vs ≥ 0)")
    return _done(fig, stem)


# ---------------------------------------------------------------- stiffness

def figure_stiffness(data: Any, stem: str | os.PathLike | None = None, *,
                     ax: Sequence[Axes] | None = None) -> Figure:
    """Stiffness k/Kn against gamma (one step per piece) and against Ms, last full cycle.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`).
    stem : path, optional
        Also write ``stem.png`` and ``stem.svg``.
    ax : sequence of two matplotlib.axes.Axes, optional
        Draw into these two axes (left, right panel); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    data = as_data(data)
    p, kn = data.pieces, data.packing.material.kn
    idx = last_cycle(data)
    load = _loading(p, idx)
    fig, (ax1, ax2) = _axes(ax, 2, (11, 4.5))
    labelled = set()
    for start, stop in _branch_runs(load):
        sel = idx[start:stop]
        side = bool(load[start])
        colour = LOAD_COLOUR if side else UNLOAD_COLOUR
        name = "loading" if side else "unloading"
        xs = np.column_stack([p["gamma0"][sel], p["gamma1"][sel]]).ravel()
        ys = np.repeat(p["k"][sel] / kn, 2)
        ax1.plot(xs, ys, color=colour, lw=1.3, label=None if name in labelled else name)
        ax2.scatter(p["ms"][sel], p["k"][sel] / kn, s=12, c=colour, label=None if name in labelled else name)
        labelled.add(name)
    ax1.set_xlabel(GAMMA_LABEL)
    ax1.set_ylabel("k / Kn   (k = dΔσ/dγ)")
    ax1.ticklabel_format(axis="x", style="sci", scilimits=(-3, 3))
    ax1.set_title(_cycle_title(data, "Stiffness"))
    ax2.set_xlabel("Ms")
    ax2.set_ylabel("k / Kn")
    ax2.set_title("Stiffness against the sliding fraction")
    for a in (ax1, ax2):
        a.grid(alpha=0.3)
        _legend(a, fontsize=8)
    return _done(fig, stem)


# ---------------------------------------------------------------- packing picture

def end_state_geometry(data: Any) -> dict:
    """Disk centres, walls, contact segments, Fn and sliding flags at the run's end state.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`); its ``state`` (the checkpoint) gives the
        displacements and statuses, the prepared packing where it has none.

    Returns
    -------
    dict
        ``positions`` (shape ``(N, 2)``), ``radii`` and ``rattler`` (``(N,)``),
        ``walls`` (the four wall coordinates), ``seg_a``, ``seg_b`` (``(M, 2)``:
        the ends of each contact's segment), ``fn``, ``closed``, ``sliding`` (``(M,)``).
    """
    from pwl.system.model import build_model

    data = as_data(data)
    pk = data.packing
    model = build_model(pk)
    n_dof = model.dofs.n_dof
    st = data.state or {}
    u = np.asarray(st.get("u", np.zeros(n_dof)), float)
    status = np.asarray(st.get("status", (model.dn0 < 0).astype(np.int8)))
    pos = np.array(pk.positions, float).copy()
    dd = model.dofs.disk_dof
    act = dd >= 0
    pos[act, 0] += u[dd[act]]
    pos[act, 1] += u[dd[act] + 1]
    box = pk.box
    walls = {"left": box.x_left, "right": box.x_right + u[model.dofs.right],
             "bottom": box.y_bottom, "top": box.y_top + u[model.dofs.top]}
    dn = model.dn0 + model.cnT @ u
    closed = status != 0
    fn = np.where(closed, -model.kn * dn, 0.0)
    ci, cj = np.asarray(pk.contacts_i), np.asarray(pk.contacts_j)
    a = pos[ci]
    b = np.empty_like(a)
    disk = cj >= 0
    b[disk] = pos[cj[disk]]
    wall_foot = {-1: lambda q: (walls["left"], q[1]), -2: lambda q: (walls["right"], q[1]),
                 -3: lambda q: (q[0], walls["bottom"]), -4: lambda q: (q[0], walls["top"])}
    for k in np.nonzero(~disk)[0]:
        b[k] = wall_foot[int(cj[k])](a[k])
    return {"positions": pos, "radii": np.asarray(pk.radii, float), "rattler": np.asarray(pk.rattler, bool),
            "walls": walls, "seg_a": a, "seg_b": b, "fn": fn, "closed": closed, "sliding": status == 2}


def figure_packing(data: Any, stem: str | os.PathLike | None = None, title: str = "End state", *,
                   ax: Axes | None = None) -> Figure:
    """The packing at the run's end: disks (rattlers grey), force network (width by Fn), sliding in red.

    Parameters
    ----------
    data : Run, RunData or path
        The run (:func:`as_data`); the state drawn is its ``state``.
    stem : path, optional
        Also write ``stem.png`` and ``stem.svg``.
    title : str
        The start of the title.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    g = end_state_geometry(data)
    fig, (ax,) = _axes(ax, 1, (7.5, 7.5))
    circles = [Circle(c, r) for c, r in zip(g["positions"], g["radii"])]
    face = np.where(g["rattler"][:, None], np.array([[0.6, 0.6, 0.6, 1.0]]), np.array([[0.85, 0.9, 1.0, 1.0]]))
    ax.add_collection(PatchCollection(circles, facecolors=face, edgecolors="0.35", linewidths=0.4))
    m = g["closed"] & (g["fn"] > 0)
    fmax = float(g["fn"][m].max()) if np.any(m) else 1.0
    segs = np.stack([g["seg_a"], g["seg_b"]], axis=1)
    for sel, colour, label, wmin in ((m & ~g["sliding"], "k", "force chain (width ∝ Fn)", 0.3),
                                     (m & g["sliding"], "red", "sliding contact", 2.5)):
        if np.any(sel):
            widths = np.maximum(wmin, 0.3 + 3.5 * g["fn"][sel] / fmax)
            ax.add_collection(LineCollection(segs[sel], linewidths=widths, colors=colour, label=label,
                                             capstyle="round", zorder=3 if colour == "red" else 2))
    w = g["walls"]
    ax.plot([w["left"], w["right"], w["right"], w["left"], w["left"]],
            [w["bottom"], w["bottom"], w["top"], w["top"], w["bottom"]], color="k", lw=2.0)
    ax.set_aspect("equal")
    pad = 0.02 * max(w["right"] - w["left"], w["top"] - w["bottom"])
    ax.set_xlim(w["left"] - pad, w["right"] + pad)
    ax.set_ylim(w["bottom"] - pad, w["top"] + pad)
    n_sl = int(np.sum(m & g["sliding"]))
    ax.set_title(f"{title}: {int(m.sum())} closed contacts, {n_sl} sliding "
                 f"(red), rattlers grey", fontsize=10)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    _legend(ax, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=2, frameon=False)
    return _done(fig, stem)


# ---------------------------------------------------------------- all

FIGURES = (("fig1_loop", figure_loop), ("fig2_ms", figure_ms), ("fig3_slip_events", figure_slip_events),
           ("stiffness", figure_stiffness), ("packing", figure_packing))


def plot_run(rundir: str | Path, outdir: str | os.PathLike | None = None, events: Iterable[int] = (),
             extrema: bool = False) -> list[Path]:
    """Write every figure of a run directory (PNG and SVG) into ``outdir`` (default ``RUNDIR/figures``).

    Parameters
    ----------
    rundir : path
        A run directory.
    outdir : path, optional
        Where to write the figures.
    events : iterable of int
        Event numbers after which to add a picture of the packing,
        ``packing-eventN`` (the states come from replaying the run,
        :func:`pwl.path.runner.state_at_event`).
    extrema : bool
        Add such a picture after every reversal.

    Returns
    -------
    list of Path
        The files written, PNG then SVG of each figure, in the order of :data:`FIGURES`.
    """
    data = load_run(rundir)
    outdir = Path(outdir) if outdir is not None else Path(rundir) / "figures"
    os.makedirs(outdir, exist_ok=True)
    files: list[Path] = []
    for name, func in FIGURES:
        func(data, outdir / name)
        files += _paths(outdir / name)
    chosen = list(events)
    if extrema:
        ev = data.events
        chosen += [int(e) for e, k in zip(ev.get("event", []), ev.get("kind", [])) if k == "reversal"]
    for n in sorted(set(chosen)):
        files += _packing_at_event(rundir, data, n, outdir)
    return files


def _packing_at_event(rundir: str | Path, data: RunData, n: int, outdir: Path) -> list[Path]:
    from dataclasses import replace

    from pwl.path.runner import state_at_event
    st = state_at_event(rundir, n)
    state = {"u": st.u, "dt": st.dt, "status": st.status, "sgn": st.sgn}
    stem = outdir / f"packing-event{n}"
    figure_packing(replace(data, state=state), stem,
                   title=f"After event {n} (dsig/P0 = {st.dsig / data.packing.pressure:+.4f})")
    return _paths(stem)


# ---------------------------------------------------------------- cycles

from typing import TYPE_CHECKING  # noqa: E402 - the cycle figures' own imports

if TYPE_CHECKING:
    from pwl.analysis.limits import RunCycles


def _spans(cycles: list[int]) -> list[tuple[int, int]]:
    """Runs of consecutive cycle numbers as ``(first, last)``."""
    out: list[tuple[int, int]] = []
    for c in cycles:
        if out and c == out[-1][1] + 1:
            out[-1] = (out[-1][0], c)
        else:
            out.append((c, c))
    return out


def _mark_cycles(ax, cycles) -> None:
    """Shade the near-periodic cycles and mark the limit (from its first cycle on) on an axes of cycle index."""
    from pwl.path.limit import near_periodic
    plateau = near_periodic(cycles.rows)
    for k, (a, b) in enumerate(_spans(plateau)):
        ax.axvspan(a - 0.5, b + 0.5, color="0.85", lw=0, label="near-periodic (states close, events differ)"
                   if k == 0 else None)
    v = cycles.verdict
    if v is not None and v.settled and v.since is not None:
        ax.axvspan(v.since - 0.5, len(cycles.rows) - 0.5, color="tab:green", alpha=0.15, lw=0,
                   label=f"{v.verdict} from cycle {v.since}")
        if v.events_from is not None and v.events_from < v.since:
            ax.axvline(v.events_from, color="tab:green", ls=":", lw=1, label=f"events repeat from {v.events_from}")


def _fig_ax(ax, figsize) -> tuple[Figure, Axes]:
    """A new figure and axes, or the given axes and the figure it is on (:func:`_axes`)."""
    fig, axes = _axes(ax, 1, figsize)
    return fig, axes[0]


def _positive(y: np.ndarray) -> np.ndarray:
    """``|y|`` with zeros (and NaN) masked, for a log axis."""
    y = np.abs(np.asarray(y, dtype=float))
    return np.where(y > 0, y, np.nan)


def plot_cycle_drift(cycles: "RunCycles", ax: "Axes | None" = None) -> "Figure":
    """The drift per cycle against the cycle index, log scale: ``|dgamma|``, ``dwall`` and ``du_rot``.

    Parameters
    ----------
    cycles : pwl.analysis.limits.RunCycles
    ax : matplotlib Axes, optional
        Draw there; a new figure otherwise.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _fig_ax(ax, (7, 3))
    c = cycles.columns
    k = c.get("cycle", np.zeros(0))
    if k.size:
        ax.semilogy(k, _positive(c["dgamma"]), ".-", label="|dgamma| per cycle")
        ax.semilogy(k, _positive(c["dwall"]), ".-", label="walls' drift / r (start to start)")
        ax.semilogy(k, _positive(c["du_rot"]), ".-", label="largest disk rotation r dθ / r")
        _mark_cycles(ax, cycles)
    ax.set_xlabel("cycle")
    ax.set_ylabel("drift per cycle")
    _legend(ax, fontsize=7)
    return fig


def plot_cycle_dissipation(cycles: "RunCycles", ax: "Axes | None" = None) -> "Figure":
    """The dissipation per cycle (slip plus released, F·L) against the cycle index.

    Parameters
    ----------
    cycles : pwl.analysis.limits.RunCycles
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _fig_ax(ax, (7, 3))
    c = cycles.columns
    k = c.get("cycle", np.zeros(0))
    if k.size:
        ax.plot(k, c["dissipated"] + c["released"], ".-", color="tab:red", label="dissipated per cycle")
        _mark_cycles(ax, cycles)
    ax.set_xlabel("cycle")
    ax.set_ylabel("dissipation (F·L)")
    _legend(ax, fontsize=7)
    return fig


def plot_cycle_distance(cycles: "RunCycles", ax: "Axes | None" = None) -> "Figure":
    """The distance of each cycle's start state to the previous start, log scale, and the tolerance.

    Parameters
    ----------
    cycles : pwl.analysis.limits.RunCycles
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from pwl.tolerances import LIMIT_STATE
    fig, ax = _fig_ax(ax, (7, 3))
    c = cycles.columns
    k = c.get("cycle", np.zeros(0))
    if k.size:
        ax.semilogy(k, _positive(c["du_trans"]), ".-", label="translations")
        ax.semilogy(k, _positive(c["du_rot"]), ".-", label="rotations")
        ax.semilogy(k, _positive(c["ddt"]), ".-", label="springs Dt")
        ax.semilogy(k, _positive(c["dinc"]), ".-", label="change of the increment (dinc)")
        ax.axhline(LIMIT_STATE, color="k", ls="--", lw=0.8, label=f"LIMIT_STATE = {LIMIT_STATE:g}")
        _mark_cycles(ax, cycles)
    ax.set_xlabel("cycle")
    ax.set_ylabel("state distance / r")
    _legend(ax, fontsize=7)
    return fig


def plot_cycles(cycles: "RunCycles", ax: "Sequence[Axes] | None" = None) -> "Figure":
    """Drift, dissipation and state distance per cycle, stacked, with the near-periodic cycles and the limit marked.

    Parameters
    ----------
    cycles : pwl.analysis.limits.RunCycles
    ax : sequence of three matplotlib Axes, optional
        Draw there (drift, dissipation, distance); a new figure otherwise.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is None:
        fig = Figure(figsize=(7.5, 8.5), layout="constrained")
        axes = list(fig.subplots(3, 1, sharex=True))
    else:
        fig, axes = _axes(ax, 3, (7.5, 8.5))
    plot_cycle_drift(cycles, axes[0])
    plot_cycle_dissipation(cycles, axes[1])
    plot_cycle_distance(cycles, axes[2])
    v = cycles.verdict
    fig.suptitle("Cycles: " + ("no cycles.csv" if v is None else
                               f"{v.verdict}" + (f" from cycle {v.since}" if v.settled else "")
                               + f" ({v.cycles} complete cycles)"), fontsize=10)
    return fig


def figure_cycles(rundir: str | Path, stem: str | os.PathLike) -> list[Path]:
    """Write :func:`plot_cycles` of a run as ``stem.png`` and ``stem.svg``; nothing without cycles.csv."""
    from pwl.analysis.limits import run_cycles
    cycles = run_cycles(rundir)
    if cycles.verdict is None:
        return []
    return _save(plot_cycles(cycles), stem)
