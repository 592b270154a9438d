"""Shared pieces of the proofs: the paper's definitions, the symbolic system, the recorder.

Everything here is exact: sympy symbols and Rationals, never floats.

Contents
--------
* **Definitions** taken from the paper (equation numbers are the paper's),
  as small functions so that a proof (or a test) can substitute an altered
  copy: :func:`eq5_rates`, :func:`eq7_vs`, :func:`eq8_rates`,
  :func:`stick_block`, :func:`slip_block`, :func:`open_block` (Eq. 15).
* **Reduction** of the two algebraic relations the proofs need:
  ``s**2 = 1`` for a slip sign ``s = sgn Dt`` and ``n_x**2 + n_y**2 = 1`` for
  a symbolic unit normal (:func:`reduce_relations`, :func:`is_zero`).
* **The symbolic system** (:class:`System`, :func:`two_disk_system`,
  :func:`free_pair_system`): the contact matrix ``c``, ``K``, ``S`` and
  ``H = c K S c^T`` built with exactly the conventions of ``pwl/system/matrices.py``
  (docs/theory.md): dofs ``(x, y, r*theta)`` per disk, then the right
  wall (x) and the top wall (y); contact ``a`` owns columns ``2a`` (normal)
  and ``2a+1`` (tangential); ``n`` points from j to i, ``t = (n_y, -n_x)``;
  the tangential column has ``+1`` on both disks' ``r*theta`` rows; a moving
  wall's dof gets ``-n`` (its axis component) in the normal column only.
* **The recorder** (:class:`Proof`) that prints a derivation step by step
  and collects ``(label, ok, text)`` verdicts without ever raising.
"""
from __future__ import annotations

import traceback
from dataclasses import dataclass, field

import sympy as sp

__all__ = [
    "eq5_rates", "eq7_vs", "eq8_rates", "stick_block", "slip_block", "open_block",
    "reduce_relations", "is_zero", "sign_relation", "Proof",
    "LEFT", "RIGHT", "BOTTOM", "TOP", "WALL_NORMAL", "Contact", "System",
    "two_disk_system", "free_pair_system",
]

# ---------------------------------------------------------------------------
# The paper's definitions (Eqs. 5, 7, 8, 15)
# ---------------------------------------------------------------------------


def eq5_rates(vn, vt):
    """Eq. 5 (sticking contact): ``(dDn/dt, dDt/dt) = (Vn, Vt)``."""
    return sp.Matrix([vn, vt])


def eq7_vs(mu, kn, kt, vn, vt, s):
    """Eq. 7: ``Vs = mu Kn/Kt Vn + Vt sgnDt`` with ``s = sgnDt``."""
    return mu * kn / kt * vn + vt * s


def eq8_rates(mu, kn, kt, vn, vt, s):
    """Eq. 8 (sliding contact): ``dDn/dt = Vn``, ``dDt/dt = -mu Kn/Kt Vn sgnDt``."""
    return sp.Matrix([vn, -mu * kn / kt * vn * s])


def stick_block(mu, kn, kt, s):
    """Eq. 15, non-sliding contact: the 2x2 identity."""
    return sp.eye(2)


def slip_block(mu, kn, kt, s):
    """Eq. 15, sliding contact: ``[[1, 0], [-mu Kn/Kt sgnDt, 0]]``."""
    return sp.Matrix([[1, 0], [-mu * kn / kt * s, 0]])


def open_block(mu, kn, kt, s):
    """Eq. 15, open contact: the 2x2 zero matrix."""
    return sp.zeros(2, 2)


BLOCKS = {"stick": stick_block, "slip": slip_block, "open": open_block}

# ---------------------------------------------------------------------------
# Algebraic relations: s**2 = 1, n_x**2 + n_y**2 = 1
# ---------------------------------------------------------------------------


def sign_relation(s):
    """The relation ``s**2 - 1`` (``s = sgn Dt`` is +1 or -1) as ``(symbol, polynomial)``."""
    return (s, s**2 - 1)


def _rem(p, rel, sym):
    p = sp.expand(p)
    if not p.has(sym):
        return p
    return sp.expand(sp.rem(p, rel, sym))


def reduce_relations(expr, relations=()):
    """Reduce a rational expression modulo monic quadratic relations.

    ``relations`` is a sequence of ``(symbol, polynomial)`` pairs, each
    polynomial monic and quadratic in its symbol (``s**2 - 1``,
    ``n_y**2 + n_x**2 - 1``).  Numerator and denominator are replaced by their
    remainders; a denominator still linear in the symbol is rationalised with
    its conjugate.  The result is the unique representative that is at most
    linear in each related symbol, so it is 0 exactly when ``expr`` vanishes on
    the variety the relations define.
    """
    expr = sp.sympify(expr)
    # fast path: most identities already expand to 0, or to 0 modulo the
    # relations when the related symbols appear only polynomially
    fast = sp.expand(expr)
    for sym, rel in relations:
        if fast == 0:
            break
        if fast.is_polynomial(sym):
            fast = _rem(fast, rel, sym)
    if fast == 0:
        return fast
    expr = sp.cancel(sp.together(expr))
    if not relations:
        return expr
    num, den = sp.fraction(expr)
    for sym, rel in relations:
        num, den = _rem(num, rel, sym), _rem(den, rel, sym)
        if den.has(sym):
            d1 = sp.expand(den).coeff(sym, 1)
            d0 = sp.expand(den - d1 * sym)
            conj = d0 - d1 * sym
            num, den = _rem(num * conj, rel, sym), _rem(den * conj, rel, sym)
    return sp.cancel(num / den)


def is_zero(expr, relations=()):
    """True when ``expr`` (scalar or matrix) is identically 0 given ``relations``.

    Reduces modulo the relations, then asks ``sympy.simplify(...) == 0`` of
    every entry (a matrix is compared with the zero matrix).
    """
    if isinstance(expr, sp.MatrixBase):
        red = expr.applyfunc(lambda e: _simplified(reduce_relations(e, relations)))
        return red == sp.zeros(*expr.shape)
    return _simplified(reduce_relations(expr, relations)) == 0


def _simplified(e):
    """``simplify(e)``, except for a non-zero *rational* function of its symbols.

    After ``cancel`` a rational function is in canonical form, so a non-zero
    result is non-zero; simplify is only needed (and only slow) beyond that.
    """
    if e != 0 and e.is_rational_function():
        return e
    return sp.simplify(e)


# ---------------------------------------------------------------------------
# Recorder
# ---------------------------------------------------------------------------


class Proof:
    """Collect verdicts and, when ``verbose``, print the derivation as it goes.

    No method raises: a section that throws is recorded as a failed verdict
    with the exception text (see :meth:`run`).
    """

    def __init__(self, title: str, verbose: bool = False):
        self.title = title
        self.verbose = verbose
        self.results: list[tuple[str, bool, str]] = []
        if verbose:
            print("=" * 78)
            print(title)
            print("=" * 78)

    def say(self, *lines):
        if self.verbose:
            for line in lines:
                print(line)

    def show(self, name, expr):
        if self.verbose:
            if isinstance(expr, sp.MatrixBase) and expr.rows * expr.cols > 4:
                print(f"{name} =")
                print(sp.pretty(expr, use_unicode=False, wrap_line=False))
            else:
                print(f"{name} = {sp.sstr(expr)}")

    def holds(self, label, ok, text):
        ok = bool(ok)
        self.results.append((label, ok, text))
        self.say(f"  [{'ok' if ok else 'FAIL'}] {label}: {text}")
        return ok

    def zero(self, label, expr, text, relations=()):
        """Record whether ``expr`` is identically 0 (scalar) or the zero matrix."""
        try:
            ok = is_zero(expr, relations)
        except Exception as exc:  # pragma: no cover - defensive
            return self.holds(label, False, f"{text} [error: {exc!r}]")
        return self.holds(label, ok, text)

    def equal(self, label, lhs, rhs, text, relations=()):
        """Record whether ``simplify(lhs - rhs) == 0`` (after the relations)."""
        return self.zero(label, lhs - rhs, text, relations)

    def exit_code(self) -> int:
        """0 when every verdict holds, 1 otherwise (the ``main()`` of each proof module)."""
        return 0 if all(ok for _, ok, _ in self.results) else 1

    def run(self, section, label, *args, **kwargs):
        """Run ``section(self, *args, **kwargs)``; record an exception as a failure."""
        try:
            section(self, *args, **kwargs)
        except Exception as exc:
            self.holds(label, False, f"section raised {exc!r}")
            if self.verbose:
                traceback.print_exc()


# ---------------------------------------------------------------------------
# The symbolic system, in pwl/system/matrices.py conventions
# ---------------------------------------------------------------------------

# Wall codes as in pwl.system.contacts.Wall (negative ints in the j slot).
LEFT, RIGHT, BOTTOM, TOP = -1, -2, -3, -4
#: unit normal from the wall (j) to the disk (i) for an axis-aligned box
WALL_NORMAL = {LEFT: (1, 0), RIGHT: (-1, 0), BOTTOM: (0, 1), TOP: (0, -1)}
#: axis of the moving walls' dof (left and bottom are fixed supports)
WALL_AXIS = {RIGHT: 0, TOP: 1}


@dataclass
class Contact:
    """One contact: disk ``i``, body ``j`` (disk index > i or a wall code)."""

    i: int
    j: int
    n: tuple
    kn: sp.Expr
    kt: sp.Expr
    mu: sp.Expr
    name: str = ""

    @property
    def t(self):
        """``t = n x z = (n_y, -n_x)``."""
        return (self.n[1], -self.n[0])

    @property
    def is_wall(self):
        return self.j < 0


@dataclass
class System:
    """A symbolic packing: disks, their radii/centres, and contacts.

    ``relations`` lists the algebraic relations (unit normals) that
    :func:`reduce_relations` must use on this system's expressions.
    """

    n_disks: int
    radii: list
    centres: list
    contacts: list
    relations: list = field(default_factory=list)

    # -- dofs ---------------------------------------------------------------
    @property
    def n_dof(self):
        return 3 * self.n_disks + 2

    @property
    def right(self):
        return 3 * self.n_disks

    @property
    def top(self):
        return 3 * self.n_disks + 1

    def wall_dof(self, code):
        return {RIGHT: self.right, TOP: self.top}.get(code)

    @property
    def m(self):
        return len(self.contacts)

    # -- matrices -------------------------------------------------------------
    def c(self):
        """Contact matrix of Eq. 11 (shape ``(n_dof, 2M)``), pwl/system/matrices.py conventions."""
        c = sp.zeros(self.n_dof, 2 * self.m)
        for a, ct in enumerate(self.contacts):
            n, t = ct.n, ct.t
            di = 3 * ct.i
            for k in (0, 1):
                c[di + k, 2 * a] += n[k]
                c[di + k, 2 * a + 1] += t[k]
            c[di + 2, 2 * a + 1] += 1
            if ct.is_wall:
                dof = self.wall_dof(ct.j)
                if dof is not None:
                    c[dof, 2 * a] += -n[WALL_AXIS[ct.j]]
            else:
                dj = 3 * ct.j
                for k in (0, 1):
                    c[dj + k, 2 * a] += -n[k]
                    c[dj + k, 2 * a + 1] += -t[k]
                c[dj + 2, 2 * a + 1] += 1
        return c

    def K(self):
        """``diag(Kn_0, Kt_0, Kn_1, Kt_1, ...)`` (Eq. 12)."""
        d = []
        for ct in self.contacts:
            d += [ct.kn, ct.kt]
        return sp.diag(*d)

    def S(self, statuses, blocks=None):
        """Block-diagonal S of Eq. 15.

        ``statuses`` is one ``(kind, s)`` per contact, kind in
        ``'stick' | 'slip' | 'open'`` and ``s`` the slip sign (symbol or +-1).
        ``blocks`` may replace the block functions (perturbation tests).
        """
        blocks = {**BLOCKS, **(blocks or {})}
        mats = [blocks[kind](ct.mu, ct.kn, ct.kt, s)
                for ct, (kind, s) in zip(self.contacts, statuses)]
        return sp.diag(*mats)

    def H(self, statuses, c=None, blocks=None):
        """``H = c K S c^T`` (Eq. 17)."""
        c = self.c() if c is None else c
        return c * self.K() * self.S(statuses, blocks) * c.T

    def columns(self, a, c=None):
        """``(c_n, c_t)`` of contact ``a``: columns ``2a`` and ``2a+1`` of c."""
        c = self.c() if c is None else c
        return c[:, 2 * a], c[:, 2 * a + 1]

    # -- symbolic velocities / positions -----------------------------------
    def velocity_symbols(self):
        """Generalised velocity ``v``: ``(vx_k, vy_k, u_k = r_k omega_k)`` per disk, ``v_R``, ``v_T``."""
        syms = []
        for k in range(self.n_disks):
            syms += list(sp.symbols(f"vx_{k} vy_{k} u_{k}", real=True))
        syms += list(sp.symbols("v_R v_T", real=True))
        return sp.Matrix(syms)

    def body_velocity(self, v, code):
        """Translation velocity (2-vector) of body ``code`` (disk index or wall code)."""
        if code >= 0:
            return sp.Matrix([v[3 * code], v[3 * code + 1]])
        if code == RIGHT:
            return sp.Matrix([v[self.right], 0])
        if code == TOP:
            return sp.Matrix([0, v[self.top]])
        return sp.Matrix([0, 0])

    def relations_with(self, *signs):
        """This system's relations plus ``s**2 = 1`` for each sign symbol given."""
        return list(self.relations) + [sign_relation(s) for s in signs if isinstance(s, sp.Symbol)]


def _unit_normal_symbols():
    nx, ny = sp.symbols("n_x n_y", real=True)
    return nx, ny, [(ny, ny**2 + nx**2 - 1)]


def two_disk_system(exact_numbers=False):
    """Two disks between the walls.

    Disk 0 touches the left wall, the bottom wall and disk 1; disk 1 touches
    the right wall and the top wall.  Contacts, in order:
    ``(0, left), (0, bottom), (0, 1), (1, right), (1, top)``.

    The disk-disk normal (from disk 1 to disk 0) is the symbolic unit vector
    ``(n_x, n_y)`` with ``n_x**2 + n_y**2 = 1``; radii ``r_0, r_1``, centre
    of disk 0 ``(X_0, Y_0)`` and centre of disk 1 at
    ``x_0 - (r_0 + r_1) n`` (touching in the reference configuration).  Each
    contact ``a`` has its own ``Kn_a, Kt_a, mu_a``.

    With ``exact_numbers=True`` everything is a Rational instead: ``n = (-3/5,
    -4/5)`` (a Pythagorean unit vector), ``r = (1, 1/2)``, disk 0 at
    ``(1, 1)`` in a box with the left/bottom walls at 0, Kn = 1, Kt = 1/2 and
    mu = 1/2 on disk-disk contacts, mu = 1/3 and Kt = 2/5 on disk-wall ones
    (so the wall contacts differ).  Then ``Lx0 = 12/5``, ``Ly0 = 27/10``.
    """
    if exact_numbers:
        nx, ny, rel = sp.Rational(-3, 5), sp.Rational(-4, 5), []
        r0, r1 = sp.Integer(1), sp.Rational(1, 2)
        x0 = sp.Matrix([1, 1])
    else:
        nx, ny, rel = _unit_normal_symbols()
        r0, r1 = sp.symbols("r_0 r_1", positive=True)
        x0 = sp.Matrix(sp.symbols("X_0 Y_0", real=True))
    n01 = (nx, ny)
    x1 = x0 - (r0 + r1) * sp.Matrix(n01)
    spec = [(0, LEFT, WALL_NORMAL[LEFT], "0-left"), (0, BOTTOM, WALL_NORMAL[BOTTOM], "0-bottom"),
            (0, 1, n01, "0-1"), (1, RIGHT, WALL_NORMAL[RIGHT], "1-right"),
            (1, TOP, WALL_NORMAL[TOP], "1-top")]
    contacts = []
    for a, (i, j, n, name) in enumerate(spec):
        if exact_numbers:
            wall = j < 0
            kn, kt, mu = (sp.Integer(1), sp.Rational(2, 5), sp.Rational(1, 3)) if wall else \
                         (sp.Integer(1), sp.Rational(1, 2), sp.Rational(1, 2))
        else:
            kn, kt, mu = sp.symbols(f"Kn_{a} Kt_{a} mu_{a}", positive=True)
        contacts.append(Contact(i, j, tuple(sp.sympify(x) for x in n), kn, kt, mu, name))
    return System(2, [r0, r1], [x0, x1], contacts, rel)


def two_disk_box(system):
    """``(Lx0, Ly0)`` of the exact-number two-disk system (walls at x=0, y=0)."""
    x1, r1 = system.centres[1], system.radii[1]
    return x1[0] + r1, x1[1] + r1


def free_pair_system():
    """Two free disks and their single contact ``(0, 1)`` only (no wall contacts)."""
    full = two_disk_system()
    pair = [ct for ct in full.contacts if not ct.is_wall]
    return System(2, full.radii, full.centres, pair, full.relations)
