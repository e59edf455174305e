"""Issue 23: small platoons build ``L̄``/``H`` dense and never import :mod:`scipy.sparse`;
every matrix entry and every eigenvalue keeps its bits (the paper fingerprints depend on
them). References: the sparse route (``Lbar_sparse.toarray()``), SciPy's
``eigvalsh_tridiagonal`` on the sparse diagonals, dense ``eigvalsh``, and
``scipy.sparse.csgraph`` for reachability."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.csgraph as csgraph

from platoon_design import Topology, _eigen, _topology_parse
from platoon_design.errors import TopologyError


def _random_topology(rng, n, *, directed, weights):
    links = [(0, 1)] + [(i, i + 1) for i in range(1, n)]  # a chain: always reachable
    dens = rng.uniform(0.1, 0.9)
    for i in range(n + 1):
        for j in range(1, n + 1):
            if i != j and (directed or i < j) and rng.random() < dens:
                links.append((i, j))
    links = sorted(set(links))
    if weights == "unit":
        w = np.ones(len(links))
    elif weights == "uniform":
        w = rng.uniform(0.01, 10.0, len(links))
    else:  # sixteen decades: every summation order shows in the last bits
        w = 10.0 ** rng.uniform(-8, 8, len(links))
    return Topology.from_edges(
        n, [(i, j, float(x)) for (i, j), x in zip(links, w, strict=True)], directed=directed
    )


def _cases():
    rng = np.random.default_rng(23)
    # rows of up to ~60 links (NumPy's pairwise sum groups ≥ 8 terms), a few of > 128
    for k in range(40):
        n = int(rng.integers(1, 60)) if k < 36 else int(rng.integers(140, 200))
        yield _random_topology(
            rng, n, directed=bool(k % 2), weights=("unit", "uniform", "wide")[k % 3]
        )
    for n in (1, 2, 6, 50):
        yield Topology.bidirectional(n)
        yield Topology.bidirectional_leader(n)
        yield Topology.predecessor_leader_following(n, r=2)


CASES = list(_cases())


def test_dense_matrices_are_the_sparse_ones_bit_for_bit():
    for t in CASES:
        assert t.n <= 400  # the dense build
        assert t.Lbar.tobytes() == t.Lbar_sparse.toarray().tobytes(), t
        assert t.H.tobytes() == t.H_sparse.toarray().tobytes(), t


def test_extreme_eigenvalues_keep_their_bits():
    """λ_1, λ_N of a tridiagonal H: LAPACK's Sturm bisection on the sparse diagonals, as
    before; a wide band: dense eigvalsh. λ̄₂, λ̄_{N+1} the same way on L̄."""
    for t in CASES:
        if t.directed:
            continue
        Hs = t.H_sparse
        if t.bandwidth <= 1:
            d, e = Hs.diagonal(), Hs.diagonal(1) if t.n > 1 else np.zeros(0)
            lo = sla.eigvalsh_tridiagonal(d, e, select="i", select_range=(0, 0))[0]
            hi = sla.eigvalsh_tridiagonal(d, e, select="i", select_range=(t.n - 1, t.n - 1))[0]
        else:
            ev = np.linalg.eigvalsh(Hs.toarray())
            lo, hi = ev[0], ev[-1]
        assert (t.lambda_min, t.lambda_max) == (float(lo), float(hi)), t
        Ls = t.Lbar_sparse
        if t.laplacian_bandwidth <= 1:
            d, e = Ls.diagonal(), Ls.diagonal(1)
            ref = tuple(
                float(sla.eigvalsh_tridiagonal(d, e, select="i", select_range=(k, k))[0])
                for k in (1, t.n)
            )
        else:
            ev = np.sort(np.linalg.eigvalsh(Ls.toarray()))
            ref = (float(ev[1]), float(ev[-1]))
        assert t.laplacian_extremes() == ref, t


def test_directed_eigenvalues_keep_their_bits():
    for t in CASES:
        if not t.directed or t.n > 60:  # the large ones: matrices checked above
            continue
        Hs = t.H_sparse
        if t.topological_order is not None:
            ref = Hs.diagonal().astype(complex)
        else:
            ref = np.linalg.eigvals(Hs.toarray()).astype(complex)
        ref = ref[np.lexsort((ref.imag, ref.real))]
        assert t.eigenvalues.tobytes() == ref.tobytes(), t


def test_dstebz_from_scipys_extension_file_is_scipys_routine():
    """In a fresh process (no scipy.linalg yet) the Sturm bisection is dstebz loaded from
    SciPy's ``_flapack`` file; its eigenvalues equal scipy.linalg.eigvalsh_tridiagonal's
    bit for bit, on random tridiagonals of every scale (and zero off-diagonals: split)."""
    code = (
        "import sys, numpy as np\n"
        "from platoon_design import _eigen\n"
        "f = _eigen._dstebz()\n"
        "assert f is not None and 'scipy.linalg' not in sys.modules\n"
        "rng = np.random.default_rng(5)\n"
        "cases = []\n"
        "for _ in range(400):\n"
        "    n = int(rng.integers(2, 120))\n"
        "    d = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6)\n"
        "    e = rng.normal(size=n - 1) * 10.0 ** rng.uniform(-6, 6)\n"
        "    e[rng.random(n - 1) < 0.2] = 0.0\n"
        "    k = int(rng.integers(n))\n"
        "    cases.append((d, e, k, _eigen._tridiag_eig_de(d, e, k)))\n"
        "import scipy.linalg as sla\n"
        "bad = sum(float(sla.eigvalsh_tridiagonal(d, e, select='i', select_range=(k, k))[0])\n"
        "          != w for d, e, k, w in cases)\n"
        "print(bad)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["0"]


def test_without_the_extension_file_scipy_linalg_gives_the_same_bits(monkeypatch):
    t = Topology.bidirectional(6)
    ref = (t.lambda_min, t.lambda_max, t.laplacian_extremes())
    monkeypatch.setattr(_eigen, "_STEBZ", [None])  # the file not found: scipy.linalg
    u = Topology.bidirectional(6)
    assert (u.lambda_min, u.lambda_max, u.laplacian_extremes()) == ref
    # closed form of BD (class docstring): 2 − 2cos((2j − 1)π/(2N + 1))
    j = np.array([1, 6])
    assert np.allclose((ref[0], ref[1]), 2 - 2 * np.cos((2 * j - 1) * np.pi / 13), rtol=1e-14)


@pytest.mark.parametrize("directed", [False, True])
def test_dense_reachability_agrees_with_csgraph(directed):
    rng = np.random.default_rng(7 + directed)
    for _ in range(150):
        n = int(rng.integers(1, _topology_parse._DENSE_REACH_MAX + 1))
        m = int(rng.integers(1, 3 * n + 2))
        links = {(int(rng.integers(0, n + 1)), int(rng.integers(1, n + 1))) for _ in range(m)}
        links = sorted((i, j) if directed else (min(i, j), max(i, j)) for i, j in links if i != j)
        if not links:
            continue
        ij = np.asarray(links)
        import scipy.sparse as sp

        adj = sp.coo_matrix((np.ones(len(links)), (ij[:, 0], ij[:, 1])), shape=(n + 1, n + 1))
        order = csgraph.breadth_first_order(
            adj.tocsr(), 0, directed=directed, return_predecessors=False
        )
        ok = len(order) == n + 1
        if ok:
            _topology_parse.check_reachable(n, links, directed)
        else:
            with pytest.raises(TopologyError, match="reachable"):
                _topology_parse.check_reachable(n, links, directed)
    # the longest path the dense test must follow: a chain of the largest dense size
    n = _topology_parse._DENSE_REACH_MAX
    chain = [(i, i + 1) for i in range(n)]
    _topology_parse.check_reachable(n, chain, directed)
    with pytest.raises(TopologyError, match=f"unreachable followers: {n}"):
        _topology_parse.check_reachable(n, chain[:-1], directed)


def test_a_small_design_imports_no_scipy_sparse_nor_linalg(loaded_after):
    code = "from platoon_design import cli\ncli.main(['design', '--n', '6'])"
    mods = ["scipy.sparse", "scipy.linalg", "scipy.optimize", "scipy.linalg._flapack"]
    assert loaded_after(code, mods) == [False, False, False, True]
