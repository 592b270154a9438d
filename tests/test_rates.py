"""Shortcuts of pwl.path.rates give the very numbers of the plain computation.

The rate solver forms only the rows of ``cn^T Z`` the LCP needs, screens the
slip-rate capacitance with a condition estimate before an SVD and keeps its last
carry; each is checked here against the computation it replaces, bit for bit
(the event logs of a run must not change).  The carry itself is checked on a
cluster of rattlers: it must keep every carried gap shut.
"""
import copy
from functools import partial

import numpy as np
import pytest
from scipy.linalg import lapack

from pwl.path.rates import RateSolver, _CsrRows, _regular_lu, _SolveBlock, carry
from pwl.system.contacts import Status, touching
from pwl.system.model import build_model
from pwl.tolerances import DEFAULT

from _packings import spread_sliders


@pytest.fixture(scope="module")
def model(packing50):
    return build_model(packing50)


@pytest.fixture(scope="module")
def solver(model):
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    return RateSolver(model, status), status


def test_row_products_equal_the_rows_of_the_full_product(model):
    rng = np.random.default_rng(0)
    for T in (model.cnT, model.ctT):
        rows_of = _CsrRows(T)
        for _ in range(10):
            rows = rng.choice(T.shape[0], size=int(rng.integers(1, 40)), replace=False)
            X = rng.standard_normal((T.shape[1], 7)) * 10.0 ** rng.integers(-8, 3)
            dofs = np.unique(rows_of.nonzero_cols(rows))
            assert np.array_equal(rows_of.product_t(rows, X.T), (T @ X)[rows].T)
            assert np.array_equal(rows_of.product_t(rows, X[dofs].T, dofs), (T @ X)[rows].T)
            assert np.array_equal(rows_of.product_t(rows, X[:, 0]), (T @ X[:, 0])[rows])
            assert np.array_equal(np.unique(T[rows].indices), dofs)


def lcp_full(rs, a, s, direction):
    """``lcp_data`` afresh from the full products ``cn^T Z``, ``ct^T Z`` (Z: n_dof x k)."""
    ve = direction * rs.v_elastic()
    q = -rs.p_dot(a, s, ve)
    if a.size == 0:
        return q, np.eye(0)
    cols = rs.zs(a)  # may grow the block: index it after
    Z = rs._z.block[:, cols]
    return q, np.eye(a.size) - rs.p_dot(a, s, Z) * (s * rs.model.kt[a])[None, :]


def lcp_rows(rs, a, s, direction):
    """``lcp_data`` afresh from the rows ``a`` only (the solves gathered at the dofs of ``a``)."""
    if a.size == 0:
        return np.zeros(0), np.eye(0)
    q, B = rs._lcp_block(a, s, a, s)
    return direction * q, np.eye(a.size) - B


def test_lcp_data_equals_the_stacked_full_products(model, solver):
    rs, _ = solver
    a = np.flatnonzero(model.frictional & (model.dn0 < 0))[:25]
    a = np.concatenate([a, a[:5]])
    s = np.where(np.arange(a.size) % 2 == 0, 1.0, -1.0)
    ve = -1.0 * rs.v_elastic()
    Z = np.column_stack([rs.z(int(b)) for b in a])
    ratio = model.mu[a] * model.kn[a] / model.kt[a]
    p_ve = (model.cnT @ ve)[a] * ratio + (model.ctT @ ve)[a] * s
    p_z = (model.cnT @ Z)[a] * ratio[:, None] + (model.ctT @ Z)[a] * s[:, None]
    for route in (rs.lcp_data, partial(lcp_rows, rs), partial(lcp_full, rs)):
        q, M = route(a, s, -1.0)
        assert np.array_equal(q, -p_ve)
        assert np.array_equal(M, np.eye(a.size) - p_z * (s * model.kt[a])[None, :])


def test_the_lcp_cache_gives_the_numbers_of_a_fresh_computation(model):
    """lcp_data keeps q and M of every variable asked for since H_e changed and
    computes only new rows and columns: a subset, a superset with new
    variables in any order and the other direction all equal a fresh
    solver's full-product and rows routes bit for bit, from the same solves
    z_b, and a change of H_e starts afresh.  (The fresh solver is given the
    cached solves: SuperLU's multi-column solves round by batch on some BLAS
    kernels, OpenBLAS Haswell on an AMD EPYC among them, so solving four
    columns alone need not give the bits of solving them among thirty.)"""
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    rs = RateSolver(model, status)
    fr = np.flatnonzero(model.frictional & (model.dn0 < 0))
    a = np.concatenate([fr[:30], fr[:6]])
    s = np.where(np.arange(a.size) < 30, 1.0, -1.0)

    def fresh(aa, ss, direction, solves=None):
        other = RateSolver(model, status)
        if solves is not None:
            other._z = copy.deepcopy(solves)
        return lcp_full(other, aa, ss, direction), lcp_rows(other, aa, ss, direction)

    def same(got, aa, ss, direction):
        for q, M in fresh(aa, ss, direction, rs._z):
            assert np.array_equal(got[0], q) and np.array_equal(got[1], M)

    same(rs.lcp_data(a, s, 1.0), a, s, 1.0)
    pick = np.array([29, 3, 31, 0, 17])  # out of order, both branches of one contact
    same(rs.lcp_data(a[pick], s[pick], 1.0), a[pick], s[pick], 1.0)
    same(rs.lcp_data(a[pick], s[pick], -1.0), a[pick], s[pick], -1.0)
    grown = np.concatenate([fr[40:45], a[pick], fr[31:33]])  # new variables before and after old ones
    sg = np.concatenate([-np.ones(5), s[pick], np.ones(2)])
    same(rs.lcp_data(grown, sg, -1.0), grown, sg, -1.0)
    assert len(rs._lcp.index) == 36 + 7
    change = ([int(fr[0])], [False])
    rs.set_closed(*change)
    assert len(rs._lcp.index) == 0  # H_e changed
    got = rs.lcp_data(grown, sg, 1.0)  # against this solver's own routes (its solves were carried)
    for q, M in (lcp_full(rs, grown, sg, 1.0), lcp_rows(rs, grown, sg, 1.0)):
        assert np.array_equal(got[0], q) and np.array_equal(got[1], M)
    before = fresh(grown, sg, 1.0)[0]
    assert np.abs(got[1] - before[1]).max() > 1e-6  # the change of H_e shows


def test_carried_solves_equal_fresh_solves_after_updates(model):
    """The cached solves v_e and z_a carried across rank updates of H_e (in
    place, some columns dropped on the way) against a solver factored
    afresh for the same closed set."""
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    rs = RateSolver(model, status)
    closed = np.flatnonzero(model.dn0 < 0)
    rng = np.random.default_rng(3)
    asked = closed[:40]
    rs.v_elastic()
    rs.zs(asked)
    for step in range(6):
        flip = rng.choice(closed, size=2, replace=False)
        rs.set_closed(flip, [False, True] if step % 2 else [False, False])
        if step == 2:
            rs.zs(asked[::2])  # only these are used before the next update: the rest is dropped
        elif step != 3:
            rs.zs(asked)
    now = np.where(rs._closed, Status.STICK, Status.OPEN).astype(np.int8)
    fresh = RateSolver(model, now)
    assert rs.lu.rank > 0
    scale = np.abs(fresh.v_elastic()).max()
    assert np.abs(rs.v_elastic() - fresh.v_elastic()).max() <= 1e-10 * scale
    for b in rs._z.col:
        zf = fresh.z(int(b))
        assert np.abs(rs.z(int(b)) - zf).max() <= 1e-10 * max(np.abs(zf).max(), 1e-300)


@pytest.mark.parametrize("order", ["column order", "shuffled"])
def test_the_solve_block_keeps_the_columns_it_is_asked_for(order):
    """_SolveBlock.keep compacts in place when the kept keys are in column
    order (else by a gathered copy): each kept contact's column is its own
    solve, the result a Fortran-contiguous view of the block, and columns
    solved after it land next to them."""
    rng = np.random.default_rng(5)
    n, contacts = 7, [11, 3, 8, 20, 5, 14]
    sol = {b: rng.standard_normal(n) for b in contacts + [9, 2]}
    zb = _SolveBlock(n)
    zb.columns(contacts[:2], lambda a: np.column_stack([sol[b] for b in a]))
    zb.columns(contacts, lambda a: np.column_stack([sol[b] for b in a]))  # grows the block
    keys = [3, 20, 5] if order == "column order" else [20, 3, 5]
    X = zb.keep(keys)
    assert X.flags.f_contiguous and np.shares_memory(X, zb.block)
    np.testing.assert_array_equal(X, np.column_stack([sol[b] for b in keys]))
    assert zb.col == {b: k for k, b in enumerate(keys)} and zb.used == set()
    at = zb.columns([9, 5, 2], lambda a: np.column_stack([sol[b] for b in a]))
    assert at == [3, 2, 4]
    for b, c in zb.col.items():
        np.testing.assert_array_equal(zb.block[:, c], sol[b])


@pytest.mark.parametrize("k", [30, 300])
def test_the_condition_screen_never_contradicts_the_condition_number(k):
    """Whatever the screen decides regular the SVD's condition number does
    too, from nearly dependent columns (1e-14) to well conditioned ones; its
    LU solves the system."""
    rng = np.random.default_rng(1)
    pivot = 1e-10
    decided = []
    for scale in (1e-14, 1e-11, 1e-9, 1e-6, 1e-3, 1.0):
        M = np.eye(k) + rng.standard_normal((k, k)) / k
        M[:, 0] = M[:, 1] + scale * rng.standard_normal(k)  # nearly dependent columns
        lu = _regular_lu(M, pivot)
        decided.append(lu is not None)
        if lu is not None:
            assert np.linalg.cond(M) * pivot < 1.0
            b = rng.standard_normal(k)
            x = lapack.dgetrs(lu[0], lu[1], b)[0]
            assert np.abs(M @ x - b).max() <= 1e-12 * np.linalg.cond(M) * np.abs(b).max()
    assert decided[0] is False and decided[-1] is True
    assert _regular_lu(np.eye(4), pivot) is not None
    assert _regular_lu(np.zeros((3, 3)), pivot) is None
    assert _regular_lu(np.diag([1.0, 1e-12]), pivot) is None


def test_the_kept_carry_is_the_carry_and_a_copy(model, solver):
    rs, status = solver
    rng = np.random.default_rng(2)
    v = rng.standard_normal(model.dofs.n_dof)
    p = model.packing
    on_rattler = rs.rattler[p.contacts_i] | ((p.contacts_j >= 0) & rs.rattler[np.maximum(p.contacts_j, 0)])
    carried = on_rattler.copy()
    first = rs.carry(v, carried)
    again = rs.carry(v, carried)
    assert np.array_equal(first, carry(model, rs.rattler, v, carried))
    assert np.array_equal(again, first) and again is not first
    again[:] = 0.0
    assert np.array_equal(rs.carry(v, carried), first)


def test_carry_keeps_every_gap_of_a_rattler_cluster_shut(model, rattler_tree):
    """Disk by disk, x's three carried gaps (two of them to rattlers) cannot
    all be kept shut by x's two translations; carried as one cluster they are
    (the rows are triangular in the six translations), and nothing else moves."""
    closed, rattler, tree = rattler_tree
    effective = model.structure(closed)[0]
    carried = closed & ~effective
    assert set(tree) <= set(np.flatnonzero(carried))
    rng = np.random.default_rng(5)
    v = rng.standard_normal(model.dofs.n_dof)
    moved = carry(model, rattler, v, carried)
    scale = np.abs(v).max()
    assert np.abs((model.cnT @ moved)[carried]).max() <= 1e-13 * scale
    assert np.abs((model.cnT @ v)[tree]).min() > 1e-3 * scale  # there was something to do
    dof = model.dofs.disk_dof
    translations = np.concatenate([[dof[d], dof[d] + 1] for d in np.flatnonzero(rattler)])
    untouched = np.ones(model.dofs.n_dof, dtype=bool)
    untouched[translations] = False
    assert np.array_equal(moved[untouched], v[untouched])  # rotations and the structure stay


def _one_least_squares(model, rattler, v, carried):
    """The independent route: v plus the minimum-norm least squares of all
    carried gaps in all rattlers' translations, one dense lstsq."""
    dof = model.dofs.disk_dof
    trans = np.concatenate([[dof[d], dof[d] + 1] for d in np.flatnonzero(rattler) if dof[d] >= 0])
    B = model.cnT[carried][:, trans].toarray()
    w = np.linalg.lstsq(B, -(model.cnT @ v)[carried], rcond=None)[0]
    expect = v.copy()
    expect[trans] += w
    return expect


def test_carry_is_one_least_squares_over_all_rattlers(model, rattler_tree):
    """The per-cluster solves (closed form for a lone rattler on one contact,
    dense least squares otherwise) against one minimum-norm least squares of
    all carried gaps in all rattlers' translations: the blocks are
    independent, so the two routes agree."""
    closed, rattler, _ = rattler_tree
    p = model.packing
    closed = closed.copy()
    lone = np.flatnonzero(~closed & (p.contacts_j >= 0) & rattler[p.contacts_i]
                          & ~rattler[np.maximum(p.contacts_j, 0)])
    closed[lone[:3]] = True  # lone rattlers on one contact beside the cluster
    rattler = model.structure(closed)[2]
    carried = closed & ~model.structure(closed)[0]
    rng = np.random.default_rng(11)
    v = rng.standard_normal(model.dofs.n_dof)
    moved = carry(model, rattler, v, carried)
    expect = _one_least_squares(model, rattler, v, carried)
    assert (carried & ~np.isin(np.arange(p.contacts_i.size), lone)).sum() >= 3
    assert np.abs(moved - expect).max() <= 1e-13 * np.abs(v).max()
    assert np.abs((model.cnT @ moved)[carried]).max() <= 1e-13 * np.abs(v).max()


def test_carry_positions_seats_the_cluster(model, rattler_tree):
    """On positions (offset dn0, as pwl.path.relax seats rattlers) the gaps become zero."""
    closed, rattler, tree = rattler_tree
    carried = closed & ~model.structure(closed)[0]
    u = np.zeros(model.dofs.n_dof)
    seated = carry(model, rattler, u, carried, offset=model.dn0)
    gap = model.dn0 + model.cnT @ seated
    assert np.abs(model.dn0[tree]).min() > 0.0
    assert np.abs(gap[carried]).max() <= 1e-13 * np.abs(model.dn0).max()


def test_clusters_by_hand():
    from pwl.path.rates import clusters
    # 0-1, 3-4-5 (given as 5-4 and 4-3), 2 alone
    assert clusters(6, np.array([0, 5, 4]), np.array([1, 4, 3])).tolist() == [0, 0, 2, 3, 3, 3]
    assert clusters(3, np.array([], dtype=int), np.array([], dtype=int)).tolist() == [0, 1, 2]


def _second_cluster(model, closed, away):
    """``closed`` with one more cluster of two rattlers u, w, far from the disks
    ``away``: u hangs off the structure by one contact and w off u by one.
    Returns (closed, (u, w))."""
    p = model.packing
    i, j = p.contacts_i, p.contacts_j
    for c in np.flatnonzero(closed & (j >= 0)):
        u, w = int(i[c]), int(j[c])
        near = {u, w} | {int(d) for a in np.flatnonzero((i == u) | (j == u) | (i == w) | (j == w))
                         for d in (i[a], j[a])}
        if near & set(away):
            continue
        hold = [a for a in np.flatnonzero(closed & ((i == u) | (j == u))) if a != c]
        if not hold:
            continue
        cut = closed.copy()
        cut[(i == u) | (j == u) | (i == w) | (j == w)] = False
        cut[[c, hold[0]]] = True
        rattler = model.structure(cut)[2]
        if rattler[[u, w]].all() and rattler[list(away)].all():
            return cut, (u, w)
    raise AssertionError("no pair of disks to cut off as a second cluster")


def test_carry_of_clusters_of_several_shapes_is_one_least_squares(model, rattler_tree):
    """Clusters of different sizes are solved in separate stacks of padded
    blocks (:func:`pwl.path.rates._cluster_pinv`): here the three-disk tree and
    the clusters that cutting off a second pair of disks leaves (padded
    shapes 2 x 2, 4 x 8 and 32 x 32 on packing50).  With lone rattlers
    beside them the result is still the one minimum-norm least squares of
    all carried gaps, and every gap is shut."""
    closed, rattler, tree = rattler_tree
    p = model.packing
    first = {int(d) for a in tree for d in (p.contacts_i[a], p.contacts_j[a]) if rattler[d]}
    closed, pair = _second_cluster(model, closed, first)
    effective, _, rattler = model.structure(closed)
    carried = closed & ~effective
    assert rattler[list(first) + list(pair)].all()
    rng = np.random.default_rng(17)
    v = rng.standard_normal(model.dofs.n_dof)
    moved = carry(model, rattler, v, carried)
    expect = _one_least_squares(model, rattler, v, carried)
    scale = np.abs(v).max()
    assert np.abs((model.cnT @ v)[carried]).min() > 1e-3 * scale  # there was something to do
    assert np.abs(moved - expect).max() <= 1e-13 * scale
    assert np.abs((model.cnT @ moved)[carried]).max() <= 1e-13 * scale
    offset = rng.standard_normal(p.contacts_i.size)
    seated = carry(model, rattler, v, carried, offset=offset)  # linear in the offset too
    assert np.abs((offset + model.cnT @ seated)[carried]).max() <= 1e-12 * max(scale, np.abs(offset).max())


def test_the_kept_carry_maps_give_the_carry_of_each_set(model, rattler_tree):
    """RateSolver.carry keeps the last few carry maps: cycling through more
    carried sets than it keeps, each answer is the fresh carry of its set."""
    from pwl.path.rates import _CARRY_OPERATORS
    closed, rattler, tree = rattler_tree
    rs = RateSolver(model, np.where(closed, Status.STICK, Status.OPEN).astype(np.int8))
    assert np.array_equal(rs.rattler, rattler)
    p = model.packing
    on = np.flatnonzero(touching(rattler, p.contacts_i, p.contacts_j))
    pick = np.random.default_rng(8)
    sets = []
    for _ in range(_CARRY_OPERATORS + 3):  # random subsets of the contacts on rattlers
        s = np.zeros(p.contacts_i.size, dtype=bool)
        s[pick.choice(on, size=pick.integers(1, on.size), replace=False)] = True
        sets.append(s)
    sets = list({s.tobytes(): s for s in sets}.values())
    assert len(sets) > _CARRY_OPERATORS
    rng = np.random.default_rng(4)
    for rounds in range(2):
        for s in sets + sets[:3][::-1]:
            v = rng.standard_normal(model.dofs.n_dof)
            assert np.array_equal(rs.carry(v, s), carry(model, rattler, v, s))
    assert len(rs._carry_ops) == _CARRY_OPERATORS


@pytest.mark.parametrize("control", ["stress", "strain"])
def test_the_response_changes_the_contact_forces_by_the_force(packing50, control):
    """``RateSolver.response`` against the model's own matrices: the change
    of ``c K D`` that its ``vn`` and ``ddt`` make is the force asked for, on
    every dof but the pinned ones (and the prescribed top wall), with one
    frictional contact per disk sliding, in both directions (their springs
    follow the cone).  The force is of the size of the contact forces
    themselves (a snap leaves ``critical`` times less); what is left must be
    below ``rebalance`` times the force scale, which is what a rebalance
    promises."""
    model = build_model(packing50, control)
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    fr = spread_sliders(model, status)
    status[fr] = Status.SLIP
    sgn = np.ones(model.n_contacts)
    sgn[fr[::2]] = -1.0
    rs = RateSolver(model, status)
    rng = np.random.default_rng(7)
    f = rng.standard_normal(model.dofs.n_dof) * model.force_scale
    r = rs.response(status, sgn, f)
    closed = status != Status.OPEN
    df = model.cn @ np.where(closed, model.kn * r.vn, 0.0) + model.ct @ np.where(closed, model.kt * r.ddt, 0.0)
    free = np.ones(model.dofs.n_dof, dtype=bool)
    free[sorted(rs._pins)] = False
    if control == "strain":
        free[model.dofs.top] = False
        assert r.v[model.dofs.top] == 0.0
    assert np.abs(df - f)[free].max() <= DEFAULT.rebalance * model.force_scale
    assert np.abs(f[free]).max() > 1e2 * DEFAULT.rebalance * model.force_scale  # (there was something)
    ratio = model.mu[fr] * model.kn[fr] / model.kt[fr]
    assert np.allclose(r.ddt[fr], -ratio * sgn[fr] * r.vn[fr], rtol=0, atol=0)  # on the cone
    vs = ratio * r.vn[fr] + sgn[fr] * r.vt[fr]
    assert np.abs(vs).max() > 0  # the sliders slip in the response (it is not all-stick)


def test_the_carry_map_sums_as_a_sparse_product(model, rattler_tree):
    """Carry applies G by np.bincount over its nonzeros sorted by (dof, row):
    bit for bit the product of scipy's CSR matrix of the same nonzeros (built
    here from them shuffled, so scipy's own canonical order decides), with
    clusters and lone rattlers both present."""
    import scipy.sparse as sp

    from pwl.path.rates import Carry
    closed, rattler, _ = rattler_tree
    p = model.packing
    closed = closed.copy()
    lone = np.flatnonzero(~closed & (p.contacts_j >= 0) & rattler[p.contacts_i]
                          & ~rattler[np.maximum(p.contacts_j, 0)])
    closed[lone[:3]] = True
    effective, _, rattler = model.structure(closed)
    carried = closed & ~effective
    op = Carry(model, rattler, carried)
    shuffle = np.random.default_rng(3).permutation(op.g_dof.size)
    G = sp.csr_matrix((op.g_val[shuffle], (op.g_dof[shuffle], op.g_row[shuffle])),
                      shape=(model.dofs.n_dof, op.cols.size))
    assert G.nnz == op.g_dof.size > 2 * 3  # no duplicates; lone rattlers and a cluster
    rng = np.random.default_rng(12)
    for _ in range(3):
        v = rng.standard_normal(model.dofs.n_dof)
        offset = rng.standard_normal(p.contacts_i.size)
        for off in (None, offset):
            gaps = (model.cnT @ v)[op.cols] + (0.0 if off is None else off[op.cols])
            assert np.array_equal(op(v, off), v - G @ gaps)


def test_dense_rows_equal_the_sparse_columns(model):
    """_CsrRows.dense_t (the columns of cn, ct for the factor's updates and the
    z solves) against scipy's own dense columns and the CSC route (_columns),
    and the marked columns against the sorted nonzero columns of the rows."""
    from pwl.path.rates import _columns
    rng = np.random.default_rng(9)
    for A, AT in ((model.cn, model.cnT), (model.ct, model.ctT)):
        rows = _CsrRows(AT)
        for a in (np.arange(model.n_contacts), rng.choice(model.n_contacts, 7, replace=False), np.zeros(0, int)):
            dense = rows.dense_t(a)
            assert dense.flags.f_contiguous and dense.shape == (model.dofs.n_dof, a.size)
            assert np.array_equal(dense, A[:, a].toarray()) and np.array_equal(dense, _columns(A, a))
            touched = np.zeros(model.dofs.n_dof + 1, dtype=bool)
            touched[rows.ends[a]] = True
            assert np.array_equal(touched[:-1].nonzero()[0], np.unique(AT[a].indices))
