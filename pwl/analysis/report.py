"""The paper's quantitative claims, measured on a run directory (``pwl report``).

Contract
--------
* :func:`measure(rundir, eps=None)` reads a run (:func:`pwl.analysis.rundir.load_run`)
  and returns a JSON-ready dict with one entry per claim (keys below).  A
  directory that is not a run raises :class:`pwl.errors.PwlInputError`.
* :func:`write_report(rundir, eps=None)` writes ``RUNDIR/report.json`` (the
  dict of :func:`measure`) and ``RUNDIR/report.md`` (a table and one sentence
  per claim) and returns the path of ``report.md``.  The same dict becomes
  the ``report`` field of ``summary.json`` (the claims as summary fields);
  no other field of it changes.
* Pure helpers, tested on synthetic data: :func:`shoelace_area`,
  :func:`loop_asymmetry`, :func:`weighted_line`, :func:`sign_split`.

Everything except ``reversals`` (every reversal of the run), ``ms_monotonic``
(every protocol segment), ``slip_events`` (every stick-to-slip row of the run)
and ``dem_ms`` (the end state) is measured on the last full cycle
(:func:`pwl.analysis.plots.last_cycle`): the pieces between the third-last and the last
reversal.  ``dsig`` is shown as ``dsig/P0`` and ``k`` as ``k/Kn``.

Measures
--------
``asymmetry``
    The loop is the closed polyline of piece end points in ``(gamma, dsig)``,
    each coordinate divided by its range over the loop.  Its *long axis* is
    the principal axis (largest eigenvalue) of the second moments of the
    polyline taken as a uniform wire (exact per-segment integrals, so the
    uneven spacing of the events does not bias it, and a mirror line of a
    symmetric loop is always a principal axis).  The unloading branch is
    reflected across the axis and the mean distance of its points (400, evenly
    spaced along its arc length) to the loading branch is taken; likewise the
    loading branch onto the unloading one; ``asymmetry`` is the mean of the
    two divided by the loop *width* (extent of the loop across the axis).  It
    is 0 for a loop that is its own mirror image about the long axis.
``parabola``
    Per branch, the least-squares ``dsig/P0 = c2 gamma^2 + c1 gamma + c0`` of
    the piece end points (:func:`pwl.analysis.plots.fit_parabola`), with R^2.
``stiffness``
    Per branch: ``k/Kn`` of the first piece after the reversal, the median over
    the branch's pieces, and the slope ``d(k/Kn)/d gamma`` of a least-squares
    line over the piece midpoints weighted by ``|gamma1 - gamma0|``, with its
    weighted R^2.  ``fall_rate`` is the decrease of ``k/Kn`` per unit
    ``|gamma|`` travelled away from the extremum (``-slope`` on loading, where
    gamma grows, ``+slope`` on unloading).
``reversals``
    For every ``reversal`` row: ``n_sliding``/``n_closed`` after the event and
    the ``ms`` of the piece after it.  The contacts still sliding are found by
    replaying the status column of ``events.csv`` from the prepared packing
    (closed contacts stick at the start); their ``Fn`` is the one logged on
    their last status-change row (the logs hold no per-contact force between
    changes), divided by the mean contact force (``Model.force_scale``).
``ms_monotonic``
    Per protocol segment (a branch between extrema), the number of pieces
    whose ``ms`` is lower than the previous piece's.
``slip_events``
    Over all ``stick_to_slip`` rows: fractions with ``dk < 0`` (soften),
    ``> 0`` (harden) and ``== 0`` by Eq. 30 (``dk_eq30``) and by the exact
    change (``dk_exact``), and the fraction where the two signs agree.
``energy``
    Over the last cycle: work ``W``, dissipation ``D`` and elastic energy
    change ``dE`` (log differences; ``W - dE - D`` is the energy balance), the
    shoelace area ``A`` of the closed ``(gamma, dsig)`` path, and
    ``W / (Lx0 Ly0 / 2)``.  With the top-wall force ``-Lx0 (P0 + dsig)`` and
    the right wall at ``-P0 Ly0``, ``W = -Lx0 int dsig d(dLy) - P0 (Lx0 Delta dLy
    + Ly0 Delta dLx)``; using ``dLy = Ly0 (dLx/Lx0 - gamma)`` this is
    ``W = Lx0 Ly0 int dsig dgamma - Ly0 int dsig d(dLx) - P0 (...)``, which is
    ``(Lx0 Ly0 / 2) A`` only if the volume is constant (``dLx/Lx0 = -dLy/Ly0``)
    and the path closes.  The report gives ``A``, ``W/(Lx0 Ly0/2)``, their
    ratio, and the decomposition terms (checked against the logged work).
``cycles``
    Cycle by cycle (cycles.csv, :mod:`pwl.analysis.limits`): the verdict of
    :mod:`pwl.path.limit` (``limit``, as summary.json's), a table of the
    cycles (``table``, thinned to about 40 rows for long runs by
    :func:`pwl.analysis.limits.thinned`), and ``compare``: the loop claims
    (``asymmetry``, ``parabola``, ``stiffness``) and the energy of the first
    loop of the run (between its first and third reversal) and of the loop
    of the limit (between the first reversal at or after the limit's first
    cycle and the second one after it; the last full loop when the run has
    not settled), side by side; with ``to_strain`` (``pwl report
    --to-strain``), the cycles a ratchet needs to reach that strain at its
    increment per cycle, which holds while the increment stays constant.
``dem_ms``
    The paper's DEM criterion: a closed frictional contact counts as sliding
    when ``Fs = mu Fn - |Ft| < eps * force_scale``.  **Limitation:** a run
    directory keeps only its last checkpoint, so this is evaluated at the end
    state only (``Fn``, ``Ft`` from ``u``, ``dt``, ``status`` via
    :func:`pwl.system.model.build_model`) and compared with the exact count there.
    ``eps`` defaults to the ladder 1e-6, 1e-4, 1e-2 (the user's ``eps`` is
    added to it).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pwl.analysis.plots import fit_parabola, has_full_cycle, last_cycle
from pwl.analysis.rundir import load_run, open_run
from pwl.tolerances import TIME_TIE

__all__ = ["measure", "write_report", "shoelace_area", "loop_asymmetry", "weighted_line",
           "sign_split", "DEFAULT_EPS"]

DEFAULT_EPS = (1e-6, 1e-4, 1e-2)
_N_SAMPLES = 400


# ---------------------------------------------------------------- pure helpers

def shoelace_area(x: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """Signed area of the closed polygon ``(x[k], y[k])`` (closed back to the first point).

    Positive for a counter-clockwise polygon.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _wire_moments(pts: np.ndarray):
    """Centroid and 2x2 second-moment matrix of a closed polyline taken as a uniform wire."""
    a, b = pts, np.roll(pts, -1, axis=0)
    length = np.linalg.norm(b - a, axis=1)
    total = float(length.sum())
    if total == 0:
        return pts.mean(axis=0), np.zeros((2, 2))
    c = (length[:, None] * (a + b) / 2).sum(axis=0) / total
    a, b = a - c, b - c
    m = np.zeros((2, 2))
    for p in range(2):
        for q in range(2):
            m[p, q] = np.sum(length * ((a[:, p] * a[:, q] + b[:, p] * b[:, q]) / 3
                                       + (a[:, p] * b[:, q] + b[:, p] * a[:, q]) / 6))
    return c, m / total


def _resample(pts: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced along the arc length of an open polyline."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0:
        return np.repeat(pts[:1], n, axis=0)
    keep = np.concatenate([[True], seg > 0])
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s[keep], pts[keep, 0]), np.interp(t, s[keep], pts[keep, 1])])


def _distance_to_polyline(q: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance of every point of ``q`` (n, 2) to the open polyline ``pts`` (m, 2)."""
    a, b = pts[:-1], pts[1:]
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    rel = q[:, None, :] - a[None, :, :]
    t = np.where(dd > 0, np.einsum("nmj,mj->nm", rel, d) / np.where(dd > 0, dd, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    return np.min(np.linalg.norm(q[:, None, :] - foot, axis=2), axis=1)


def loop_asymmetry(x_load: npt.ArrayLike, y_load: npt.ArrayLike, x_unload: npt.ArrayLike, y_unload: npt.ArrayLike,
                   n: int = _N_SAMPLES) -> dict[str, float]:
    """Asymmetry of a loop about its long axis (module docstring, ``asymmetry``).

    The branches are open polylines; together (loading then unloading) they
    form the loop.  Each coordinate is divided by its range over the loop.
    Returns ``asymmetry`` (mean mirrored distance / width), ``mean_distance``,
    ``width`` (normalised units) and the axis angle in normalised coordinates.
    """
    xl, yl, xu, yu = (np.asarray(v, float) for v in (x_load, y_load, x_unload, y_unload))
    allx, ally = np.concatenate([xl, xu]), np.concatenate([yl, yu])
    sx = float(np.ptp(allx)) or 1.0
    sy = float(np.ptp(ally)) or 1.0
    lo = np.column_stack([xl / sx, yl / sy])
    un = np.column_stack([xu / sx, yu / sy])
    loop = np.concatenate([lo, un])
    c, m = _wire_moments(loop)
    w, vec = np.linalg.eigh(m)
    axis = vec[:, int(np.argmax(w))]
    normal = np.array([-axis[1], axis[0]])

    def reflect(p):
        rel = p - c
        return p - 2.0 * np.outer(rel @ normal, normal)

    across = (loop - c) @ normal
    width = float(across.max() - across.min())
    d1 = _distance_to_polyline(reflect(_resample(un, n)), lo).mean()
    d2 = _distance_to_polyline(reflect(_resample(lo, n)), un).mean()
    mean_d = float(0.5 * (d1 + d2))
    return {"asymmetry": mean_d / width if width > 0 else 0.0, "mean_distance": mean_d, "width": width,
            "axis_angle_deg": float(np.degrees(np.arctan2(axis[1], axis[0])) % 180.0)}


def weighted_line(x: npt.ArrayLike, y: npt.ArrayLike, w: npt.ArrayLike) -> dict[str, float]:
    """Weighted least-squares ``y = slope x + intercept`` and its weighted R^2."""
    x, y, w = (np.asarray(v, float) for v in (x, y, w))
    sw = float(w.sum())
    if x.size < 2 or sw <= 0:
        return {"slope": float("nan"), "intercept": float("nan"), "r2": float("nan")}
    xm, ym = float((w * x).sum() / sw), float((w * y).sum() / sw)
    sxx = float((w * (x - xm) ** 2).sum())
    slope = float((w * (x - xm) * (y - ym)).sum() / sxx) if sxx > 0 else float("nan")
    intercept = ym - slope * xm
    ss_tot = float((w * (y - ym) ** 2).sum())
    ss_res = float((w * (y - slope * x - intercept) ** 2).sum())
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)
    return {"slope": slope, "intercept": intercept, "r2": r2}


def sign_split(a: npt.ArrayLike, b: npt.ArrayLike | None = None) -> dict[str, float]:
    """Fractions of ``a < 0``, ``a > 0``, ``a == 0`` (and sign agreement with ``b``)."""
    a = np.asarray(a, float)
    n = a.size
    out: dict[str, float] = {"n": int(n), "soften": int(np.sum(a < 0)), "harden": int(np.sum(a > 0)),
           "zero": int(np.sum(a == 0))}
    for key in ("soften", "harden", "zero"):
        out[f"frac_{key}"] = out[key] / n if n else 0.0
    if b is not None:
        b = np.asarray(b, float)
        agree = int(np.sum(np.sign(a) == np.sign(b)))
        out["agree"], out["frac_agree"] = agree, agree / n if n else 0.0
    return out


# ---------------------------------------------------------------- measures

def _branches(p: dict, idx: np.ndarray):
    """(name, piece indices) of the loading and unloading branch of the last cycle."""
    up = p["dsig1"][idx] > p["dsig0"][idx]
    return [("loading", idx[up]), ("unloading", idx[~up])]


def _path(p: dict, sel: np.ndarray):
    """End points (gamma, dsig) of a run of consecutive pieces, start point first."""
    if sel.size == 0:
        return np.zeros(0), np.zeros(0)
    return (np.concatenate([[p["gamma0"][sel[0]]], p["gamma1"][sel]]),
            np.concatenate([[p["dsig0"][sel[0]]], p["dsig1"][sel]]))


def _measure_loop(p: dict, idx: np.ndarray, p0: float, kn: float) -> dict:
    br = dict(_branches(p, idx))
    (gl, sl), (gu, su) = _path(p, br["loading"]), _path(p, br["unloading"])
    asym = loop_asymmetry(gl, sl, gu, su) if gl.size >= 2 and gu.size >= 2 else None
    parab, stiff = {}, {}
    for name, sel in br.items():
        g, s = _path(p, sel)
        if np.unique(g).size >= 3:
            c, r2 = fit_parabola(g, s / p0)
            parab[name] = {"c2": float(c[0]), "c1": float(c[1]), "c0": float(c[2]), "r2": float(r2),
                           "points": int(g.size)}
        if sel.size:
            k = p["k"][sel] / kn
            mid = 0.5 * (p["gamma0"][sel] + p["gamma1"][sel])
            fit = weighted_line(mid, k, np.abs(p["gamma1"][sel] - p["gamma0"][sel]))
            direction = 1.0 if name == "loading" else -1.0
            stiff[name] = {"k_first": float(k[0]), "k_median": float(np.median(k)),
                           "k_max": float(k.max()), "first_is_max": bool(k[0] >= k.max()),
                           "first_over_median": float(k[0] / np.median(k)) if np.median(k) else float("nan"),
                           "slope": fit["slope"], "r2": fit["r2"],
                           "fall_rate": -direction * fit["slope"], "pieces": int(sel.size)}
    return {"asymmetry": asym, "parabola": parab, "stiffness": stiff}


def _replay_status(data) -> tuple[list, np.ndarray]:
    """Sliding contacts after every reversal event, by replaying events.csv's status column."""
    ev, pk = data.events, data.packing
    status = np.where(np.asarray(pk.dn) < 0, 1, 0)
    last_fn = np.where(np.asarray(pk.dn) < 0, -pk.material.kn * np.asarray(pk.dn), 0.0)
    last_kind = np.array([""] * pk.n_contacts, dtype=object)
    last_t = np.zeros(pk.n_contacts)
    code = {"open": 0, "stick": 1, "slip": 2}
    out = []
    n = ev["event"].size if "event" in ev else 0
    for r in range(n):
        c = int(ev["contact"][r])
        if c >= 0 and ev["status"][r] in code:
            status[c] = code[ev["status"][r]]
            last_fn[c] = ev["fn"][r]
            last_kind[c] = ev["kind"][r]
            last_t[c] = ev["t"][r]
        end_of_event = r == n - 1 or ev["event"][r + 1] != ev["event"][r]
        if end_of_event:
            first = np.nonzero(ev["event"] == ev["event"][r])[0][0]
            if ev["kind"][first] == "reversal":
                sl = np.nonzero(status == 2)[0]
                out.append((first, sl, last_fn[sl].copy(), [str(last_kind[s]) for s in sl],
                            last_t[sl].copy()))
    return out, status


def _measure_reversals(data, force_scale: float) -> list:
    p, ev, pk = data.pieces, data.events, data.packing
    rows = []
    for first, sliding, fn, kinds, t_fn in _replay_status(data)[0]:
        e = ev["event"][first]
        rows_e = np.nonzero(ev["event"] == e)[0]
        t = float(ev["t"][first])
        after = np.nonzero(p["t0"] >= t - TIME_TIE * max(1.0, abs(t)))[0]
        ms_after = float(p["ms"][after[0]]) if after.size else float("nan")
        n_sl = int(ev["n_sliding"][first])
        contacts = []
        for c, f, kind, tf in zip(sliding, fn, kinds, t_fn):
            here = rows_e[ev["contact"][rows_e] == c]
            contacts.append({"contact": int(c), "i": int(pk.contacts_i[c]), "j": int(pk.contacts_j[c]),
                             "fn_rel": float(f / force_scale), "fn_logged_at_t": float(tf), "last_change": kind,
                             "changed_here": str(ev["kind"][here[0]]) if here.size else ""})
        rows.append({"event": int(e), "t": t, "dsig_over_p0": float(ev["dsig"][first] / data.pressure),
                     "n_sliding": n_sl, "n_closed": int(ev["n_closed"][first]), "ms_after": ms_after,
                     "exactly_zero": n_sl == 0, "replay_matches": len(contacts) == n_sl,
                     "sliding": contacts})
    return rows


def _measure_monotonic(p: dict) -> dict:
    segs = []
    for s in np.unique(p["segment"]):
        sel = np.nonzero(p["segment"] == s)[0]
        d = np.diff(p["ms"][sel])
        segs.append({"segment": int(s), "pieces": int(sel.size), "decreases": int(np.sum(d < 0)),
                     "sliding_decreases": int(np.sum(np.diff(p["n_sliding"][sel]) < 0)),
                     "increases": int(np.sum(d > 0)), "ms_start": float(p["ms"][sel[0]]),
                     "ms_end": float(p["ms"][sel[-1]])})
    return {"segments": segs, "total_decreases": int(sum(s["decreases"] for s in segs)),
            "total_sliding_decreases": int(sum(s["sliding_decreases"] for s in segs)),
            "monotonic": all(s["decreases"] == 0 for s in segs)}


def _measure_slip(ev: dict) -> dict:
    if "kind" not in ev:
        e = np.zeros(0)
        return {"eq30": sign_split(e, e), "exact": sign_split(e), "agree": 0, "frac_agree": 0.0, "n": 0}
    m = ev["kind"] == "stick_to_slip"
    eq, ex = ev["dk_eq30"][m], ev["dk_exact"][m]
    both = sign_split(eq, ex)
    return {"n": int(m.sum()), "eq30": {k: v for k, v in both.items() if "agree" not in k},
            "exact": sign_split(ex), "agree": both["agree"], "frac_agree": both["frac_agree"]}


def _trapz(y0, y1, x0, x1) -> float:
    """Exact integral of a piecewise-linear y dx over segments (pieces are linear)."""
    return float(np.sum(0.5 * (y0 + y1) * (x1 - x0)))


def _measure_energy(data, idx: np.ndarray) -> dict:
    p, pk = data.pieces, data.packing
    if idx.size == 0:
        return {}
    prev = idx[0] - 1
    w0 = p["work"][prev] if prev >= 0 else 0.0
    d0 = p["dissipated"][prev] if prev >= 0 else 0.0
    lx0, ly0 = pk.box.lx, pk.box.ly
    p0 = data.pressure
    # wall displacements at the start of each piece: the previous row's end (0 before the first)
    dlx0 = np.where(idx > 0, p["dlx"][np.maximum(idx - 1, 0)], 0.0)
    dly0 = np.where(idx > 0, p["dly"][np.maximum(idx - 1, 0)], 0.0)
    dlx1, dly1 = p["dlx"][idx], p["dly"][idx]
    s0, s1 = p["dsig0"][idx], p["dsig1"][idx]
    work = float(p["work"][idx[-1]] - w0)
    diss = float(p["dissipated"][idx[-1]] - d0)
    de = float(p["elastic_energy1"][idx[-1]] - p["elastic_energy0"][idx[0]])
    int_dly = _trapz(s0, s1, dly0, dly1)
    int_dlx = _trapz(s0, s1, dlx0, dlx1)
    int_gamma = _trapz(s0, s1, p["gamma0"][idx], p["gamma1"][idx])
    delta_lx, delta_ly = float(dlx1[-1] - dlx0[0]), float(dly1[-1] - dly0[0])
    w_decomp = -lx0 * int_dly - p0 * (lx0 * delta_ly + ly0 * delta_lx)
    g, s = _path(p, idx)
    area = abs(shoelace_area(g, s))
    half = lx0 * ly0 / 2
    return {"work": work, "dissipated": diss, "elastic_change": de,
            "balance": work - de - diss, "balance_rel": (work - de - diss) / abs(diss) if diss else 0.0,
            "loop_area": area, "loop_area_over_p0": area / p0,
            "work_over_half_area": work / half, "ratio_work_to_area": (work / half) / area if area else float("nan"),
            "dissipated_over_half_area": diss / half,
            "ratio_dissipated_to_area": (diss / half) / area if area else float("nan"),
            "deviatoric_work": -lx0 * int_dly,
            "lx0": lx0, "ly0": ly0,
            "work_decomposition": w_decomp, "decomposition_error": (w_decomp - work) / abs(work) if work else 0.0,
            "int_dsig_dgamma": int_gamma, "int_dsig_dlx": int_dlx,
            "p0_terms": -p0 * (lx0 * delta_ly + ly0 * delta_lx),
            "volume_term": lx0 * ly0 / 2 * int_gamma - ly0 * int_dlx,
            "gamma_drift": float(g[-1] - g[0]), "relative_volume_change": delta_lx / lx0 + delta_ly / ly0}


def _measure_dem(data, eps) -> dict:
    from pwl.system.model import build_model
    pk = data.packing
    model = build_model(pk, data.options.get("control", "stress"), data.options.get("wall_force", "initial"))
    st = data.state
    eps_values = sorted(set(DEFAULT_EPS) | ({float(eps)} if eps is not None else set()))
    if st is None:
        return {"available": False, "eps_user": eps, "rows": []}
    u, dt, status = (np.asarray(st[k]) for k in ("u", "dt", "status"))
    dn = model.dn0 + model.cnT @ u.astype(float)
    closed = status != 0
    fn = np.where(closed, -model.kn * dn, 0.0)
    ft = np.where(closed, -model.kt * dt.astype(float), 0.0)
    fs = model.mu * fn - np.abs(ft)
    fric = closed & model.frictional
    n_fric = int(fric.sum())
    n_exact = int(np.sum(fric & (status == 2)))
    rows = []
    for e in eps_values:
        dem = fric & (fs < e * model.force_scale)
        n = int(dem.sum())
        rows.append({"eps": e, "n_sliding": n, "ms": n / n_fric if n_fric else 0.0,
                     "extra_weak": int(np.sum(dem & (status != 2))),
                     "missed_exact": int(np.sum(fric & (status == 2) & ~dem)),
                     "user": eps is not None and e == float(eps)})
    return {"available": True, "eps_user": eps, "n_frictional_closed": n_fric, "n_sliding_exact": n_exact,
            "ms_exact": n_exact / n_fric if n_fric else 0.0, "force_scale": model.force_scale,
            "min_fs_rel": float(fs[fric].min() / model.force_scale) if n_fric else float("nan"),
            "rows": rows}


def _loop_from(data, t: float) -> np.ndarray:
    """The pieces of the loop between the first reversal at or after cycle time ``t`` and the second one after it
    (empty when the run has no such loop)."""
    from pwl.analysis.plots import _reversal_times
    p = data.pieces
    t_rev = _reversal_times(data.events)
    eps = TIME_TIE * max(1.0, abs(t))
    later = t_rev[t_rev >= t - eps]
    if later.size < 3:
        return np.zeros(0, dtype=int)
    ta, tb = later[0], later[2]
    e = TIME_TIE * max(1.0, abs(tb))
    return np.nonzero((p["t0"] >= ta - e) & (p["t1"] <= tb + e))[0]


#: The columns of a report's table of cycles.
_CYCLE_TABLE = ("cycle", "n_events", "same_events", "dload", "dgamma", "dissipated", "released", "loop_area",
                "ms_reversals", "du_trans", "du_rot", "dinc", "rot_disks")


def _measure_cycles(data, rundir, to_strain: float | None) -> dict:
    from pwl.analysis.limits import run_cycles, thinned
    from pwl.path.limit import cycles_to_strain, row_label
    from pwl.path.runner import verdict_dict
    cy = run_cycles(rundir)
    if cy.verdict is None:
        return {"available": False}
    v = cy.verdict
    rows = [dict({c: r.get(c, "") for c in _CYCLE_TABLE}, repeats=row_label(r)) for r in cy.rows]
    show = thinned(len(rows), (v.since, v.events_from))
    kn = float(data.packing.material.kn)
    loops = {"first": _loop_from(data, 0.0)}
    if v.settled and v.since is not None:
        loops["limit"] = _loop_from(data, float(v.since))
    else:
        loops["last"] = last_cycle(data)
    compare = {}
    for name, idx in loops.items():
        if idx.size:
            m = _measure_loop(data.pieces, idx, data.pressure, kn)
            m["energy"] = _measure_energy(data, idx)
            m["t0"], m["t1"] = float(data.pieces["t0"][idx[0]]), float(data.pieces["t1"][idx[-1]])
            compare[name] = m
    # Ms right after the reversals, from cycles.csv: of cycle 0 and of the limit's first (or the last) cycle
    at = {"first": 0, "limit": v.since, "last": len(rows) - 1}
    for name, m in compare.items():
        k = at[name]
        m["ms_reversals"] = ([float(x) for x in cy.rows[k].get("ms_reversals", "").split(";") if x]
                             if k is not None and 0 <= k < len(rows) else [])
        m["ms_reversals_cycle"] = k
    out = {"available": True, "limit": verdict_dict(v), "n_cycles": len(rows), "table": [rows[i] for i in show],
           "thinned": len(show) < len(rows), "compare": compare}
    if to_strain is not None:
        n = cycles_to_strain(v, float(v.gamma), float(to_strain)) if v.gamma is not None else None
        out["to_strain"] = {"target": float(to_strain), "cycles": n, "gamma": v.gamma,
                            "dgamma": v.increment.get("dgamma")}
    return out


def measure(rundir: str | Path, eps: float | None = None, to_strain: float | None = None) -> dict[str, Any]:
    """All measured claims of a run directory as a JSON-ready dict.

    Parameters
    ----------
    rundir : str or Path
        A run directory.
    eps : float, optional
        The user's DEM threshold, added to :data:`DEFAULT_EPS` (``dem_ms``).
    to_strain : float, optional
        A strain to extrapolate a ratchet to (``cycles["to_strain"]``: the
        cycles its increment per cycle takes, while it stays constant).

    Returns
    -------
    dict
        One entry per claim (the keys of the module docstring).

    Raises
    ------
    PwlInputError
        If ``rundir`` is not a run directory.
    """
    from pwl.system.model import build_model
    data = load_run(rundir)
    p = data.pieces
    idx = last_cycle(data)
    kn = float(data.packing.material.kn)
    wall_force = str(data.options.get("wall_force", "initial"))
    force_scale = build_model(data.packing, data.options.get("control", "stress"), wall_force).force_scale
    out = {"rundir": str(rundir), "n_disks": int(data.packing.n_disks), "pressure": data.pressure, "kn": kn,
           "wall_force": wall_force,
           "amplitude_over_p0": float(data.protocol.get("amplitude", float("nan")) / data.pressure)
           if "amplitude" in data.protocol else None,
           "full_cycle": has_full_cycle(data),
           "cycle": {"pieces": int(idx.size), "t0": float(p["t0"][idx[0]]) if idx.size else None,
                     "t1": float(p["t1"][idx[-1]]) if idx.size else None}}
    out.update(_measure_loop(p, idx, data.pressure, kn))
    out["reversals"] = _measure_reversals(data, force_scale)
    out["ms_monotonic"] = _measure_monotonic(p)
    out["slip_events"] = _measure_slip(data.events)
    out["energy"] = _measure_energy(data, idx)
    out["dem_ms"] = _measure_dem(data, eps)
    out["cycles"] = _measure_cycles(data, rundir, to_strain)
    return _jsonable(out)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


# ---------------------------------------------------------------- Markdown

def _g(x, fmt=".4g") -> str:
    return "—" if x is None else format(x, fmt)


def _markdown(r: dict) -> str:
    L = [f"# Report: the paper's claims measured on `{r['rundir']}`", "",
         f"{r['n_disks']} disks, P0 = {_g(r['pressure'])}, Kn = {_g(r['kn'])}, amplitude "
         f"{_g(r['amplitude_over_p0'])} P0, wall loads on the {r.get('wall_force', 'initial')} box"
         + (" (Eq. 1 linearised)" if r.get("wall_force", "initial") == "initial" else
            " (P0 Ly, P0 Lx to first order: --wall-force current)")
         + f". Loop quantities are measured on the last full cycle "
         f"(t = {_g(r['cycle']['t0'])} to {_g(r['cycle']['t1'])}, {r['cycle']['pieces']} pieces)"
         + ("" if r["full_cycle"] else " — **the run has no full cycle: all pieces are used**") + ".", ""]
    a = r["asymmetry"]
    L += ["## 1. Symmetry of the loop about its long axis", "",
          "The paper claims the loop is symmetric about its long axis. Measured: mirrored branch distance "
          f"/ loop width = **{_g(a and a['asymmetry'])}** (0 = perfectly symmetric; coordinates "
          "normalised by their ranges, see `pwl.analysis.report`).", "",
          "| asymmetry | mean mirrored distance | width | long-axis angle (normalised, deg) |",
          "| --- | --- | --- | --- |"]
    if a:
        L.append(f"| {_g(a['asymmetry'])} | {_g(a['mean_distance'])} | {_g(a['width'])} | "
                 f"{_g(a['axis_angle_deg'])} |")
    L += ["", "## 2. Parabola per branch", "",
          "The paper claims each side of the loop fits a parabola. Measured R² below "
          "(fit of dsig/P0 = c2 γ² + c1 γ + c0 over the piece end points).", "",
          "| branch | c2 | c1 | c0 | R² | points |", "| --- | --- | --- | --- | --- | --- |"]
    for name, f in r["parabola"].items():
        L.append(f"| {name} | {_g(f['c2'])} | {_g(f['c1'])} | {_g(f['c0'])} | {_g(f['r2'], '.6f')} | "
                 f"{f['points']} |")
    L += ["", "## 3. Stiffness after the extrema and its fall", "",
          "The paper claims k is largest just after each extremum and falls close to linearly with "
          "deformation. Measured: first-piece k against the branch median and maximum, and a "
          "length-weighted line of k/Kn against γ.", "",
          "| branch | k/Kn first | k/Kn median | first/median | first is max | slope d(k/Kn)/dγ | "
          "fall rate per |Δγ| | R² |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, s in r["stiffness"].items():
        L.append(f"| {name} | {_g(s['k_first'])} | {_g(s['k_median'])} | {_g(s['first_over_median'])} | "
                 f"{s['first_is_max']} | {_g(s['slope'])} | {_g(s['fall_rate'])} | {_g(s['r2'])} |")
    L += ["", "## 4. Ms at the reversals", "",
          "The paper claims every sliding contact sticks at a reversal (Ms = 0), and explains exceptions "
          "by weak contacts counted by a DEM threshold and by contacts that slide again at once. "
          "Measured: Ms exactly after each reversal; contacts still sliding are listed with Fn "
          "(at their last status change) over the mean contact force. The LCP keeps a contact "
          "sliding when sticking it would violate Fs >= 0 (README, The model).", "",
          "| t | dsig/P0 | n_sliding | n_closed | Ms of next piece | exactly 0 | still sliding (contact: Fn/<Fn>) |",
          "| --- | --- | --- | --- | --- | --- | --- |"]
    for v in r["reversals"]:
        sl = ", ".join(f"{c['contact']} ({c['i']}-{c['j']}): {_g(c['fn_rel'], '.3g')} at t = "
                       f"{_g(c['fn_logged_at_t'])} ({c['last_change'] or 'initial'}"
                       + (", at this reversal" if c["changed_here"] else "") + ")" for c in v["sliding"])
        L.append(f"| {_g(v['t'])} | {_g(v['dsig_over_p0'])} | {v['n_sliding']} | {v['n_closed']} | "
                 f"{_g(v['ms_after'])} | {v['exactly_zero']} | {sl or '—'} |")
    m = r["ms_monotonic"]
    L += ["", "## 5. Monotonic rise of Ms between extrema", "",
          f"The paper claims Ms rises monotonically between extrema. Measured: {m['total_decreases']} "
          "decreases of Ms from one piece to the next within a branch in total, "
          f"{m['total_sliding_decreases']} of them with fewer sliding contacts (the rest: more closed "
          "contacts in the denominator).", "",
          "| segment | pieces | Ms decreases | n_sliding decreases | Ms increases | Ms start | Ms end |",
          "| --- | --- | --- | --- | --- | --- | --- |"]
    for s in m["segments"]:
        L.append(f"| {s['segment']} | {s['pieces']} | {s['decreases']} | {s['sliding_decreases']} | "
                 f"{s['increases']} | "
                 f"{_g(s['ms_start'])} | {_g(s['ms_end'])} |")
    e = r["slip_events"]
    L += ["", "## 6. Softening and hardening stick-to-slip events", "",
          "The paper claims that most stick-to-slip events soften (Eq. 30: Δk < 0) but a fraction "
          f"hardens. Measured over all {e['n']} stick-to-slip rows, with the sign agreement of Eq. 30 "
          f"and the exact change: {_g(e['frac_agree'], '.3f')}.", "",
          "| Δk from | soften | harden | zero | frac soften | frac harden |",
          "| --- | --- | --- | --- | --- | --- |"]
    for name in ("eq30", "exact"):
        s = e[name]
        L.append(f"| {name} | {s['soften']} | {s['harden']} | {s['zero']} | {_g(s['frac_soften'], '.3f')} | "
                 f"{_g(s['frac_harden'], '.3f')} |")
    en = r["energy"]
    if en:
        L += ["", "## 7. Energy dissipated per cycle against the loop area", "",
              "The dissipated energy per cycle equals the work of the walls (closed cycle, up to the "
              "elastic energy change), which is (Lx0 Ly0/2) × loop area only if the volume is constant. "
              f"Measured: W/(Lx0 Ly0/2) / area = **{_g(en['ratio_work_to_area'])}**, "
              f"D/(Lx0 Ly0/2) / area = **{_g(en['ratio_dissipated_to_area'])}** (W differs from D by "
              "dE, which the P0 term of a cycle not closed in volume nearly cancels).", "",
              "| quantity | value |", "| --- | --- |"]
        for key, label in (("work", "work W per cycle (F·L)"), ("dissipated", "dissipated D per cycle"),
                           ("elastic_change", "elastic energy change dE"),
                           ("balance", "W − dE − D"), ("loop_area", "loop area in (γ, dsig) (F/L)"),
                           ("work_over_half_area", "W / (Lx0 Ly0 / 2)"),
                           ("dissipated_over_half_area", "D / (Lx0 Ly0 / 2)"),
                           ("ratio_work_to_area", "[W / (Lx0 Ly0/2)] / area"),
                           ("ratio_dissipated_to_area", "[D / (Lx0 Ly0/2)] / area"),
                           ("deviatoric_work", "−Lx0 ∫dsig dLy (deviatoric work)"),
                           ("volume_term", "Lx0 Ly0/2 ∫dsig dγ − Ly0 ∫dsig dLx (volume-change term)"),
                           ("p0_terms", "−P0 (Lx0 ΔLy + Ly0 ΔLx) (open-path term)"),
                           ("decomposition_error", "relative error of the work decomposition"),
                           ("gamma_drift", "γ drift over the cycle"),
                           ("relative_volume_change", "ΔV/V over the cycle")):
            L.append(f"| {label} | {_g(en[key])} |")
    d = r["dem_ms"]
    L += ["", "## 8. DEM-style Ms with a threshold", "",
          "The paper's DEM counts a contact as sliding when Fs < eps; the exact solver knows the "
          "statuses. Measured at the **end state only** (the run keeps only its last checkpoint): "
          f"exact Ms = {_g(d.get('ms_exact'))} ({d.get('n_sliding_exact', '—')} of "
          f"{d.get('n_frictional_closed', '—')} closed frictional contacts); eps is relative to the mean "
          "contact force.", "",
          "| eps | DEM n_sliding | DEM Ms | counted but sticking | sliding but missed |",
          "| --- | --- | --- | --- | --- |"]
    for row in d.get("rows", []):
        L.append(f"| {_g(row['eps'], 'g')}{' (user)' if row['user'] else ''} | {row['n_sliding']} | "
                 f"{_g(row['ms'])} | {row['extra_weak']} | {row['missed_exact']} |")
    L += _markdown_cycles(r.get("cycles") or {})
    return "\n".join(L) + "\n"


def _num_or_none(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _markdown_cycles(c: dict) -> list[str]:
    L = ["", "## 9. Cycles", ""]
    if not c.get("available"):
        return L + ["No verdict: the run has no cycles.csv, or its cycles.csv has no columns that compare a cycle "
                    "with the one before."]
    v = c["limit"]
    L += [f"Verdict over {c['n_cycles']} complete cycles: **{v['verdict']}**. " + v["evidence"]
          + ". A cycle repeats the one before when its event sequence (contacts, kinds, order) is the "
          "same, the loads of its events agree within the tolerance and its start state equals the previous start, "
          "or advances by the same increment (docs/cycles.md).", ""]
    ts = c.get("to_strain")
    if ts:
        L += [f"To strain {ts['target']:g}: " + (f"**{ts['cycles']} more cycles** at dgamma = {_g(ts['dgamma'])} per "
              f"cycle from gamma = {_g(ts['gamma'])} — an extrapolation, which holds while the increment stays "
              "constant." if ts["cycles"] is not None else "no extrapolation (not a ratchet of the strain toward "
              "it)."), ""]
    names = list(c["compare"])
    if names:
        L += ["The paper's claims on the first loop and on the " + ("limit's" if "limit" in names else "last")
              + " loop:", "", "| claim | " + " | ".join(f"{n} (t = {_g(c['compare'][n]['t0'])} to "
                                                        f"{_g(c['compare'][n]['t1'])})" for n in names) + " |",
              "| --- |" + " --- |" * len(names)]

        def cell(n, get):
            try:
                return _g(get(c["compare"][n]))
            except (KeyError, TypeError):
                return "—"
        claims = (("loop asymmetry", lambda m: m["asymmetry"]["asymmetry"]),
                  ("parabola R², loading", lambda m: m["parabola"]["loading"]["r2"]),
                  ("parabola R², unloading", lambda m: m["parabola"]["unloading"]["r2"]),
                  ("k/Kn first / median, loading", lambda m: m["stiffness"]["loading"]["first_over_median"]),
                  ("k fall rate per |Δγ|, loading", lambda m: m["stiffness"]["loading"]["fall_rate"]),
                  ("dissipated D (F·L)", lambda m: m["energy"]["dissipated"]),
                  ("work W (F·L)", lambda m: m["energy"]["work"]),
                  ("loop area in (γ, dsig)", lambda m: m["energy"]["loop_area"]),
                  ("[D / (Lx0 Ly0/2)] / area", lambda m: m["energy"]["ratio_dissipated_to_area"]),
                  ("γ drift", lambda m: m["energy"]["gamma_drift"]))
        for label, get in claims:
            L.append(f"| {label} | " + " | ".join(cell(n, get) for n in names) + " |")
        L.append("| Ms just after the reversals (of cycle k) | " + " | ".join(
            ", ".join(_g(x, ".3g") for x in c["compare"][n].get("ms_reversals", [])) + " (k = "
            + str(c["compare"][n].get("ms_reversals_cycle")) + ")" for n in names) + " |")
        L.append("")
    L += [("Cycles (thinned: the first and last five, every few, and those around the limit):" if c["thinned"]
           else "Cycles:"), "",
          "| cycle | events | same events | dload | dgamma | dissipated | released | loop area | Ms after reversals "
          "| du_trans | du_rot | dinc | rotating disks | repeats |", "| --- |" + " --- |" * 13]
    for r in c["table"]:
        cells = [r["cycle"], r["n_events"], r["same_events"] or "—"]
        cells += [_g(_num_or_none(r[k]), ".3g") for k in ("dload", "dgamma", "dissipated", "released", "loop_area")]
        cells += [", ".join(_g(float(x), ".3g") for x in r["ms_reversals"].split(";") if x) or "—"]
        cells += [_g(_num_or_none(r[k]), ".3g") for k in ("du_trans", "du_rot", "dinc")]
        cells += [r["rot_disks"].replace(";", " ") or "—", r["repeats"] or "—"]
        L.append("| " + " | ".join(str(x) for x in cells) + " |")
    return L


def write_report(rundir: str | Path, eps: float | None = None, to_strain: float | None = None) -> Path:
    """Write ``RUNDIR/report.json`` and ``RUNDIR/report.md``, and the same
    numbers as the ``report`` field of ``summary.json``; return the path of
    ``report.md``.

    Parameters
    ----------
    rundir : str or Path
        A finished run directory.
    eps : float, optional
        The user's DEM threshold (``dem_ms``).
    to_strain : float, optional
        A strain to extrapolate a ratchet to (``cycles``).

    Returns
    -------
    Path
        ``RUNDIR/report.md``.

    Raises
    ------
    PwlInputError
        If ``rundir`` is not a run directory, or the run is not finished (no
        ``summary.json``: ``pwl run --resume RUNDIR`` finishes it).
    """
    from pwl.errors import PwlInputError
    from pwl.io.runlog import read_json, write_json

    run = open_run(rundir)
    if not run.has("summary.json"):  # a killed run: the rest of its protocol is still to come
        raise PwlInputError(str(rundir), "the run is not finished (no summary.json), so a report would measure "
                            "only part of its protocol", f"finish it first with: pwl run --resume {rundir}")
    r = measure(rundir, eps, to_strain)
    rundir = Path(rundir)
    (rundir / "report.json").write_text(json.dumps(r, indent=1) + "\n", encoding="utf-8")
    summary = read_json(rundir / "summary.json")
    write_json(rundir / "summary.json", {**summary, "report": r})
    md = rundir / "report.md"
    md.write_text(_markdown(r), encoding="utf-8")
    return md
