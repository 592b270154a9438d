"""A DEM run of the cyclic test against the exact quasi-static path of the same test.

Contract
--------
* :func:`read_dem_csv` reads a DEM time series: the columns of the Yade
  script ``pwl/io/scripts/yade_biaxial.py`` (``t``, ``dsig``, ``gamma``,
  ``ms``; docs/interop.md) or, through ``columns``, any CSV with a cycle
  time, the stress difference and the strain (``ms`` optional), with a
  time unit (``period``), a stress factor and the sign of the strain.
* :class:`ExactPath` holds a run's pieces (``pieces.csv``) and gives the
  exact ``gamma`` and ``Ms`` at a DEM sample: the sample's protocol
  segment comes from its time ``t``, its place on the segment from its load
  ``dsig`` (the path is linear in the load on each piece, and a jump at an
  instability is a step at one load).
* :func:`compare` measures the DEM's departure from the exact path:

  - the error ``e(t) = (gamma_DEM - gamma_exact) / R``, ``R`` the exact
    path's peak-to-peak ``gamma`` over the compared times, and its least
    squares split ``e = offset + in_phase * s(t) + lag * c(t) + rest`` with
    ``s = dsig / max|dsig|`` (the load's shape: a compliance difference) and
    ``c = (d dsig/dt) / (2 pi max|dsig|)`` (``cos 2 pi t`` for the sine: a
    response delayed by ``delay`` cycles has ``lag = -pi delay``);
  - after each extremum of the load: the secant stiffness over
    :data:`~pwl.tolerances.COMPARE_WINDOW` of the peak-to-peak load, for
    both, and the exact path's stiffness on its first piece; ``Ms`` at the
    load that window away from the extremum, before the reversal and after
    it (the DEM's sample nearest that load on each segment);
  - per full cycle ``[k, k+1]``: the loop area ``∮ dsig dgamma`` of the
    DEM samples and of the exact path at the same samples (the same
    trapezoid sum, closed back to the start, as ``cycles.csv``'s
    ``loop_area``), and ``cycles.csv``'s exact area.

* :func:`figure_compare` draws the overlay (loop, ``Ms(t)``, ``e(t)``) as
  PNG and SVG.  :func:`compare_run` does all of it for ``pwl compare``.

Units: ``dsig`` in the packing's F/L, ``t`` in protocol cycles, ``gamma``
with pwl's sign (``dLx/Lx0 - dLy/Ly0``, docs/conventions.md).
"""
from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from pwl.analysis.rundir import open_run
from pwl.errors import PwlInputError  # noqa: E402
from pwl.tolerances import COMPARE_TIME_SLACK, COMPARE_WINDOW  # noqa: E402

__all__ = ["DEM_COLUMNS", "DemSeries", "parse_columns", "read_dem_csv", "ExactPath", "loop_area", "fit_error",
           "compare", "figure_compare", "compare_run"]

#: The quantities :func:`read_dem_csv` reads and their default column names
#: (those of ``yade_biaxial.py``'s CSV); ``ms`` is optional.
DEM_COLUMNS = {"t": "t", "dsig": "dsig", "gamma": "gamma", "ms": "ms"}
_REQUIRED = ("t", "dsig", "gamma")
_COLUMNS_FIX = "map them with --columns t=COL,dsig=COL,gamma=COL[,ms=COL]"


@dataclass(frozen=True)
class DemSeries:
    """A DEM time series in pwl's units.

    Attributes
    ----------
    t, dsig, gamma : ndarray, shape (n,)
        Cycle time (non-decreasing), stress difference (F/L), strain.
    ms : ndarray, shape (n,), or None
        Fraction of sliding contacts, where the file has it.
    source : str
        The file read.
    """

    t: np.ndarray
    dsig: np.ndarray
    gamma: np.ndarray
    ms: np.ndarray | None
    source: str = ""


def parse_columns(text: str | None, option: str = "--columns") -> dict[str, str]:
    """The column mapping of ``"t=time,dsig=q,gamma=eps"`` over :data:`DEM_COLUMNS`.

    Parameters
    ----------
    text : str or None
        Comma-separated ``NAME=COLUMN`` pairs, NAME one of ``t``, ``dsig``,
        ``gamma``, ``ms``; None or empty gives the defaults.
    option : str
        The option's name, for the error message.

    Returns
    -------
    dict of str to str
        Every NAME to its column (the defaults where not given).

    Raises
    ------
    PwlInputError
        On a pair without ``=`` or an unknown NAME.
    """
    out = dict(DEM_COLUMNS)
    for part in (text or "").split(","):
        if not part.strip():
            continue
        name, eq, col = part.partition("=")
        name, col = name.strip(), col.strip()
        if not eq or not col:
            raise PwlInputError(option, f"{part.strip()!r} is not NAME=COLUMN", "e.g. --columns t=time,gamma=strain")
        if name not in DEM_COLUMNS:
            raise PwlInputError(option, f"unknown name {name!r}", f"use one of {', '.join(DEM_COLUMNS)}")
        out[name] = col
    return out


def read_dem_csv(path: str | os.PathLike, columns: Mapping[str, str] | None = None, period: float = 1.0,
                 dsig_scale: float = 1.0, gamma_sign: float = 1.0) -> DemSeries:
    """Read a DEM time series.

    Parameters
    ----------
    path : str or path-like
        A CSV file with a header row.
    columns : mapping, optional
        NAME to column (:func:`parse_columns`); default :data:`DEM_COLUMNS`.
    period : float
        The file's time of one load cycle: ``t = column / period``.
    dsig_scale : float
        ``dsig = column * dsig_scale`` (e.g. ``P0`` when the file holds ``dsig/P0``).
    gamma_sign : float
        ``+1``, or ``-1`` for a file with the paper's Eq. 2 sign.

    Returns
    -------
    DemSeries

    Raises
    ------
    PwlInputError
        If the file is unreadable, lacks a column, has a non-numeric entry,
        fewer than four rows, or a decreasing time.
    """
    cols = dict(columns) if columns is not None else dict(DEM_COLUMNS)
    name = str(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = [h.strip() for h in next(reader, [])]
            rows = [r for r in reader if r and any(x.strip() for x in r)]
    except OSError as exc:
        raise PwlInputError(name, f"cannot read the file: {exc.strerror or exc}", "check the path") from None
    except UnicodeDecodeError:
        raise PwlInputError(name, "not a text CSV file", "give the DEM's CSV time series") from None
    wanted = [k for k in DEM_COLUMNS if k in _REQUIRED or cols[k] in header]
    for k in _REQUIRED:
        if cols[k] not in header:
            raise PwlInputError(name, f"no column {cols[k]!r} for {k} in its header ({', '.join(header)})",
                                _COLUMNS_FIX)
    if cols["ms"] not in header and columns is not None and "ms" in columns and columns["ms"] != DEM_COLUMNS["ms"]:
        raise PwlInputError(name, f"no column {cols['ms']!r} for ms in its header", _COLUMNS_FIX)
    data: dict[str, list[float]] = {k: [] for k in wanted}
    where = {k: header.index(cols[k]) for k in wanted}
    for line, row in enumerate(rows, start=2):
        for k in wanted:
            try:
                data[k].append(float(row[where[k]]))
            except (ValueError, IndexError):
                raise PwlInputError(f"{name}:{line}", f"column {cols[k]!r} is not a number",
                                    "give a numeric CSV") from None
    if len(rows) < 4:
        raise PwlInputError(name, f"{len(rows)} data rows", "need at least 4 samples of the DEM run")
    for what, value in (("--period", period), ("--dsig-scale", dsig_scale)):
        if not math.isfinite(value) or value == 0:
            raise PwlInputError(what, f"must be a finite non-zero number, got {value!r}", "e.g. 1")
    arr = {k: np.asarray(v, dtype=float) for k, v in data.items()}
    if not all(np.isfinite(a).all() for a in arr.values()):
        raise PwlInputError(name, "has a non-finite entry", "give finite numbers")
    t = arr["t"] / period
    if np.any(np.diff(t) < 0):
        bad = int(np.flatnonzero(np.diff(t) < 0)[0]) + 3
        raise PwlInputError(f"{name}:{bad}", "the time decreases", "give the samples in time order")
    return DemSeries(t=t, dsig=arr["dsig"] * dsig_scale, gamma=arr["gamma"] * (1.0 if gamma_sign >= 0 else -1.0),
                     ms=arr.get("ms"), source=name)


class ExactPath:
    """The exact path of a run, from its ``pieces.csv``, evaluated at DEM samples.

    Parameters
    ----------
    pieces : mapping of str to ndarray
        The columns ``segment``, ``dsig0``, ``dsig1``, ``gamma0``,
        ``gamma1``, ``t0``, ``t1``, ``k``, ``ms`` (one entry per piece).
    """

    def __init__(self, pieces: Mapping[str, np.ndarray]):
        p = {k: np.asarray(pieces[k], dtype=float) for k in
             ("segment", "dsig0", "dsig1", "gamma0", "gamma1", "t0", "t1", "k", "ms")}
        if p["t0"].size == 0:
            raise PwlInputError("pieces.csv", "the run has no piece", "run pwl run first")
        self.p = p
        seg = p["segment"].astype(int)
        self.segments = np.unique(seg)
        self.first = np.array([np.flatnonzero(seg == s)[0] for s in self.segments])
        self.last = np.array([np.flatnonzero(seg == s)[-1] for s in self.segments])
        self.t_start, self.t_end = p["t0"][self.first], p["t1"][self.last]
        self.direction = np.sign(p["dsig1"][self.last] - p["dsig0"][self.first])

    @property
    def t_range(self) -> tuple[float, float]:
        """First and last cycle time of the path."""
        return float(self.t_start[0]), float(self.t_end[-1])

    def segment_of(self, t: np.ndarray) -> np.ndarray:
        """Index into :attr:`segments` of each time (the last segment for times past its end), shape (n,)."""
        return np.minimum(np.searchsorted(self.t_end, np.asarray(t, dtype=float), side="left"),
                          self.segments.size - 1)

    def _segment_points(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Load-ordered (load, gamma, piece) of segment ``k``'s piece ends."""
        idx = np.arange(self.first[k], self.last[k] + 1)
        p = self.p
        x = np.column_stack([p["dsig0"][idx], p["dsig1"][idx]]).ravel()
        y = np.column_stack([p["gamma0"][idx], p["gamma1"][idx]]).ravel()
        piece = np.repeat(idx, 2)
        if self.direction[k] < 0:
            x, y, piece = x[::-1], y[::-1], piece[::-1]
        return x, y, piece

    def gamma_at(self, t: np.ndarray, dsig: np.ndarray) -> np.ndarray:
        """The exact ``gamma`` at samples ``(t, dsig)``, shape (n,).

        The segment comes from ``t``, the point on it from ``dsig``
        (clipped to the segment's range).
        """
        t, dsig = np.asarray(t, dtype=float), np.asarray(dsig, dtype=float)
        seg = self.segment_of(t)
        out = np.empty(t.size)
        for k in np.unique(seg):
            x, y, _ = self._segment_points(int(k))
            m = seg == k
            out[m] = np.interp(dsig[m], x, y)
        return out

    def ms_at(self, t: np.ndarray, dsig: np.ndarray) -> np.ndarray:
        """The exact ``Ms`` (of the piece at the sample's load on its segment), shape (n,)."""
        t, dsig = np.asarray(t, dtype=float), np.asarray(dsig, dtype=float)
        seg = self.segment_of(t)
        out = np.empty(t.size)
        for k in np.unique(seg):
            x, _, piece = self._segment_points(int(k))
            m = seg == k
            pos = np.clip(np.searchsorted(x, dsig[m], side="right") - 1, 0, x.size - 1)
            out[m] = self.p["ms"][piece[pos]]
        return out

    def extrema(self) -> list[dict[str, Any]]:
        """The turning points between segments: ``t``, ``dsig``, ``gamma`` and the next segment's index."""
        out = []
        for k in range(self.segments.size - 1):
            a, b = self.last[k], self.first[k + 1]
            out.append({"t": float(self.t_end[k]), "dsig": float(self.p["dsig1"][a]),
                        "gamma": float(self.p["gamma0"][b]), "next": k + 1})
        return out


def loop_area(dsig: np.ndarray, gamma: np.ndarray) -> float:
    """``∮ dsig dgamma`` of a sampled path closed back to its start (trapezoid sum), F/L.

    Parameters
    ----------
    dsig, gamma : ndarray, shape (n,)

    Returns
    -------
    float
        Positive for a loop run clockwise in the ``(gamma, dsig)`` plane
        (loading above unloading), as ``cycles.csv``'s ``loop_area``.
    """
    d = np.append(np.asarray(dsig, dtype=float), dsig[0])
    g = np.append(np.asarray(gamma, dtype=float), gamma[0])
    return float(np.sum(0.5 * (d[1:] + d[:-1]) * np.diff(g)))


def fit_error(t: np.ndarray, e: np.ndarray, dsig: np.ndarray) -> dict[str, float]:
    """Split an error series into offset, in-phase and lag parts (least squares).

    Parameters
    ----------
    t, e, dsig : ndarray, shape (n,)
        Cycle time, error, load.

    Returns
    -------
    dict
        ``offset``, ``in_phase`` (coefficient of ``dsig / max|dsig|``),
        ``lag`` (of ``(d dsig/dt) / (2 pi max|dsig|)``), ``delay_cycles``
        (``-lag / pi``: the delay of a response whose error is the lag part
        alone), ``rest_rms`` (rms of what the three leave).
    """
    scale = float(np.abs(dsig).max()) or 1.0
    s = dsig / scale
    c = np.gradient(dsig, t) / (2 * math.pi * scale) if t.size > 2 else np.zeros_like(t)
    basis = np.column_stack([np.ones_like(t), s, c])
    coef, *_ = np.linalg.lstsq(basis, e, rcond=None)
    rest = e - basis @ coef
    return {"offset": float(coef[0]), "in_phase": float(coef[1]), "lag": float(coef[2]),
            "delay_cycles": float(-coef[2] / math.pi), "rest_rms": float(np.sqrt(np.mean(rest ** 2)))}


def _dem_at_load(dem: DemSeries, mask: np.ndarray, load: float, values: np.ndarray) -> float:
    """A DEM quantity interpolated at ``load`` over the samples ``mask`` (one protocol segment)."""
    d, v = dem.dsig[mask], values[mask]
    if d.size < 2 or not (min(d.min(), d.max()) <= load <= max(d.min(), d.max())):
        return float("nan")
    order = np.argsort(d, kind="stable")
    return float(np.interp(load, d[order], v[order]))


def _ratio(a: float, b: float) -> float:
    """``a / b``, nan where ``b`` is 0 or either is nan (a DEM that did not move)."""
    return float(a) / float(b) if b != 0 and math.isfinite(a) and math.isfinite(b) else float("nan")


def _piece_ms(path: ExactPath, k: int, load: float) -> float:
    """``Ms`` of the piece of segment ``k`` at ``load``."""
    xs, _, pieces = path._segment_points(k)
    return float(path.p["ms"][pieces[np.clip(np.searchsorted(xs, load, side="right") - 1, 0, xs.size - 1)]])


def _nearest(dem: DemSeries, mask: np.ndarray, load: float, values: np.ndarray) -> float:
    """The DEM value of the sample in ``mask`` whose load is nearest ``load`` (nan if none)."""
    cand = np.flatnonzero(mask)
    return float(values[cand[np.argmin(np.abs(dem.dsig[cand] - load))]]) if cand.size else float("nan")


def compare(path: ExactPath, dem: DemSeries, cycle_areas: Mapping[int, float] | None = None,
            window: float = COMPARE_WINDOW) -> dict[str, Any]:
    """Measure the DEM's departure from the exact path (see the module docstring).

    Parameters
    ----------
    path : ExactPath
    dem : DemSeries
    cycle_areas : mapping of int to float, optional
        The exact loop area of cycle k (``cycles.csv``'s ``loop_area``).
    window : float
        Fraction of the peak-to-peak load of the secant after each extremum.

    Returns
    -------
    dict
        ``samples`` (compared / outside the run's times), ``range`` (the
        exact peak-to-peak gamma), ``error`` (``max_abs``, ``rms`` and the
        :func:`fit_error` parts, all in units of the range), ``reversals``
        (one dict per extremum) and ``cycles`` (one dict per full cycle);
        ``series`` holds the compared samples' arrays for the figure.

    Raises
    ------
    PwlInputError
        If fewer than four DEM samples fall within the run's times.
    """
    h = float(np.median(np.diff(dem.t))) if dem.t.size > 1 else 0.0
    slack = COMPARE_TIME_SLACK * h
    t_lo, t_hi = path.t_range
    inside = (dem.t >= t_lo - slack) & (dem.t <= t_hi + slack)
    if inside.sum() < 4:
        raise PwlInputError(dem.source or "DEM", f"{int(inside.sum())} samples within the run's times "
                            f"[{t_lo:g}, {t_hi:g}] cycles",
                            "give the DEM time in load cycles (--period) for the same protocol")
    d = DemSeries(t=dem.t[inside], dsig=dem.dsig[inside], gamma=dem.gamma[inside],
                  ms=None if dem.ms is None else dem.ms[inside], source=dem.source)
    g_exact = path.gamma_at(d.t, d.dsig)
    ms_exact = path.ms_at(d.t, d.dsig)
    p = path.p
    live = (p["t1"] >= d.t[0]) & (p["t0"] <= d.t[-1])
    gam = np.concatenate([p["gamma0"][live], p["gamma1"][live]])
    rng = float(gam.max() - gam.min())
    if not rng > 0:
        raise PwlInputError("pieces.csv", "the exact gamma does not vary over the DEM's times",
                            "compare a run with a non-zero amplitude")
    e = (d.gamma - g_exact) / rng
    err = {"max_abs": float(np.abs(e).max()), "rms": float(np.sqrt(np.mean(e ** 2)))}
    err.update(fit_error(d.t, e, d.dsig))
    load_range = float(max(p["dsig0"].max(), p["dsig1"].max()) - min(p["dsig0"].min(), p["dsig1"].min()))
    w = window * load_range
    seg = path.segment_of(d.t)
    reversals = []
    for ext in path.extrema():
        k = int(ext["next"])
        if not (d.t[0] <= ext["t"] <= d.t[-1]):
            continue
        target = ext["dsig"] - path.direction[k - 1] * w
        xs, ys, _ = path._segment_points(k)
        g_w = float(np.interp(target, xs, ys))
        on = seg == k
        g_dem_ext = float(np.interp(ext["t"], d.t, d.gamma))
        g_dem_w = _dem_at_load(d, on | (np.abs(d.t - ext["t"]) <= slack), target, d.gamma)
        row = {"t": ext["t"], "dsig": ext["dsig"], "k_exact_first": float(p["k"][path.first[k]]),
               "k_exact": _ratio(target - ext["dsig"], g_w - ext["gamma"]),
               "k_dem": _ratio(target - ext["dsig"], g_dem_w - g_dem_ext),
               "ms_exact_before": _piece_ms(path, k - 1, target), "ms_exact_after": _piece_ms(path, k, target)}
        if d.ms is not None:
            row["ms_dem_before"] = _nearest(d, seg == k - 1, target, d.ms)
            row["ms_dem_after"] = _nearest(d, on, target, d.ms)
        row["k_rel_diff"] = _ratio(row["k_dem"], row["k_exact"]) - 1.0
        reversals.append(row)
    cycles = []
    for c in range(int(math.floor(d.t[0] + slack)), int(math.floor(d.t[-1] + slack))):
        m = (d.t >= c - slack) & (d.t <= c + 1 + slack)
        if m.sum() < 4 or d.t[m][0] > c + slack or d.t[m][-1] < c + 1 - slack:
            continue
        a_dem, a_grid = loop_area(d.dsig[m], d.gamma[m]), loop_area(d.dsig[m], g_exact[m])
        row = {"cycle": c, "area_dem": a_dem, "area_exact_at_samples": a_grid,
               "area_rel_diff": _ratio(a_dem, a_grid) - 1.0}
        if cycle_areas and c in cycle_areas:
            row["area_exact"] = float(cycle_areas[c])
        cycles.append(row)
    return {"samples": {"compared": int(inside.sum()), "outside": int((~inside).sum())}, "range": rng,
            "window": window, "error": err, "reversals": reversals, "cycles": cycles,
            "series": {"t": d.t, "dsig": d.dsig, "gamma_dem": d.gamma, "gamma_exact": g_exact, "error": e,
                       "ms_dem": d.ms, "ms_exact": ms_exact}}


def figure_compare(path: ExactPath, result: Mapping[str, Any], stem: str | os.PathLike, pressure: float,
                   title: str = "") -> list[Path]:
    """The overlay: loop, ``Ms(t)`` and the error ``e(t)``; writes ``stem.png`` and ``stem.svg``.

    Parameters
    ----------
    path : ExactPath
    result : mapping
        What :func:`compare` returned.
    stem : str or path-like
        Output path without suffix.
    pressure : float
        ``P0``, the unit of the stress axis.
    title : str

    Returns
    -------
    list of Path
        The two files written.
    """
    s, p = result["series"], path.p
    fig = Figure(figsize=(15, 4.4))  # (no pyplot: the caller's backend stays as it is)
    ax = fig.subplots(1, 3)
    live = (p["t1"] >= s["t"][0]) & (p["t0"] <= s["t"][-1])
    gx = np.column_stack([p["gamma0"][live], p["gamma1"][live]]).ravel()
    dx = np.column_stack([p["dsig0"][live], p["dsig1"][live]]).ravel() / pressure
    ax[0].plot(gx, dx, "-", color="k", lw=1.2, label="pwl (exact)")
    ax[0].plot(s["gamma_dem"], s["dsig"] / pressure, ".", ms=2.5, color="tab:orange", label="DEM")
    ax[0].set(xlabel="γ = ΔLx/Lx0 − ΔLy/Ly0", ylabel="Δσ / P0", title="loop")
    ax[0].legend()
    tx = np.column_stack([p["t0"][live], p["t1"][live]]).ravel()
    ax[1].plot(tx, np.repeat(p["ms"][live], 2), "-", color="k", lw=1.0, label="pwl (exact)")
    if s["ms_dem"] is not None:
        ax[1].plot(s["t"], s["ms_dem"], ".", ms=2.5, color="tab:orange", label="DEM")
    ax[1].set(xlabel="t (cycles)", ylabel="Ms", title="sliding fraction")
    ax[1].legend()
    err = result["error"]
    fit = (err["offset"] + err["in_phase"] * s["dsig"] / (np.abs(s["dsig"]).max() or 1.0)
           + err["lag"] * np.gradient(s["dsig"], s["t"]) / (2 * math.pi * (np.abs(s["dsig"]).max() or 1.0)))
    ax[2].plot(s["t"], 100 * s["error"], ".", ms=2.5, color="tab:orange", label="DEM − exact")
    ax[2].plot(s["t"], 100 * fit, "-", color="tab:blue", lw=1.0,
               label=f"fit: in phase {100 * err['in_phase']:+.2f} %, lag {100 * err['lag']:+.2f} %")
    ax[2].axhline(0, color="k", lw=0.6)
    ax[2].set(xlabel="t (cycles)", ylabel="γ error (% of peak-to-peak)", title="error")
    ax[2].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = [stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".svg")]
    fig.savefig(out[0], dpi=130)
    fig.savefig(out[1])
    return out


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items() if k != "series"}
    if isinstance(x, list):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def compare_run(rundir: str | os.PathLike, dem_csv: str | os.PathLike, outdir: str | os.PathLike | None = None,
                columns: Mapping[str, str] | None = None, period: float = 1.0, dsig_scale: float = 1.0,
                gamma_sign: float = 1.0) -> tuple[dict[str, Any], list[Path]]:
    """Compare a DEM CSV with a run directory; write ``compare.json`` and the figure.

    Parameters
    ----------
    rundir : str or path-like
        Written by ``pwl run``.
    dem_csv : str or path-like
        The DEM time series (:func:`read_dem_csv`).
    outdir : str or path-like, optional
        Where to write (default ``RUNDIR/compare``).
    columns, period, dsig_scale, gamma_sign
        As :func:`read_dem_csv`.

    Returns
    -------
    result : dict
        What :func:`compare` returned (without the series) plus ``rundir``,
        ``dem`` and ``pressure``.
    paths : list of Path
        ``compare.json``, ``compare.png``, ``compare.svg``.
    """
    run = open_run(Path(rundir), require=("pieces.csv",))
    if run.control != "stress":
        raise PwlInputError(str(run.path), f"a {run.control}-controlled run: the DEM script loads by stress",
                            "compare a stress-controlled run (pwl run without --control strain)")
    pieces = run.log("pieces").columns()
    path = ExactPath(pieces)
    dem = read_dem_csv(dem_csv, columns, period, dsig_scale, gamma_sign)
    areas = None
    if run.has("cycles.csv"):
        cyc = run.log("cycles").columns()
        if "cycle" in cyc and "loop_area" in cyc:
            areas = {int(c): float(a) for c, a in zip(cyc["cycle"], cyc["loop_area"])}
    result = compare(path, dem, areas)
    pressure = float(run.packing.pressure)
    out = Path(outdir) if outdir is not None else run.path / "compare"
    out.mkdir(parents=True, exist_ok=True)
    figs = figure_compare(path, result, out / "compare", pressure,
                          title=f"{Path(dem_csv).name} against {run.path.name}")
    doc = {"rundir": str(run.path), "dem": str(dem_csv), "pressure": pressure, **_jsonable(result)}
    (out / "compare.json").write_text(json.dumps(doc, indent=1) + "\n")
    return doc, [out / "compare.json", *figs]
