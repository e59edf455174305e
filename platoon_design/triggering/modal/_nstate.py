r"""The closed form of :mod:`.frequency` for a model with any number of states (``n×n`` blocks).

:mod:`.frequency` writes ``G_λ(z) = λ(I − (zI − A_λ)⁻¹λBK)`` and ``ρ(A_λ)`` in closed form for
the ``2×2`` blocks of the double integrators; for the actuator-lag model (``3×3``) and any
``from_matrices`` / ``from_continuous`` model the same quantities are computed here with
batched numpy (``np.linalg.solve``, singular values, eigenvalues over every mode and
frequency at once: no loop over modes). Search values only, as in :mod:`.frequency`.
"""

from __future__ import annotations

import numpy as np

__all__: list[str] = []


def _smax_n(model, K, lam, z) -> np.ndarray:
    """Largest singular value of ``G_λ(z)`` for arrays ``lam`` (m, 1) and ``z`` (m, w)."""
    A, B = model.A, model.B
    nx = A.shape[0]
    BK = B @ K  # (nx, nx)
    lam = np.asarray(lam, dtype=float)
    z = np.asarray(z)
    lam_b, z_b = np.broadcast_arrays(lam, z)  # (m, w)
    lb = lam_b[..., None, None]
    eye = np.eye(nx)
    M = z_b[..., None, None] * eye - (A - lb * BK)  # zI − A_λ, (m, w, nx, nx)
    X = np.linalg.solve(M, np.broadcast_to(lb * BK, M.shape).astype(complex))
    G = lb * (eye - X)
    return np.linalg.svd(G, compute_uv=False)[..., 0]


def _rho_n(model, K, lam) -> np.ndarray:
    """Spectral radius of ``A − λBK`` per ``λ`` (vectorised over the modes)."""
    M = model.A[None] - np.asarray(lam, dtype=float)[:, None, None] * (model.B @ K)[None]
    return np.abs(np.linalg.eigvals(M)).max(axis=-1)
