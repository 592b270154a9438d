"""Candidate events of a piece: exact roots of the linear functions of the contact law.

Contract
--------
Within a piece every quantity is linear in the travelled load ``tau``.
:func:`candidate_steps` returns, for every contact and every status change
it could make, the step ``tau >= 0`` at which the governing function reaches
zero (``inf`` where it never does):

========================= ===================================================
``slip_plus``             sticking frictional contact, ``Fs+ = mu Fn + Ft``
                          reaches 0 (``Ft -> -mu Fn``, so ``sgn Dt = +1``)
``slip_minus``            ``Fs- = mu Fn - Ft`` reaches 0 (``sgn Dt = -1``)
``open``                  closed contact, ``Fn`` reaches 0
``close``                 open contact, the gap ``Dn`` reaches 0
========================= ===================================================

A root counts only when the function is decreasing faster than
``Tolerances.rate`` times its scale: a contact made consistent at the last
event (rate zero up to round-off) cannot re-trigger at once.  For a root at
the state itself (a sticking contact whose friction margin, or a closed
contact whose normal force, is within ``Tolerances.critical`` of zero: a
contact the event's status problem decided) the scale is the one the status
problem judges a rate by, never smaller: its LCPs accept a margin rate ``w >=
-rate max(1, max|q|)``, ``q`` the margin rates of the critical contacts in
displacement units (``dFs / Kt``, ``dFn / Kn``; :mod:`pwl.linalg.lcp`,
:mod:`pwl.path.mixed`) with every critical contact sticking, which the
piece's rates after the decision do not give.  The scale here takes for
``max|q|`` the largest such rate over every closed contact of the piece, so
a contact the status problem kept sticking or closed is not triggered again
at the same load by a rate that is round-off of the piece's fastest one.
:func:`next_event` picks the smallest step, the protocol's turning point
included, and every candidate within ``Tolerances.event_tie * P0`` of it
(ties are one event).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pwl.path.rates import Rates
from pwl.system.contacts import OPEN, STICK
from pwl.system.model import Model
from pwl.tolerances import SCALE_FLOOR, Tolerances

__all__ = ["Forces", "forces", "CandidateSteps", "candidate_steps", "next_event", "Event", "KINDS"]

KINDS = ("slip_plus", "slip_minus", "open", "close")


@dataclass(frozen=True)
class Forces:
    """Contact forces and their rates, shape (M,) each (zero on open contacts)."""

    dn: np.ndarray
    fn: np.ndarray
    ft: np.ndarray
    dfn: np.ndarray
    dft: np.ndarray


def forces(model: Model, u: np.ndarray, dt: np.ndarray, status: np.ndarray, rates: Rates,
           dn: np.ndarray | None = None, like: Forces | None = None) -> Forces:
    """Forces (Eq. 3) of the state and their rates in the piece (``dn``: the
    state's ``dn0 + cn^T u`` when the caller has it; ``like``: the forces of
    another state with the same statuses in the same piece, whose rates
    ``dfn``, ``dft`` are then taken as they are)."""
    closed = status != OPEN
    dn = model.dn0 + model.cnT @ u if dn is None else dn
    fn = np.where(closed, -model.kn * dn, 0.0)
    ft = np.where(closed, -model.kt * dt, 0.0)
    if like is not None:
        return Forces(dn=dn, fn=fn, ft=ft, dfn=like.dfn, dft=like.dft)
    dfn = np.where(closed, -model.kn * rates.vn, 0.0)
    dft = np.where(closed, -model.kt * rates.ddt, 0.0)
    return Forces(dn=dn, fn=fn, ft=ft, dfn=dfn, dft=dft)


def _roots(value: np.ndarray, rate: np.ndarray, floor: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Steps at which ``value + tau * rate`` reaches 0, where ``allowed`` and
    ``rate < -floor`` (inf elsewhere); arrays of one shape, ``floor``
    broadcast against them."""
    out = np.full(value.shape, np.inf)
    hit = allowed & (rate < -floor)
    # a masked ufunc call: the same quotients as on the gathered entries, without the gathers
    np.divide(np.maximum(value, 0.0), -rate, out=out, where=hit)
    return out


class CandidateSteps(dict):
    """``kind -> (M,) steps`` (:data:`KINDS`), the rows of one array ``table``, shape (4, M)."""

    table: np.ndarray


def candidate_steps(model: Model, f: Forces, status: np.ndarray, rates: Rates,
                    tol: Tolerances) -> CandidateSteps:
    """Steps to each candidate status change, a dict ``kind -> (M,) array``
    (:class:`CandidateSteps`: the rows of one (4, M) array)."""
    stick = (status == STICK) & model.frictional
    closed = status != OPEN
    fs_plus, fs_minus = model.mu * f.fn + f.ft, model.mu * f.fn - f.ft
    d_plus, d_minus = model.mu * f.dfn + f.dft, model.mu * f.dfn - f.dft
    fscale = tol.rate * max(np.abs(f.dfn[closed]).mean() if closed.any() else 0.0, SCALE_FLOOR)
    gscale = tol.rate * max(np.abs(rates.vn).mean(), SCALE_FLOOR)
    ffloor, nfloor = _critical_floors(model, f, status, np.minimum(fs_plus, fs_minus), d_plus, d_minus, fscale, tol)
    # the four kinds as the rows of one array, in one pass
    # (np.array of a list: np.stack's Python-level checks cost more than the copy)
    steps = _roots(np.array([fs_plus, fs_minus, f.fn, f.dn]), np.array([d_plus, d_minus, f.dfn, rates.vn]),
                   np.array([ffloor, ffloor, nfloor, np.full_like(ffloor, gscale)]),
                   np.array([stick, stick, closed, ~closed]))
    out = CandidateSteps(zip(KINDS, steps))
    out.table = steps
    return out


def _critical_floors(model: Model, f: Forces, status: np.ndarray, margin: np.ndarray, d_plus: np.ndarray,
                     d_minus: np.ndarray, fscale: float, tol: Tolerances) -> tuple[np.ndarray, np.ndarray]:
    """Per contact, the rates below which a friction margin's and a normal force's decrease are a
    root, shape (M,) each.

    ``fscale`` away from zero; for a friction margin or a normal force within
    ``Tolerances.critical`` of zero, the status problem's acceptance (module docstring) in force
    units: ``rate * K * max(1, q_max)``, ``K`` the contact's ``Kt`` or ``Kn``, ``q_max`` the largest
    ``|d margin| / Kt`` and ``|dFn| / Kn`` over the closed contacts.
    """
    closed = status != OPEN
    fr = closed & model.frictional
    crit = tol.critical * model.force_scale
    zero_fs = fr & (margin <= crit)
    zero_fn = closed & (f.fn <= crit)
    ffloor, nfloor = np.full(margin.shape, fscale), np.full(margin.shape, fscale)
    if not (zero_fs.any() or zero_fn.any()):
        return ffloor, nfloor
    q_max = max(float((np.maximum(np.abs(d_plus[fr]), np.abs(d_minus[fr])) / model.kt[fr]).max(initial=0.0)),
                float((np.abs(f.dfn[closed]) / model.kn[closed]).max(initial=0.0)), 1.0)
    ffloor[zero_fs] = np.maximum(fscale, tol.rate * model.kt[zero_fs] * q_max)
    nfloor[zero_fn] = np.maximum(fscale, tol.rate * model.kn[zero_fn] * q_max)
    return ffloor, nfloor


@dataclass(frozen=True)
class Event:
    """The next event of a piece.

    Attributes
    ----------
    step : float
        Travelled load to the event (>= 0).
    turning : bool
        The protocol's turning point is (one of) the event(s).
    triggers : tuple of (int, str)
        Contacts and kinds whose root is the event (ties included).
    """

    step: float
    turning: bool
    triggers: tuple[tuple[int, str], ...]


def next_event(steps: dict[str, np.ndarray], remaining: float, tol: Tolerances, pressure: float) -> Event:
    """The smallest candidate step, with ties, capped by the turning point.

    The triggers are listed kind by kind (:data:`KINDS`), each kind's contacts
    in increasing order; a :class:`CandidateSteps` is searched as its one table.
    """
    tie = tol.event_tie * pressure
    table = getattr(steps, "table", None)
    low = float(table.min()) if table is not None and table.size else np.inf
    if table is not None and low == low:  # (a NaN step takes the kind-by-kind route below)
        best = min(remaining, low)
        row, contact = np.nonzero(table <= best + tie)  # (row-major: kind by kind, contacts ascending)
        return Event(step=best, turning=remaining <= best + tie,
                     triggers=tuple(zip(contact.tolist(), [KINDS[k] for k in row.tolist()])))
    best = min([remaining] + [float(v.min()) for v in steps.values() if v.size])
    triggers: list[tuple[int, str]] = []
    for kind in KINDS:
        for a in np.flatnonzero(steps[kind] <= best + tie):
            triggers.append((int(a), kind))
    return Event(step=best, turning=remaining <= best + tie, triggers=tuple(triggers))
