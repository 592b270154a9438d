"""Symbolic derivations of the paper's equations (sympy, exact arithmetic).

Each module derives its results from the definitions before it, prints the
derivation when run (``python -m proofs.<name>``) and exposes ``check()``,
a list of ``(equation label, ok, short text)`` that never raises.
``python -m proofs`` runs them all, prints one verdict per equation and exits
non-zero if any fails.  ``tests/test_proofs.py`` collects them under pytest.

Modules
-------
eq05_08  Eqs. 3-8: Eq. 8 keeps Fs = 0; Eq. 5 gives dFs/dt = -Kt Vs.
eq15     Eq. 15 blocks reproduce Eqs. 5 and 8; Eq. 29; K(S'-S) has rank one.
eq17     Eqs. 6, 9, 11, 13 and Eq. 17 on a symbolic two-disk packing, tied to
         pwl.system.matrices.
eq18_27  Power balance, slip dissipation Kt|Dt|Vs, Eq. 27 and the exact factor
         V*^T K S V* = -Lx0 (dLy/dgamma) k (= Lx0 Ly0/2 k at constant volume).
eq28_30  Eq. 30 from Eq. 28, the rank-one update H' = H - q p^T,
         Sherman-Morrison, and the exact stiffness change (numeric API for
         tying solver logs: eq30_numeric, exact_dk_numeric, ...).
fig3     Figure 3: the Vs = 0 line and the softening/hardening wedges, with a
         Monte-Carlo check.
"""

MODULES = ["eq05_08", "eq15", "eq17", "eq18_27", "eq28_30", "fig3"]

__all__ = ["MODULES"]
