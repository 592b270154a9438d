"""Load protocols: the path of the load parameter dsig as a list of turning points.

Contract
--------
A :class:`Protocol` is a list of turning points ``points[0] -> points[1] ->
...`` of the load parameter (dsig under stress control).  The solver walks
the segments in order; each segment is monotone.  ``t_of(segment, dsig)``
recovers the cycle time ``t`` of the paper's Figure 2:

* ``kind == "sine"``: ``dsig = A sin(2 pi t)``, turning points
  ``0, A, -A, A, ..., -A, 0`` for ``cycles`` cycles; ``t`` from the inverse
  sine on each quarter/half period.
* ``kind == "points"``: a general list; ``t`` is the segment index plus the
  fraction of the segment travelled (so turning point k is at ``t = k``).

A protocol's points are absolute loads (dsig in the packing's units F/L, or
the axial strain under strain control), unless it is *relative*
(``relative=True``, as :func:`pwl.sine` and :func:`pwl.points` make it):
then they are in the command line's units, multiples of the packing's
pressure P0 under stress control and strains under strain control, and
:meth:`Protocol.absolute` turns them into loads once the packing is known.
A run resolves a relative protocol before it starts and records the
absolute one.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from pwl.errors import PwlInputError
from pwl.tolerances import QUARTER_TOL

__all__ = ["Protocol", "sine", "turning_points", "PACKING_LOAD"]

#: The load of a packing as prepared or read: ``dsig = 0`` (strain 0 under
#: strain control).  A run starts there, so a protocol's first point must be it.
PACKING_LOAD = 0.0


@dataclass(frozen=True)
class Protocol:
    """A monotone-segment load path.

    Parameters
    ----------
    points : tuple of float
        Turning points, ``points[0]`` is the start (:data:`PACKING_LOAD`:
        :func:`pwl.path.runner.run` refuses any other).
    kind : str
        ``"sine"`` or ``"points"``.
    amplitude : float
        A for ``"sine"`` (0 otherwise).
    relative : bool
        Whether ``points`` and ``amplitude`` are in multiples of P0 (under
        stress control; strains under strain control) rather than absolute
        loads (module docstring): :meth:`absolute` resolves them.
    """

    points: tuple
    kind: str = "points"
    amplitude: float = 0.0
    relative: bool = False

    def absolute(self, pressure: float, control: str = "stress") -> "Protocol":
        """This protocol in absolute loads.

        Parameters
        ----------
        pressure : float
            The packing's pressure P0 (F/L).
        control : {"stress", "strain"}
            Under ``"stress"`` a relative protocol's points are multiples of
            ``pressure``; under ``"strain"`` they are strains, taken as they are.

        Returns
        -------
        Protocol
            ``self`` if it is already absolute, else a copy with
            ``relative=False`` and its points (and amplitude) scaled.
        """
        if not self.relative:
            return self
        unit = float(pressure) if control == "stress" else 1.0
        return Protocol(points=tuple(float(x) * unit for x in self.points), kind=self.kind,
                        amplitude=float(self.amplitude) * unit)

    @property
    def n_segments(self) -> int:
        """The number of segments, ``len(points) - 1``."""
        return len(self.points) - 1

    def direction(self, segment: int) -> float:
        """The load's direction on a segment.

        Parameters
        ----------
        segment : int
            A segment, ``0 <= segment < n_segments``.

        Returns
        -------
        float
            +1 on a loading segment, -1 on an unloading one.
        """
        return 1.0 if self.points[segment + 1] > self.points[segment] else -1.0

    def t_of(self, segment: int, dsig: float) -> float:
        """The cycle time t of the paper's Figure 2 at a load on a segment.

        Parameters
        ----------
        segment : int
            A segment, ``0 <= segment < n_segments``.
        dsig : float
            A load on it (dsig under stress control).

        Returns
        -------
        float
            ``t`` (module docstring), the inverse of :meth:`load_of`.
        """
        a, b = self.points[segment], self.points[segment + 1]
        if self.kind != "sine":
            return segment + (dsig - a) / (b - a)
        phase = math.asin(min(max(dsig / self.amplitude, -1.0), 1.0)) / (2 * math.pi)  # (numpy's scalar calls cost 10x)
        if segment == 0:
            return float(phase)
        half = (segment - 1) // 2  # segment 1 is A -> -A, 2 is -A -> A, ...
        if segment % 2 == 1:
            return float(0.5 + half - phase)
        return float(1.0 + half + phase)

    def load_of(self, segment: int, t: float) -> float:
        """The load on ``segment`` at cycle time ``t``: the inverse of :meth:`t_of`.

        Parameters
        ----------
        segment : int
            A protocol segment (``points[segment] -> points[segment + 1]``).
        t : float
            A cycle time within the segment's range of :meth:`t_of`.

        Returns
        -------
        float
            The load parameter (dsig under stress control); a ``"sine"``
            protocol gives exactly ``0.0`` at every whole ``t`` (its
            reloading segments cross zero there).
        """
        a, b = self.points[segment], self.points[segment + 1]
        if self.kind != "sine":
            return float(a + (t - segment) * (b - a))
        if segment == 0:
            phase = t
        elif segment % 2 == 1:
            phase = 0.5 + (segment - 1) // 2 - t
        else:
            phase = t - 1.0 - (segment - 1) // 2
        return float(self.amplitude * math.sin(2 * math.pi * phase))

    def to_dict(self) -> dict:
        """The protocol as run.json stores it.

        Returns
        -------
        dict
            ``kind``, ``amplitude``, ``points`` and, only when it is True, ``relative``.
        """
        out = {"kind": self.kind, "amplitude": self.amplitude, "points": list(self.points)}
        if self.relative:
            out["relative"] = True
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Protocol":
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` makes it.

        Returns
        -------
        Protocol
        """
        return cls(points=tuple(float(x) for x in d["points"]), kind=d["kind"],
                   amplitude=float(d["amplitude"]), relative=bool(d.get("relative", False)))


def sine(amplitude: float, cycles: float, *, relative: bool = False) -> Protocol:
    """The paper's ``dsig = A sin(2 pi t)`` for ``t`` in ``[0, cycles]``.

    Parameters
    ----------
    amplitude : float
        ``A > 0``: an absolute load (F/L), or with ``relative`` a multiple
        of P0 (:func:`pwl.sine` is this with ``relative=True``).
    cycles : float
        A positive multiple of 0.25 (0.25 = the first loading quarter only).
    relative : bool, default False
        Make a relative protocol (module docstring).

    Returns
    -------
    Protocol
        Turning points 0, A, -A, A, ..., ending at 0 for whole cycles.

    Raises
    ------
    PwlInputError
        A non-positive amplitude, or ``cycles`` not a positive multiple of 0.25.
    """
    if not np.isfinite(amplitude) or amplitude <= 0:
        raise PwlInputError("amplitude", f"must be a positive number, got {float(amplitude)!r}",
                            "e.g. amplitude=0.2 for dsig_max = 0.2 P0" if relative
                            else "e.g. sine(0.2 * P0, cycles), dsig_max = 0.2 P0")
    quarters = cycles * 4
    if not np.isfinite(quarters) or quarters < 1 or abs(quarters - round(quarters)) > QUARTER_TOL:
        raise PwlInputError("cycles", f"must be a positive multiple of 0.25, got {float(cycles)!r}",
                            "e.g. 2, or 0.25 for the first loading only")
    q = int(round(quarters))
    pts = [0.0]
    for k in range(1, q + 1):  # quarter k ends at sin(pi k / 2)
        s = [0.0, 1.0, 0.0, -1.0][k % 4]
        if s != 0.0 or k == q:
            pts.append(s * amplitude)
    return Protocol(points=tuple(pts), kind="sine", amplitude=float(amplitude), relative=relative)


def turning_points(points: Iterable[float], *, relative: bool = False) -> Protocol:
    """A general protocol through the given loads.

    Parameters
    ----------
    points : iterable of float
        The turning points, at least two, consecutive ones distinct; a run
        needs the first to be 0 (:data:`PACKING_LOAD`).
    relative : bool, default False
        Points in multiples of P0 (strains under strain control) rather than
        absolute loads; :func:`pwl.points` is this with ``relative=True``.

    Returns
    -------
    Protocol
        ``kind == "points"``.

    Raises
    ------
    PwlInputError
        Fewer than two points, a non-finite point, or two equal consecutive points.
    """
    pts = tuple(float(x) for x in points)
    if len(pts) < 2:
        raise PwlInputError("points", "need at least two turning points", "e.g. 0,1e-4,-1e-4")
    for k, (a, b) in enumerate(zip(pts, pts[1:])):
        if not (np.isfinite(a) and np.isfinite(b)) or a == b:
            raise PwlInputError(f"points[{k + 1}]", "must be finite and differ from the previous point",
                                "list distinct consecutive loads")
    return Protocol(points=pts, kind="points", relative=relative)
