"""Eigenvalue solvers for the symmetric ``H`` and ``L̄`` of large platoons (no dense matrix).

Used by :class:`~platoon_design.topology.Topology`. A chain (every link between neighbours,
``H`` tridiagonal) uses Sturm-sequence bisection, ``O(N)``. Other large graphs: ``λ_1`` by
shift-invert Lanczos at 0 (ARPACK, converges to machine precision even when ``λ_1`` is tiny,
``2.5·10⁻⁸`` for BD with ``N = 10⁴``); ``λ_N`` by bisection on banded Cholesky
factorisations when the band is narrow (``O(N b²)`` per step), else Lanczos.

Small platoons (``N <= 400``) are computed from the dense ``H`` and ``L̄`` (the same entries
as the sparse ones, bit for bit) and never import :mod:`scipy.sparse`; a tridiagonal ``H``
still goes to the same LAPACK Sturm bisection, so its eigenvalues keep their bits.
"""

from __future__ import annotations

import numpy as np

from ._lazy import lazy_module
from .errors import ResourceLimitError, SolverError

sla = lazy_module("scipy.linalg")  # imported on first use: start-up time (issue 23)
sp = lazy_module("scipy.sparse")
spla = lazy_module("scipy.sparse.linalg")

#: Bandwidth up to which the banded eigensolver is used for large N.
_BANDED_MAX = 64
#: Size up to which a dense eigendecomposition is used when the band is wide.
_DENSE_MAX = 400
#: Largest N for a dense eigendecomposition of a general (not triangular) directed H.
_DIRECTED_DENSE_MAX = 3000


def h_extreme(topo, which: str) -> float:
    """Smallest (``"min"``) or largest eigenvalue of the symmetric ``H`` of ``topo``."""
    if topo.n <= _DENSE_MAX:  # dense H (Sturm bisection when tridiagonal, else eigvalsh)
        return _extreme_eig(topo.H, topo.bandwidth, which, shift=0.0)
    return _extreme_eig(topo.H_sparse, topo.bandwidth, which, shift=0.0)


def h_eigenvalues(topo) -> np.ndarray:
    """All eigenvalues of ``H`` (:attr:`Topology.eigenvalues`), not yet frozen."""
    if topo.directed:
        return _directed_eigenvalues(topo)
    if topo.bandwidth <= _BANDED_MAX and topo.n > _DENSE_MAX:
        ab = _band_lower(topo.H_sparse, topo.bandwidth)
        ev = sla.eig_banded(ab, lower=True, eigvals_only=True)
    else:
        ev = np.linalg.eigvalsh(topo.H)
    return np.sort(ev)


def _directed_eigenvalues(topo) -> np.ndarray:
    if topo.topological_order is not None:  # permutation-similar to a triangular H
        H = topo.H if topo.n <= _DENSE_MAX else topo.H_sparse
        ev = H.diagonal().astype(complex)
    elif topo.n <= _DIRECTED_DENSE_MAX:
        ev = np.linalg.eigvals(topo.H).astype(complex)
    else:
        raise ResourceLimitError(
            f"topology: the eigenvalues of a directed H with n={topo.n} > "
            f"{_DIRECTED_DENSE_MAX} followers whose follower graph has a cycle need a dense "
            f"O(N^3) eigendecomposition ({8 * 2 * topo.n**2 / 2**30:.3g} GiB for complex H); "
            "use fewer followers or an acyclic topology (its eigenvalues are H's diagonal)"
        )
    return ev[np.lexsort((ev.imag, ev.real))]


def laplacian_extremes(topo) -> tuple[float, float]:
    """``(λ̄_2, λ̄_{N+1})`` of an undirected topology (:meth:`Topology.laplacian_extremes`)."""
    if "laplacian_eigenvalues" in topo.__dict__ or (
        topo.n + 1 <= _DENSE_MAX and topo.laplacian_bandwidth > 1
    ):
        ev = topo.laplacian_eigenvalues
        return float(ev[1]), float(ev[-1])
    Ls = topo.Lbar if topo.n + 1 <= _DENSE_MAX else topo.Lbar_sparse
    hi = _extreme_eig(Ls, topo.laplacian_bandwidth, "max")
    if topo.laplacian_bandwidth <= 1:
        return _tridiag_eig(Ls, 1), hi
    if topo.bandwidth <= 1 and topo.n >= 2:
        return secular_lambda2(topo.H_sparse, topo.n, topo.links, topo.weights), hi
    if topo.n + 1 <= 2000:
        ev = topo.laplacian_eigenvalues
        return float(ev[1]), float(ev[-1])
    try:
        vals = spla.eigsh(
            Ls.tocsc(),
            k=2,
            sigma=-0.5 * topo.lambda_min,
            which="LM",
            return_eigenvectors=False,
            tol=1e-12,
            maxiter=2000,
        )
    except spla.ArpackNoConvergence as exc:
        raise SolverError(
            f"Lanczos did not converge for λ̄_2 of this {topo.n}-follower topology (clustered "
            "spectrum); use spectrum='pinned' (H's eigenvalues) in the synthesis"
        ) from exc
    return float(np.sort(vals)[1]), hi


def secular_lambda2(H: sp.spmatrix, n: int, links, weights) -> float:
    """λ̄₂ from the secular equation when ``H`` is tridiagonal (see :meth:`Topology.laplacian_extremes`).

    With ``H v_k = λ_k v_k`` and ``c_k = (bᵀv_k)²``, ``f(μ) = d₀ − μ − Σ c_k/(λ_k − μ)``.
    If ``c_1 = 0``, ``λ_1`` itself is an eigenvalue of ``L̄`` (eigenvector ``(0, v_1)``) and
    ``λ̄_2 = λ_1``; if ``c_2 = 0`` and ``f`` has no root below ``λ_2``, ``λ̄_2 = λ_2``
    (e.g. BDL, where ``b`` is constant and orthogonal to every ``v_k`` but ``v_1``).
    """
    from scipy.optimize import brentq

    d, e = H.diagonal(), H.diagonal(1)
    (lam1, lam2), V = sla.eigh_tridiagonal(d, e, select="i", select_range=(0, 1))
    b = np.zeros(n)
    pins = [(j - 1, w) for (i, j), w in zip(links, weights, strict=True) if i == 0]
    np.add.at(b, [k for k, _ in pins], [w for _, w in pins])
    d0 = float(b.sum())
    c = (b @ V) ** 2
    tiny = 1e-20 * float(b @ b)
    if c[0] <= tiny:
        return float(lam1)
    Hc = H.tocsc()
    eye = sp.identity(n, format="csc")

    def f(mu):
        return d0 - mu - float(b @ spla.spsolve(Hc - mu * eye, b))

    gap = lam2 - lam1
    lo = lam1 + 1e-9 * gap
    up = lam2 - (1e-9 * gap if c[1] > tiny else 0.0)
    if gap <= 0 or f(up) >= 0:
        return float(lam2)
    return float(brentq(f, lo, up, xtol=1e-15 * max(1.0, abs(lam2)), rtol=4 * np.finfo(float).eps))


def _tridiag_eig(M, k: int) -> float:
    """``k``-th smallest eigenvalue (0-based) of a symmetric tridiagonal matrix, sparse or
    dense (LAPACK stebz)."""
    d = M.diagonal()
    e = M.diagonal(1) if M.shape[0] > 1 else np.zeros(0)
    return _tridiag_eig_de(d, e, k)


def _tridiag_eig_de(d: np.ndarray, e: np.ndarray, k: int) -> float:
    """``k``-th smallest eigenvalue of the tridiagonal with diagonal ``d``, off-diagonal
    ``e``: what ``scipy.linalg.eigvalsh_tridiagonal(d, e, select="i", select_range=(k, k))``
    returns, bit for bit (the same LAPACK call)."""
    stebz = _dstebz()
    if stebz is None or d.size < 2 or not (np.isfinite(d).all() and np.isfinite(e).all()):
        return float(sla.eigvalsh_tridiagonal(d, e, select="i", select_range=(k, k))[0])
    # SciPy's call: range 2 (by index), il = iu = k + 1, tol 0, eigenvalues in matrix order
    d = np.asarray(d, dtype=float)
    e = np.asarray(e, dtype=float)
    m, w, _, _, info = stebz(d, e, 2, 0.0, 1.0, k + 1, k + 1, 0.0, "E")
    if info != 0 or m != 1:
        return float(sla.eigvalsh_tridiagonal(d, e, select="i", select_range=(k, k))[0])
    return float(w[0])


_STEBZ: list = []


def _dstebz():
    """LAPACK ``dstebz`` (Sturm bisection) from SciPy's own ``scipy.linalg._flapack``, the
    extension :func:`scipy.linalg.eigvalsh_tridiagonal` calls, loaded without importing
    :mod:`scipy.linalg` (about 0.25 s of the command line's start-up, issue 23): the same
    binary routine with the same arguments, so the same bits. ``None`` when the file is not
    where SciPy keeps it, or does not load; then :mod:`scipy.linalg` is used.
    """
    if not _STEBZ:
        _STEBZ.append(_load_dstebz())
    return _STEBZ[0]


def _load_dstebz():
    import sys

    if "scipy.linalg" in sys.modules:  # already paid for: the documented route
        return sys.modules["scipy.linalg"].lapack.dstebz
    return _dstebz_from_file()


def _dstebz_from_file():
    """``dstebz`` of the ``_flapack`` extension file next to SciPy's ``linalg`` package."""
    import importlib.machinery
    import importlib.util

    try:
        spec = importlib.util.find_spec("scipy")  # locates the package, imports nothing
        if spec is None or not spec.submodule_search_locations:
            return None
        for base in spec.submodule_search_locations:
            for suffix in importlib.machinery.EXTENSION_SUFFIXES:
                path = f"{base}/linalg/_flapack{suffix}"
                try:
                    with open(path, "rb"):
                        pass
                except OSError:
                    continue
                loader = importlib.machinery.ExtensionFileLoader("scipy.linalg._flapack", path)
                ext = importlib.util.spec_from_file_location(
                    "scipy.linalg._flapack", path, loader=loader
                )
                return importlib.util.module_from_spec(ext).dstebz
    except Exception:  # any failure (a moved file, an ABI change): use scipy.linalg
        return None
    return None


def _band_lower(M: sp.spmatrix, b: int) -> np.ndarray:
    """Lower band storage ``ab[i - j, j] = M[i, j]`` of a symmetric sparse matrix."""
    C = M.tocoo()
    low = C.row >= C.col
    ab = np.zeros((b + 1, M.shape[0]))
    ab[C.row[low] - C.col[low], C.col[low]] = C.data[low]
    return ab


def _max_eig_banded(M: sp.spmatrix, b: int) -> float:
    """Largest eigenvalue of a symmetric banded matrix by bisection on definiteness.

    ``σI − M ≻ 0`` exactly when ``σ > λ_max``; each test is a banded Cholesky
    factorisation, ``O(N b²)``, and is backward stable, so about 55 halvings of the
    Gershgorin bracket give ``λ_max`` to a few ulps of ``‖M‖``. No dense matrix, no
    iteration whose speed depends on eigenvalue gaps (Lanczos stalls on the clustered top
    of the spectrum of long platoons).
    """
    ab = -_band_lower(M, b)
    diag = M.diagonal()
    absrow = np.asarray(abs(M).sum(axis=1)).ravel()
    lo = float(diag.max())
    hi = float((diag + (absrow - np.abs(diag))).max())  # Gershgorin
    hi = max(hi, lo)
    for _ in range(200):
        if hi - lo <= 4 * np.finfo(float).eps * max(abs(hi), 1.0):
            break
        mid = 0.5 * (lo + hi)
        ab[0] = mid - diag
        try:
            sla.cholesky_banded(ab, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _extreme_eig(M, bandwidth: int, which: str, *, shift: float = 0.0) -> float:
    """Smallest (``which="min"``) or largest eigenvalue of a symmetric matrix.

    Tridiagonal: bisection on the Sturm sequence, ``O(N)``. Dense (small N): ``eigvalsh``.
    Banded (``b <= 64``), largest: bisection on banded Cholesky (:func:`_max_eig_banded`).
    Otherwise ARPACK: shift-invert Lanczos at ``shift`` for the smallest (the matrix minus
    ``shift`` must be non-singular, true for positive definite ``H``), Lanczos for the largest.
    """
    n = M.shape[0]
    dense = isinstance(M, np.ndarray)
    if bandwidth <= 1:
        return _tridiag_eig(M, 0 if which == "min" else n - 1)
    if dense or n <= _DENSE_MAX:
        ev = np.linalg.eigvalsh(M if dense else M.toarray())
        return float(ev[0] if which == "min" else ev[-1])
    if which == "max":
        if bandwidth <= _BANDED_MAX:
            return _max_eig_banded(M, bandwidth)
        return float(spla.eigsh(M, k=1, which="LA", return_eigenvectors=False, tol=1e-14)[0])
    return float(
        spla.eigsh(M.tocsc(), k=1, sigma=shift, which="LM", return_eigenvectors=False, tol=0)[0]
    )


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
