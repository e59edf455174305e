"""Independent references for the tolerance tests.

* the full 2N closed loop built here from ``Topology.H`` with numpy ``kron`` and
  ``matrix_power`` (the module uses modal 2×2 blocks and its own full builder);
* products of the period map with ``numpy.linalg.matrix_power``.
"""

from __future__ import annotations

import numpy as np

from platoon_design import Topology

KV_ATTACK = 3.25


def full_loop(topo: Topology, K, kv_att=None, targets=None):
    """Reference 2N maps from kron products (independent of the module's builder)."""
    n = topo.n
    T = 0.2
    A = np.array([[1.0, T], [0.0, 1.0]])
    B = np.array([[0.0], [T]])
    K = np.asarray(K, dtype=float).reshape(1, 2)
    S = np.kron(np.eye(n), A) - np.kron(topo.H, B @ K)
    if kv_att is None:
        return S
    Kg = K.copy()
    Kg[0, 1] = kv_att
    mask = np.ones(n) if targets is None else np.isin(np.arange(1, n + 1), targets) * 1.0
    D = np.diag(mask)
    G = (
        np.kron(np.eye(n), A)
        - np.kron(D @ topo.H, B @ Kg)
        - np.kron((np.eye(n) - D) @ topo.H, B @ K)
    )
    return S, G


def rho(M):
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def word_map(S, G, word):
    mp = np.linalg.matrix_power
    Phi = np.eye(S.shape[0])
    for L, j in word:
        Phi = mp(S, j) @ mp(G, L) @ Phi
    return Phi


def _fields(cert):
    return {f: getattr(cert, f) for f in cert.__dataclass_fields__}
