"""Eq. 15 (status blocks of S) reproduces Eqs. 5 and 8; Eq. 29 follows; K(S'-S) is rank one.

Definitions used: the blocks of Eq. 15 (``_builder.stick_block``,
``slip_block``, ``open_block``), the rates of Eq. 5 and Eq. 8
(``_builder.eq5_rates``, ``eq8_rates``), ``K = diag(Kn, Kt)`` per contact.

Derived:

1. ``S_stick (Vn, Vt) = Eq. 5``; ``S_slip (Vn, Vt) = Eq. 8`` for symbolic
   ``s = sgnDt`` and for ``s = +1``, ``s = -1``; ``S_open (Vn, Vt) = 0``.
   So Eq. 14, ``dD/dt = S V``, is Eqs. 5 and 8 at once.
2. Eq. 29: ``S' - S`` for a stick-to-slip change, computed from the Eq. 15
   blocks, is ``[[0, 0], [-mu Kn/Kt sgnDt, -1]]`` as printed.
3. ``K (S' - S) = [[0, 0], [-mu Kn sgnDt, -Kt]]`` has rank one (it is an
   outer product ``-e_t (mu Kn sgnDt, Kt)``), so every stick-to-slip change
   is a rank-one change of ``H`` (used in :mod:`proofs.eq28_30`).

Run ``python -m proofs.eq15``.
"""
from __future__ import annotations

import sympy as sp

from ._builder import Proof, eq5_rates, eq8_rates, open_block, sign_relation, slip_block, stick_block

TITLE = "Eq. 15: status blocks reproduce Eqs. 5 and 8; Eq. 29; K(S'-S) has rank one"

mu, Kn, Kt = sp.symbols("mu K_n K_t", positive=True)
Vn, Vt = sp.symbols("V_n V_t", real=True)
s = sp.Symbol("s", real=True)
SIGN = [sign_relation(s)]

#: Eq. 29 as printed in the paper
EQ29_PRINTED = sp.Matrix([[0, 0], [-mu * Kn / Kt * s, -1]])


def _blocks_section(p, stick, slip, open_):
    V = sp.Matrix([Vn, Vt])
    p.say("", "Step 1. Each Eq. 15 block times V = (Vn, Vt) gives dD/dt (Eq. 14).")
    Ss, Sl, So = stick(mu, Kn, Kt, s), slip(mu, Kn, Kt, s), open_(mu, Kn, Kt, s)
    p.show("  S_stick", Ss)
    p.show("  S_slip", Sl)
    p.show("  S_open", So)
    p.show("  S_stick V", (Ss * V).T)
    p.equal("Eq15 stick block = Eq5", Ss * V, eq5_rates(Vn, Vt),
            "identity block reproduces dDn/dt = Vn, dDt/dt = Vt")
    p.show("  S_slip V", (Sl * V).T)
    p.equal("Eq15 slip block = Eq8 (s symbolic)", Sl * V, eq8_rates(mu, Kn, Kt, Vn, Vt, s),
            "sliding block reproduces dDn/dt = Vn, dDt/dt = -mu Kn/Kt Vn sgnDt", SIGN)
    for sv in (1, -1):
        p.equal(f"Eq15 slip block = Eq8 (s={sv:+d})", (Sl * V).subs(s, sv),
                eq8_rates(mu, Kn, Kt, Vn, Vt, sv), f"same with sgnDt = {sv:+d}")
    p.zero("Eq15 open block", So * V, "open contact: no springs, dD/dt = 0")


def _eq29_section(p, stick, slip):
    p.say("", "Step 2. Eq. 29 = S' - S for a contact going from sticking to sliding.")
    d = slip(mu, Kn, Kt, s) - stick(mu, Kn, Kt, s)
    p.show("  S' - S (from Eq. 15)", d)
    p.show("  Eq. 29 as printed", EQ29_PRINTED)
    p.equal("Eq29 from Eq15", d, EQ29_PRINTED, "S_slip - S_stick equals the printed Eq. 29")

    p.say("", "Step 3. K (S' - S) has rank one.")
    K = sp.diag(Kn, Kt)
    kd = sp.simplify(K * d)
    p.show("  K (S' - S)", kd)
    rank = kd.rank(simplify=True)
    p.show("  rank", rank)
    p.holds("Eq29 K(S'-S) rank one", rank == 1,
            f"rank of K(S'-S) is {rank} (a single non-zero row: the tangential one)")
    e_t = sp.Matrix([0, 1])
    row = sp.Matrix([[-mu * Kn * s, -Kt]])
    p.equal("Eq29 K(S'-S) = e_t row", kd, e_t * row,
            "K(S'-S) = e_t (-mu Kn sgnDt, -Kt): an outer product")
    ks = K * slip(mu, Kn, Kt, s)
    p.show("  K S_slip", ks)
    p.holds("Eq15 K S_slip rank one, not symmetric",
            ks.rank(simplify=True) == 1 and not is_symmetric(ks),
            "a sliding contact keeps one stiffness direction and K S is not symmetric")


def is_symmetric(m):
    return sp.simplify(m - m.T) == sp.zeros(*m.shape)


def derive(verbose=False, stick_block=stick_block, slip_block=slip_block,
           open_block=open_block):
    """Run the derivation; the block functions may be altered copies (tests)."""
    p = Proof(TITLE, verbose)
    p.run(_blocks_section, "Eq15 blocks section", stick_block, slip_block, open_block)
    p.run(_eq29_section, "Eq29 section", stick_block, slip_block)
    return p


def check(**overrides):
    """List of ``(label, ok, text)``; never raises.  Overrides: ``stick_block``,
    ``slip_block``, ``open_block`` (functions ``(mu, kn, kt, s) -> 2x2 Matrix``)."""
    return derive(False, **overrides).results


def main():
    return derive(True).exit_code()


if __name__ == "__main__":
    raise SystemExit(main())
