"""Argument readers shared by the modal certificates (gain, model, eigenvalues, attack)."""

from __future__ import annotations

import numpy as np

from ..._checks import check_real, check_type
from ...attacks import GainAttack
from ...model import PlatoonModel
from ...synthesis import GainDesign

#: Decision threshold on the LMI margin.
_T_FEAS = 1e-9


def _gain(K) -> np.ndarray:
    if isinstance(K, GainDesign):
        return np.asarray(K.K, dtype=float).reshape(1, 2)
    K = np.asarray(K, dtype=float)
    if K.size != 2 or not np.all(np.isfinite(K)):
        raise ValueError(f"K must be a finite gain [k_p, k_v] (2 numbers), got shape {K.shape}")
    return K.reshape(1, 2)


def _model(model, K) -> PlatoonModel:
    if isinstance(K, GainDesign) and model is None:
        return K.model
    if model is None:
        return PlatoonModel()
    return check_type("model", model, PlatoonModel)


def _lams(lambdas) -> np.ndarray:
    lam = np.atleast_1d(np.asarray(lambdas, dtype=float))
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
    return attack.attacked_gain(K)


def _open_unit(name: str, value, *, allow_none: bool = False):
    """``value`` in the open interval ``(0, 1)`` (``None`` allowed with ``allow_none``)."""
    return check_real(
        name, value, low=0.0, high=1.0, low_open=True, high_open=True, allow_none=allow_none
    )
