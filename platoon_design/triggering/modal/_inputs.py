"""Argument readers shared by the modal certificates (gain, model, eigenvalues, attack)."""

from __future__ import annotations

import numpy as np

from ..._checks import check_real, check_type
from ...attacks import GainAttack
from ...errors import NotSupportedError
from ...gains.synthesis import GainDesign
from ...model import PlatoonModel
from ...topology import Topology
from ..limits import _attacked_gain

#: Decision threshold on the LMI margin.
_T_FEAS = 1e-9


def _gain(K, nx: int = 2) -> np.ndarray:
    """The single-input gain as ``(1, nx)`` (``nx``: the model's states; 2 for the double
    integrators, 3 for the actuator-lag model ``[k_p, k_v, k_a]``)."""
    if isinstance(K, GainDesign):
        K = K.K
    K = np.asarray(K, dtype=float)
    if K.size != nx or not np.all(np.isfinite(K)):
        what = "[k_p, k_v]" if nx == 2 else f"of the {nx}-state model (1x{nx})"
        raise ValueError(
            f"K must be a finite single-input gain {what} ({nx} numbers), got shape {K.shape}"
        )
    return K.reshape(1, nx)


def _model(model, K) -> PlatoonModel:
    if isinstance(K, GainDesign) and model is None:
        return K.model
    if model is None:
        return PlatoonModel()
    return check_type("model", model, PlatoonModel)


def _lams(lambdas) -> np.ndarray:
    raw = np.atleast_1d(np.asarray(lambdas))
    if np.iscomplexobj(raw):
        if not np.all(np.isfinite(raw)) or np.any(raw.imag != 0):
            raise NotSupportedError(
                "lambdas must be real eigenvalues of a symmetric H (got complex values): the "
                "mode-dependent certificate needs an undirected topology"
            )
        raw = raw.real
    lam = np.atleast_1d(np.asarray(raw, dtype=float))
    if lam.ndim != 1 or lam.size == 0 or not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise ValueError("lambdas must be a non-empty 1-D array of positive eigenvalues of H")
    return lam


def _attack_gain(attack, K, n):
    if attack is None:
        return None
    check_type("attack", attack, GainAttack)
    mask = attack.target_mask(n)
    if not mask.all():
        raise ValueError(
            "attack: the mode-dependent certificate needs every follower attacked "
            "(targets=None); an attack on a subset couples the modes of H — use "
            "triggering.certify(..., multipliers='per_vehicle') or a full 2N×2N P"
        )
    return _attacked_gain(attack, K)


def _open_unit(name: str, value, *, allow_none: bool = False):
    """``value`` in the open interval ``(0, 1)`` (``None`` allowed with ``allow_none``)."""
    return check_real(
        name, value, low=0.0, high=1.0, low_open=True, high_open=True, allow_none=allow_none
    )


def _symmetric_modes(topology: Topology, where: str) -> np.ndarray:
    """Ascending real eigenvalues of a symmetric ``H``; :class:`NotSupportedError` otherwise.

    The mode-dependent certificate is block diagonal in an *orthonormal* eigenbasis of ``H``;
    a non-symmetric ``H`` (a directed topology, e.g. predecessor following) has none, and
    reading its eigenvalues as if it had one certifies the wrong closed loop.
    """
    check_type("topology", topology, Topology)
    if topology.directed:
        Hs = topology.H_sparse
        asym = abs(Hs - Hs.T)
        if asym.nnz and asym.max() != 0:
            raise NotSupportedError(
                f"{where}: topology is directed and its H is not symmetric; the "
                "mode-dependent certificate is block diagonal only in the orthonormal "
                "eigenbasis of a symmetric H (a directed H is not normal: its eigenvalues "
                "do not describe the closed loop). Use an undirected topology, or "
                "graph_certificates.closed_loop_certificate for the decay of a directed one"
            )
        H = np.asarray(topology.H, dtype=float)
        return np.sort(np.linalg.eigvalsh(0.5 * (H + H.T)))
    return np.sort(np.asarray(topology.eigenvalues, dtype=float))
