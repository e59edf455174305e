r"""The gain-modification attack of eq. (20). Conventions: :mod:`platoon_design.attacks`."""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from .. import _serial
from .._checks import check_int, check_real

__all__ = ["GainAttack"]


@dataclass(frozen=True)
class GainAttack:
    """A gain-modification attack on ``k_v`` (eq. (20)).

    Give exactly one of ``attacked_kv`` (the modified gain) or ``gain_offset`` (``g̃_v``).
    With neither, the attack is the paper's ``k_v = 3.25``.

    Parameters
    ----------
    attacked_kv : float, optional
        The value ``k_v`` takes while attacked.
    gain_offset : float, optional
        Added to ``k_v`` while attacked.
    targets : iterable of int, optional
        Attacked followers (labels 1..N); ``None`` means every follower.

    Examples
    --------
    >>> import numpy as np
    >>> GainAttack(attacked_kv=3.25).attacked_gain(np.array([[0.2, 2.5]]))
    array([[0.2 , 3.25]])
    >>> GainAttack(gain_offset=0.5, targets=[2, 3]).target_mask(4)
    array([False,  True,  True, False])
    """

    attacked_kv: float | None = None
    gain_offset: float | None = None
    targets: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.attacked_kv is not None and self.gain_offset is not None:
            raise ValueError("give attacked_kv or gain_offset, not both")
        if self.attacked_kv is None and self.gain_offset is None:
            object.__setattr__(self, "attacked_kv", 3.25)
        object.__setattr__(
            self, "attacked_kv", check_real("attacked_kv", self.attacked_kv, allow_none=True)
        )
        object.__setattr__(
            self, "gain_offset", check_real("gain_offset", self.gain_offset, allow_none=True)
        )
        if self.targets is not None:
            if isinstance(self.targets, (str, bytes)) or not isinstance(self.targets, Iterable):
                raise TypeError(
                    "targets must be an iterable of follower labels, "
                    f"got {type(self.targets).__name__}"
                )
            t = []
            for v in self.targets:
                if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                    raise TypeError(f"targets must hold integer follower labels, got {v!r}")
                if v < 1:
                    raise ValueError(
                        f"targets must be followers 1..N (the leader 0 is never attacked), got {v}"
                    )
                t.append(int(v))
            object.__setattr__(self, "targets", tuple(sorted(set(t))))

    def attacked_gain(self, K) -> np.ndarray:
        """The modified gain ``K_g`` (shape (1, 2))."""
        K = np.asarray(K, dtype=float).reshape(1, 2).copy()
        if self.attacked_kv is not None:
            K[0, 1] = self.attacked_kv
        else:
            K[0, 1] += self.gain_offset
        return K

    def offset(self, K) -> float:
        """``g̃_v`` for the nominal gain ``K``."""
        return float(self.attacked_gain(K)[0, 1] - np.asarray(K, dtype=float).reshape(-1)[1])

    def target_mask(self, n: int) -> np.ndarray:
        """Boolean mask over followers ``1..n`` (index 0 = follower 1)."""
        n = check_int("n", n, low=1)
        mask = np.zeros(n, dtype=bool)
        if self.targets is None:
            mask[:] = True
            return mask
        bad = [v for v in self.targets if v > n]
        if bad:
            raise ValueError(
                f"targets name unknown vehicles {bad}: the platoon has followers 1..{n}"
            )
        mask[np.asarray(self.targets, dtype=int) - 1] = True
        return mask

    def to_dict(self) -> dict:
        return _serial.to_dict(self)

    @classmethod
    def from_dict(cls, data: dict) -> GainAttack:
        if not isinstance(data, Mapping):
            return _serial.from_dict(cls, data)  # the codec's typed error for a non-mapping
        data = dict(data)
        if data.get("attacked_kv") is not None:
            data["gain_offset"] = None  # attacked_kv wins, as the constructor requires one
        return _serial.from_dict(cls, data)
