"""Factor choices for the all-stick stiffness: factorise, solve and rank-2 update times.

Usage::

    python -m benchmarks.factors PACKING.json [PACKING.json ...] [--repeat 5] [-o factors.json]

For each packing the all-stick stiffness ``H_e`` of its closed contacts
(stress control, :meth:`pwl.system.model.Model.elastic_stiffness`) is
factorised by every factor that imports here, and for each the table gives

* ``factor ms``: one factorisation (best of ``--repeat``, ordering included);
* ``solve ms``: one solve with one right-hand side, ``gdot`` (forward and back
  substitution, the floor of an event; best of ``--repeat`` means of 20);
* ``solve2 ms``: one solve with the two columns of a contact (``cn_a``, ``ct_a``);
* ``fill``: the nonzeros of the factor (L for a Cholesky or LDL^T, L + U for an LU);
* ``rel err``: ``||x - x_ref|| / ||x_ref||`` against SuperLU's solve of ``gdot``;
* the update path, per backend of :class:`pwl.linalg.factor.LowRankLU`: a
  contact opened as the solver does it (``solve_and_update``, a Woodbury
  update: two base solves and the capacitance; the mean of eight, up to
  rank 16), a solve at rank 16, and the refactor that folds the corrections
  in (the matrix assembled and factorised); for CHOLMOD its native rank-2
  downdate and update (``update_inplace``) beside them.

It also reports whether ``H_e`` is symmetric and positive definite (the
smallest eigenvalue of ``H_e`` by ``eigsh`` in shift-invert mode relative to the
largest).  Not a test; not installed.
"""
from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from pwl.io.packing_json import load_packing
from pwl.linalg.factor import LowRankLU
from pwl.system.model import build_model


def _best(fn: Callable[[], object], repeat: int, inner: int = 1) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def _superlu(opts: dict) -> Callable[[sp.csc_matrix], tuple[Callable, int]]:
    def make(A: sp.csc_matrix) -> tuple[Callable, int]:
        lu = spla.splu(A, **opts)
        return lu.solve, lu.L.nnz + lu.U.nnz - A.shape[0]
    return make


def _cholmod(mode: str, ordering: str = "amd") -> Callable[[sp.csc_matrix], tuple[Callable, int]]:
    def make(A: sp.csc_matrix) -> tuple[Callable, int]:
        from sksparse.cholmod import cholesky
        f = cholesky(A, mode=mode, ordering_method=ordering)
        L = f.L() if mode != "simplicial" else f.L()
        return f.solve_A, L.nnz
    return make


def _cholespy(A: sp.csc_matrix) -> tuple[Callable, int]:
    from cholespy import CholeskySolverD, MatrixType
    c = sp.csc_matrix(A)
    s = CholeskySolverD(A.shape[0], c.indptr.astype(np.int32), c.indices.astype(np.int32), c.data, MatrixType.CSC)

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(b)
        x = np.empty_like(b)
        s.solve(b, x)
        return x
    return solve, -1


def _qdldl(A: sp.csc_matrix) -> tuple[Callable, int]:
    import qdldl
    s = qdldl.Solver(sp.triu(A, format="csc"), upper=True)
    L, _, _ = s.factors()

    def solve(b: np.ndarray) -> np.ndarray:
        if b.ndim == 1:
            return s.solve(b)
        return np.column_stack([s.solve(np.ascontiguousarray(b[:, k])) for k in range(b.shape[1])])
    return solve, L.nnz


def _pardiso(mtype: int) -> Callable[[sp.csc_matrix], tuple[Callable, int]]:
    def make(A: sp.csc_matrix) -> tuple[Callable, int]:
        import pypardiso
        s = pypardiso.PyPardisoSolver(mtype=mtype)
        M = sp.triu(A, format="csr") if mtype == 2 else sp.csr_matrix(A)
        s.factorize(M)

        def solve(b: np.ndarray) -> np.ndarray:
            return s.solve(M, b)
        return solve, int(s.get_iparm(18)) if hasattr(s, "get_iparm") else -1
    return make


FACTORS: dict[str, Callable[[sp.csc_matrix], tuple[Callable, int]]] = {
    "SuperLU MMD_AT_PLUS_A symmetric (pwl)": _superlu({"permc_spec": "MMD_AT_PLUS_A", "diag_pivot_thresh": 0.1,
                                                        "options": {"SymmetricMode": True}}),
    "SuperLU MMD_AT_PLUS_A": _superlu({"permc_spec": "MMD_AT_PLUS_A"}),
    "SuperLU COLAMD (scipy default)": _superlu({"permc_spec": "COLAMD"}),
    "SuperLU MMD_ATA": _superlu({"permc_spec": "MMD_ATA"}),
    "CHOLMOD supernodal AMD": _cholmod("supernodal"),
    "CHOLMOD simplicial AMD": _cholmod("simplicial"),
    "CHOLMOD auto, best ordering": _cholmod("auto", "best"),
    "cholespy (CHOLMOD in the wheel)": _cholespy,
    "qdldl LDL^T AMD": _qdldl,
    "PARDISO SPD (mtype 2)": _pardiso(2),
    "PARDISO nonsymmetric (mtype 11)": _pardiso(11),
}


def spd_check(A: sp.csc_matrix) -> dict:
    """Symmetry and the extreme eigenvalues of ``A``."""
    asym = abs(A - A.T).max() / abs(A).max()
    lmax = float(spla.eigsh(A, k=1, which="LA", return_eigenvectors=False)[0])
    lmin = float(spla.eigsh(A, k=1, sigma=0.0, which="LM", return_eigenvectors=False)[0])
    return {"asymmetry": float(asym), "lambda_min": lmin, "lambda_max": lmax, "lambda_ratio": lmin / lmax}


def measure(path: Path, repeat: int) -> dict:
    packing = load_packing(path)
    model = build_model(packing)
    closed = packing.dn < 0
    A = model.elastic_stiffness(closed).tocsc()
    A.sort_indices()
    n = A.shape[0]
    b = model.gdot
    a = int(np.flatnonzero(closed)[len(np.flatnonzero(closed)) // 2])
    U = np.column_stack([model.cn[:, [a]].toarray().ravel(), model.ct[:, [a]].toarray().ravel()])
    ref = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1, options={"SymmetricMode": True}).solve(b)
    row: dict = {"packing": str(path), "n_disks": len(packing.radii), "n_dof": n, "nnz": int(A.nnz),
                 **spd_check(A), "factors": {}}
    for name, make in FACTORS.items():
        try:
            make(A)
        except Exception as exc:  # noqa: BLE001 - a factor that does not install or fails is reported
            row["factors"][name] = {"error": f"{type(exc).__name__}: {exc}"[:200]}
            continue
        t_fac = _best(lambda: make(A), repeat)
        solve, fill = make(A)
        t_solve = _best(lambda: solve(b), repeat, 20)
        t_solve2 = _best(lambda: solve(U), repeat, 20)
        x = solve(b)
        err = float(np.linalg.norm(x - ref) / np.linalg.norm(ref))
        row["factors"][name] = {"factor_ms": 1e3 * t_fac, "solve_ms": 1e3 * t_solve, "solve2_ms": 1e3 * t_solve2,
                                "fill": fill, "rel_err": err}
    # the update path: LowRankLU's Woodbury updates on top of each backend's base factor: eight contacts
    # opened (solve_and_update, rank 16), a solve at that rank, and the refactor that folds them in
    picks = np.flatnonzero(closed)[:: max(1, int(closed.sum()) // 8)][:8]
    cols = []
    for c in picks:
        Uc = np.column_stack([model.cn[:, [c]].toarray().ravel(), model.ct[:, [c]].toarray().ravel()])
        cols.append((Uc, -Uc * np.array([model.kn[c], model.kt[c]])))
    for backend in ("superlu", "qdldl", "cholmod"):
        try:
            LowRankLU(A, backend=backend)
        except Exception as exc:  # noqa: BLE001
            row.setdefault("lowrank", {})[backend] = {"error": f"{type(exc).__name__}: {exc}"[:120]}
            continue
        t_up, t_solve, t_ref = np.inf, np.inf, np.inf
        for _ in range(repeat):
            f = LowRankLU(A, backend=backend)
            t0 = time.perf_counter()
            for Uc, Wc in cols:
                f.solve_and_update(Uc, Wc)
            t_up = min(t_up, (time.perf_counter() - t0) / len(cols))
            t_solve = min(t_solve, _best(lambda: f.solve(b), 1, 20))
            t0 = time.perf_counter()
            f.refactor()
            t_ref = min(t_ref, time.perf_counter() - t0)
        row.setdefault("lowrank", {})[backend] = {"update_ms": 1e3 * t_up, "solve_rank16_ms": 1e3 * t_solve,
                                                  "refactor_ms": 1e3 * t_ref, "kind": f.backend}
    try:
        from sksparse.cholmod import cholesky
        F = cholesky(A, mode="supernodal")
        C = sp.csc_matrix(U * np.sqrt([model.kn[a], model.kt[a]]))

        def native() -> None:
            F.update_inplace(C, subtract=True)
            F.update_inplace(C, subtract=False)
        row["cholmod_native_update_ms"] = 1e3 * _best(native, repeat, 10) / 2
    except ImportError:
        pass
    return row


def print_row(row: dict) -> None:
    print(f"\n{row['packing']}: N = {row['n_disks']}, n_dof = {row['n_dof']}, nnz(H_e) = {row['nnz']}, "
          f"asymmetry {row['asymmetry']:.1e}, lambda_min/lambda_max = {row['lambda_ratio']:.2e}")
    print(f"{'factor':40s} {'factor ms':>10s} {'solve ms':>9s} {'solve2 ms':>9s} {'fill':>9s} {'rel err':>8s}")
    for name, r in row["factors"].items():
        if "error" in r:
            print(f"{name:40s} {r['error']}")
            continue
        print(f"{name:40s} {r['factor_ms']:10.3f} {r['solve_ms']:9.4f} {r['solve2_ms']:9.4f} {r['fill']:9d} "
              f"{r['rel_err']:8.1e}")
    for k, v in row.get("lowrank", {}).items():
        print(f"LowRankLU({k}): " + (v["error"] if "error" in v else
              f"a contact opened (solve_and_update) {v['update_ms']:.4f} ms, a solve at rank 16 "
              f"{v['solve_rank16_ms']:.4f} ms, the refactor at rank 16 {v['refactor_ms']:.3f} ms"))
    if "cholmod_native_update_ms" in row:
        print(f"CHOLMOD native rank-2 update: {row['cholmod_native_update_ms']:.4f} ms")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.factors", description=__doc__.splitlines()[0])
    ap.add_argument("packings", nargs="+", type=Path)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("-o", "--output", type=Path)
    args = ap.parse_args(argv)
    rows = []
    for p in args.packings:
        rows.append(measure(p, args.repeat))
        print_row(rows[-1])
        if args.output:
            args.output.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
