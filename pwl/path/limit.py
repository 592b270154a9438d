"""Limit cycles, exactly: from which cycle a run's response repeats itself, and how.

Contract
--------
A cycle's *event sequence* is the list of its events.csv rows, in the order
they are logged, each reduced to ``(contact, kind, status, first row of its
event)`` (:func:`event_key`); its *loads* are those rows' ``load``.
:class:`pwl.path.cycles.CycleTracker` compares each cycle's sequence with
the previous cycle's (``same_events``, ``dload`` of cycles.csv) and the
state at the cycle's start with the previous start (``du_trans``,
``du_rot``, ``ddt``, ``dwall``, ``dstatus``) and the increment between those
two starts with the increment before it (``dinc``).  Everything here reads
those cycles.csv rows only, so a run, its report and a sweep classify alike.

Row ``k`` (``k >= 1``) *repeats* cycle ``k - 1`` (:func:`row_label`) when

* ``elastic``: no event in cycle ``k`` and no slip dissipation (exactly zero:
  no contact slides in any of its pieces); or
* ``periodic``: the same event sequence as cycle ``k - 1``
  (``same_events``), the loads of its events within :data:`LIMIT_LOAD` of
  the load amplitude (``dload``), the same statuses at the two starts
  (``dstatus == 0``), and the start states equal within :data:`LIMIT_STATE`
  of the mean radius (zero drift) or advanced by the same increment as the
  cycle before, within :data:`LIMIT_STATE` (``dinc``: a constant drift).

The verdict (:func:`classify`, :class:`LimitWatch`) is that of the longest
run of repeating rows that reaches the last row, once it has
``hold`` rows (:data:`HOLD` by default); it holds *from* that run's first
cycle:

* ``ratcheting``: its last start advanced by more than :data:`LIMIT_STATE`
  of the mean radius (a wall, a disk's translation or rotation, or a
  spring): the increment per cycle is reported, with the disks whose
  rotation advances (``rot_disks``);
* ``elastic shakedown``: no drift, and no dissipation in its last cycle (no
  event at all, or contacts that open and close while none slides: the slip
  dissipation and released energy are exactly zero, sums with no terms);
* ``alternating plasticity``: no drift, and dissipation in every cycle;
* ``not settled``: no such run of ``hold`` rows (yet);
* ``failed``: the run ended at a failure (``summary.json`` ``failure``).

A near-periodic sequence, whose states come within :data:`LIMIT_STATE` of
each other while its events differ from cycle to cycle (a contact whose
force is near zero opens at one turning point and not at the next), is not
a limit: ``same_events`` is required, not only close states.
"""
from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pwl.tolerances import LIMIT_LOAD, LIMIT_STATE

__all__ = ["VERDICTS", "HOLD", "event_key", "signature", "compare_loads", "row_label", "Verdict", "LimitWatch",
           "classify", "cycles_to_strain", "near_periodic", "ratchet_text"]

#: The verdicts, in the order a sweep's legend lists them.
VERDICTS = ("elastic shakedown", "alternating plasticity", "ratcheting", "not settled", "failed")

#: Repeating rows a verdict needs (``pwl run --until settled`` stops once it has them): more than the
#: longest run of rows with ``same_events`` on the near-periodic plateau of docs/cycles.md (three).
HOLD = 5

#: One event row, reduced to what a repeat must share: ``(contact, kind, status, first row of its event)``.
EventKey = tuple[int, str, str, bool]


def event_key(row: dict[str, Any], first: bool) -> EventKey:
    """The part of an events.csv row that a repeated cycle must share.

    Parameters
    ----------
    row : dict
        An event row (``contact``, ``kind``, ``status``).
    first : bool
        Whether it is the first row of its event (the rows of one event are
        logged together; two events are not one event with two rows).

    Returns
    -------
    tuple
        ``(contact, kind, status, first)``.
    """
    contact = row.get("contact", "")
    return int(contact) if contact != "" else -1, str(row["kind"]), str(row.get("status", "")), bool(first)


def signature(keys: Iterable[Sequence[Any]]) -> str:
    """A short digest of an event sequence: 16 hex digits of the SHA-256 of its keys.

    Parameters
    ----------
    keys : iterable of tuple
        The sequence's :func:`event_key` values, in order.

    Returns
    -------
    str
    """
    text = ";".join(f"{int(c)}:{k}:{s}:{int(bool(f))}" for c, k, s, f in keys)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def compare_loads(keys: Sequence[Sequence[Any]], loads: Sequence[float], prev_keys: Sequence[Sequence[Any]],
                  prev_loads: Sequence[float], amplitude: float) -> tuple[bool, float | None]:
    """Whether two event sequences are the same, and how far apart their loads are.

    Parameters
    ----------
    keys, loads : sequence, length n
        A cycle's :func:`event_key` values and its events' loads.
    prev_keys, prev_loads : sequence, length m
        The previous cycle's.
    amplitude : float
        The protocol's load amplitude (largest ``|load|`` of its turning points).

    Returns
    -------
    same : bool
        The same keys in the same order (``n == m``).
    dload : float or None
        ``max |load_i - prev_load_i| / amplitude`` over the events (0 for none),
        None when the sequences differ.
    """
    same = len(keys) == len(prev_keys) and all(tuple(a) == tuple(b) for a, b in zip(keys, prev_keys))
    if not same:
        return False, None
    d = max((abs(float(a) - float(b)) for a, b in zip(loads, prev_loads)), default=0.0)
    return True, d / amplitude


def _num(row: dict[str, Any], col: str) -> float | None:
    """A cycles.csv value as a float (rows as written, or read back as text); None when empty."""
    v = row.get(col)
    if v is None or v == "":
        return None
    return float(v)


def _state(row: dict[str, Any]) -> float | None:
    """The distance of a row's start to the previous start: the largest of its state columns; None on cycle 0."""
    vals = [_num(row, c) for c in ("du_trans", "du_rot", "ddt", "dwall")]
    if any(v is None for v in vals):
        return None
    return max(float(v) for v in vals if v is not None)


def row_label(row: dict[str, Any]) -> str:
    """How a cycles.csv row repeats the cycle before it (module docstring).

    Parameters
    ----------
    row : dict
        A cycles.csv row (values as written or as text).

    Returns
    -------
    str
        ``"elastic"``, ``"periodic"``, or ``""`` (it does not repeat it, or row 0).
    """
    if int(float(row["cycle"])) == 0:
        return ""
    dissipated = _num(row, "dissipated")
    if int(float(row["n_events"])) == 0 and dissipated is not None and not dissipated > 0.0:
        return "elastic"
    state, dstatus, dload, dinc = _state(row), _num(row, "dstatus"), _num(row, "dload"), _num(row, "dinc")
    if state is None or dstatus is None or dload is None or _num(row, "same_events") != 1.0:
        return ""
    if dstatus != 0 or not dload <= LIMIT_LOAD:
        return ""
    if state <= LIMIT_STATE or (dinc is not None and dinc <= LIMIT_STATE):
        return "periodic"
    return ""


@dataclass(frozen=True)
class Verdict:
    """How a run ends, cycle by cycle.

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    since : int or None
        The first cycle of the limit (every later cycle repeats the one before
        it); None when not settled.  For ``failed``, the cycle the run failed in.
    held : int
        Repeating cycles up to the last complete one (the run of rows that
        gives the verdict, or the run so far when it has fewer than ``hold``).
    cycles : int
        Complete cycles classified.
    hold : int
        Repeating cycles the verdict needs.
    dissipated : float or None
        Slip dissipation plus released energy of the last complete cycle (F·L).
    dload, dstate, dinc : float or None
        The largest ``dload`` (of the amplitude), start-state distance and
        increment change (of the mean radius) over the repeating cycles.
    increment : dict
        For ``ratcheting``, the increment per cycle of the last cycle:
        ``dgamma``, ``dlx``, ``dly`` (L), ``du_trans``, ``du_rot``, ``ddt``, ``dwall`` (mean radii)
        and ``rot_disks`` (the disks whose rotation advances, largest first).
    failure : str
        The failure, for ``failed``.
    gamma : float or None
        The strain at the end of the last complete cycle.
    events_from : int or None
        The first cycle of the run of cycles, up to the last one, whose event
        sequence and start statuses repeat those of the cycle before
        (``same_events``, ``dstatus == 0``), tolerances aside: at or before
        ``since`` when settled (the loads and states of a limit converge into
        their tolerances over a few cycles after its events first repeat).
    """

    verdict: str
    since: int | None
    held: int
    cycles: int
    hold: int = HOLD
    dissipated: float | None = None
    dload: float | None = None
    dstate: float | None = None
    dinc: float | None = None
    increment: dict[str, Any] = field(default_factory=dict)
    failure: str = ""
    gamma: float | None = None
    events_from: int | None = None

    @property
    def settled(self) -> bool:
        """Whether the verdict is a limit (shakedown, alternating plasticity or ratcheting)."""
        return self.verdict in VERDICTS[:3]

    def evidence(self) -> str:
        """One line: the verdict, from which cycle, the tolerances met and the increment."""
        if self.verdict == "failed":
            return f"failed in cycle {self.since}: {self.failure}"
        if not self.settled:
            events = "" if self.events_from is None else (f"; the event sequence repeats from cycle "
                                                          f"{self.events_from}")
            return (f"not settled within {self.cycles} cycles (the last {self.held} repeat the one before within "
                    f"the tolerances, {self.hold} needed{events})")
        text = (f"{self.verdict} from cycle {self.since} (events repeat from cycle {self.events_from}; "
                f"{self.held} cycles repeat the one before: "
                f"event loads within {_g(self.dload)} of the amplitude (limit {LIMIT_LOAD:g}), ")
        if self.verdict == "ratcheting":
            text += f"increments equal within {_g(self.dinc)} of a radius (limit {LIMIT_STATE:g})"
        else:
            text += f"start states within {_g(self.dstate)} of a radius (limit {LIMIT_STATE:g})"
        text += f"; dissipation {_g(self.dissipated)} per cycle)"
        if self.verdict == "ratcheting":
            text += "; " + ratchet_text(self.increment)
        return text


def _g(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


def ratchet_text(inc: dict[str, Any]) -> str:
    """The increment per cycle of a ratchet, in words (the parts above :data:`LIMIT_STATE`)."""
    if (inc.get("dwall") or 0.0) > LIMIT_STATE:
        parts = [f"dgamma {inc.get('dgamma', 0.0):.3g}"]
    else:
        parts = [f"no strain (the walls move by {inc.get('dwall') or 0.0:.3g} of a radius)"]
    if (inc.get("du_rot") or 0.0) > LIMIT_STATE:
        disks = inc.get("rot_disks") or ""
        parts.append(f"rotation of disk{'s' if ';' in disks else ''} {disks.replace(';', ', ')} by up to "
                     f"{inc['du_rot']:.3g} of a radius")
    if (inc.get("du_trans") or 0.0) > LIMIT_STATE:
        parts.append(f"translation by up to {inc['du_trans']:.3g} of a radius")
    return "increment per cycle: " + ", ".join(parts) + " (holds while the increment stays constant)"


class LimitWatch:
    """The verdict of a run, updated one cycles.csv row at a time.

    Parameters
    ----------
    hold : int
        Repeating rows a verdict needs (:data:`HOLD`).
    """

    def __init__(self, hold: int = HOLD) -> None:
        self.hold = int(hold)
        self.cycles = 0
        self.start: int | None = None  # first row of the current run of repeating rows
        self.elastic = True  # every row of that run is elastic
        self.dload = self.dstate = self.dinc = 0.0
        self.last: dict[str, Any] | None = None
        self.events_from: int | None = None  # first row of the current run of rows with repeated events

    def feed(self, row: dict[str, Any]) -> Verdict:
        """Take the next row (cycle ``cycles``) and return the verdict so far."""
        label = row_label(row)
        if label == "elastic" or (_num(row, "same_events") == 1.0 and _num(row, "dstatus") == 0.0):
            if self.events_from is None:
                self.events_from = int(float(row["cycle"]))
        else:
            self.events_from = None
        if not label:
            self.start = None
        else:
            if self.start is None:
                self.start, self.elastic = int(float(row["cycle"])), True
                self.dload = self.dstate = self.dinc = 0.0
            self.elastic &= label == "elastic"
            self.dload = max(self.dload, _num(row, "dload") or 0.0)
            self.dstate = max(self.dstate, _state(row) or 0.0)
            self.dinc = max(self.dinc, _num(row, "dinc") or 0.0)
        self.cycles += 1
        self.last = row
        return self.verdict()

    def verdict(self, failure: str = "") -> Verdict:
        """The verdict after the rows fed so far; ``failure`` (non-empty) makes it ``failed``."""
        gamma = None if self.last is None else float(self.last["gamma1"])
        if failure:
            return Verdict("failed", self.cycles, 0, self.cycles, self.hold, failure=failure, gamma=gamma)
        held = 0 if self.start is None else self.cycles - self.start
        if self.start is None or held < self.hold or self.last is None:
            return Verdict("not settled", None, held, self.cycles, self.hold, gamma=gamma,
                           events_from=self.events_from)
        r = self.last
        dissipated = float(r["dissipated"]) + float(r["released"])
        last_state = _state(r) or 0.0
        if last_state <= LIMIT_STATE and (self.elastic or not dissipated > 0.0):
            name, inc = "elastic shakedown", {}
        elif last_state > LIMIT_STATE:
            name = "ratcheting"
            inc = {"dgamma": float(r["dgamma"]), "dlx": float(r["dlx1"]) - float(r["dlx0"]),
                   "dly": float(r["dly1"]) - float(r["dly0"]), "du_trans": _num(r, "du_trans"),
                   "du_rot": _num(r, "du_rot"), "ddt": _num(r, "ddt"), "dwall": _num(r, "dwall"),
                   "rot_disks": str(r.get("rot_disks", ""))}
        else:
            name, inc = "alternating plasticity", {}
        return Verdict(name, self.start, held, self.cycles, self.hold, dissipated=dissipated, dload=self.dload,
                       dstate=self.dstate, dinc=self.dinc, increment=inc, gamma=gamma,
                       events_from=min(self.start, self.events_from if self.events_from is not None else self.start))


def classify(rows: Iterable[dict[str, Any]], hold: int = HOLD, failure: str = "") -> Verdict:
    """The verdict of a run from its cycles.csv rows (module docstring).

    Parameters
    ----------
    rows : iterable of dict
        cycles.csv rows, cycle 0 first (values as written or as text).
    hold : int
        Repeating rows a verdict needs.
    failure : str
        The run's failure (``summary.json``); non-empty gives ``failed``.

    Returns
    -------
    Verdict
    """
    watch = LimitWatch(hold)
    for r in rows:
        watch.feed(r)
    return watch.verdict(failure)


def near_periodic(rows: Iterable[dict[str, Any]]) -> list[int]:
    """The cycles whose start state is within :data:`LIMIT_STATE` of the previous start but that do not repeat
    the cycle before (:func:`row_label` is empty): a near-periodic plateau, which is no limit.

    Parameters
    ----------
    rows : iterable of dict
        cycles.csv rows.

    Returns
    -------
    list of int
        Their cycle numbers, in order.
    """
    out = []
    for r in rows:
        state = _state(r)
        if state is not None and state <= LIMIT_STATE and not row_label(r):
            out.append(int(float(r["cycle"])))
    return out


def cycles_to_strain(verdict: Verdict, gamma: float, target: float) -> int | None:
    """Cycles a ratchet needs to take the strain from ``gamma`` to ``target``, at its increment per cycle.

    An extrapolation: it holds while the increment stays what it is at the
    last cycle.

    Parameters
    ----------
    verdict : Verdict
    gamma : float
        The strain now (the last cycle's end).
    target : float
        The strain to reach.

    Returns
    -------
    int or None
        ``ceil((target - gamma) / dgamma)`` (0 when already there); None when the run
        is not ratcheting or its strain does not advance toward ``target``.
    """
    if verdict.verdict != "ratcheting":
        return None
    dg = float(verdict.increment.get("dgamma", 0.0))
    gap = target - gamma
    if gap == 0.0:
        return 0
    if not (verdict.increment.get("dwall") or 0.0) > LIMIT_STATE or (gap > 0) != (dg > 0):
        return None  # the walls do not advance (a ratchet of rotations only), or away from the target
    return int(math.ceil(gap / dg))
