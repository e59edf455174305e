"""Certificates read from JSON are re-checked, never trusted (issue 23).

A result that carries a certificate (a gain with its Lyapunov matrix and decay rate, a trigger
threshold with its S-procedure multipliers, ...) is built in memory only after the solver's
answer passed a numpy re-check. A result read back by ``from_dict`` has no such history: its
numbers may have been edited. The functions here repeat the same numpy re-check on the loaded
numbers and raise :class:`~platoon_design.errors.SerializationError` (a ``ValueError``) naming
the field that does not hold, so a forged file never becomes a certified result.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InfeasibleDesignError, SerializationError

__all__ = ["gain_design"]

# The re-checks of the results above the gain design live with them (imports point down):
# platoon_design.triggering._recheck (TriggeringDesign), platoon_design.codesign._recheck
# (CoDesign); they share _fail, _close and _same from here.

#: Relative agreement asked of a stored figure and its recomputation (the same operations on
#: the same floats give the same result; this only absorbs a different BLAS).
_RTOL = 1e-9


def _close(stored: float, recomputed: float) -> bool:
    if math.isinf(stored) or math.isinf(recomputed):
        return stored == recomputed
    return abs(stored - recomputed) <= _RTOL * max(1.0, abs(recomputed))


def _fail(cls: str, field: str, why: str, exc: Exception | None = None) -> SerializationError:
    err = SerializationError(
        f"{cls}.from_dict: field {field!r}: {why}; the stored certificate does not hold, so the "
        "data is refused (edited or corrupted)"
    )
    if exc is not None:
        err.__cause__ = exc
    return err


def gain_design(gd) -> None:
    """Re-check a :class:`~platoon_design.gains.synthesis.GainDesign` read from JSON.

    The checks of the design routes, on the stored numbers: ``K`` has the model's shape,
    ``P`` is symmetric positive definite, the stored ``spectral_radius`` is ``ρ(I ⊗ A − H ⊗ BK)``
    recomputed and is ``< 1``, the decay certificate holds at the stored ``decay_rate`` (the
    paper's LMI at ``λ_min``, ``λ_max`` for the paper's model on an undirected graph, the
    graph-weighted ``Jᵀ(Π ⊗ P)J ⪯ (1 − α)(Π ⊗ P)`` on the full closed loop otherwise, also at
    ``k_v + attack_margin`` when a margin is claimed), and the stored stability region is
    recomputed.

    Parameters
    ----------
    gd : GainDesign

    Raises
    ------
    SerializationError
        A check fails (the message names the field).
    """
    from .gains.graph_certificates import verify_closed_loop
    from .gains.stability import _as_gain, spectral_radius, stability_region, verify_certificate

    name = "GainDesign"
    topo, model = gd.topology, gd.model
    try:
        K = _as_gain(gd.K, model)
    except ValueError as exc:
        raise _fail(name, "K", str(exc), exc) from exc
    P = np.asarray(gd.P, dtype=float)
    n = model.n_states
    if P.shape != (n, n) or not np.all(np.isfinite(P)):
        raise _fail(name, "P", f"expected a finite ({n}, {n}) matrix, got shape {P.shape}")
    if not np.array_equal(P, P.T):
        raise _fail(name, "P", "not symmetric")
    if not np.linalg.eigvalsh(P)[0] > 0:
        raise _fail(name, "P", "not positive definite")
    alpha = gd.decay_rate
    if not (math.isfinite(alpha) and 0.0 < alpha < 1.0):
        raise _fail(name, "decay_rate", f"{alpha!r} is not in (0, 1)")
    rho = spectral_radius(topo, model, K)
    if not rho < 1.0:
        raise _fail(name, "K", f"the closed loop is not stable (spectral radius {rho:.6g} >= 1)")
    if not _close(gd.spectral_radius, rho):
        raise _fail(
            name,
            "spectral_radius",
            f"stored {gd.spectral_radius!r}, recomputed {rho!r} from K, the topology and model",
        )
    g = gd.attack_margin
    if not math.isfinite(g):
        raise _fail(name, "attack_margin", f"{g!r} is not finite")
    offsets = (0.0, g) if g else (0.0,)
    paper = not topo.directed and model.is_paper_model
    try:
        if paper:
            verify_certificate(topo, model, K, P, alpha * (1 - 1e-9), gain_offsets=offsets)
        else:
            w = gd.weighting
            if w is None:
                raise _fail(
                    name,
                    "weighting",
                    "missing: a directed topology or a model other than the paper's is "
                    "certified by a graph weighting",
                )
            for rate in sorted({alpha, w.decay_rate}):
                for off in offsets:
                    verify_closed_loop(
                        topo, model, K, P, w, decay_rate=rate * (1 - 1e-9), gain_offset=off
                    )
    except InfeasibleDesignError as exc:
        raise _fail(name, "decay_rate", f"the certificate with P and K fails: {exc}", exc) from exc
    region = stability_region(topo, model, float(K[0, 0]), gain=K)
    stored = gd.stability_region
    for attr in ("kp", "kv_low", "kv_high", "lambda_max", "sampling_time"):
        if not _close(getattr(stored, attr), getattr(region, attr)):
            raise _fail(
                name,
                "stability_region",
                f"{attr} stored {getattr(stored, attr)!r}, recomputed {getattr(region, attr)!r}",
            )


def _same(cls: str, field: str, stored, recomputed) -> None:
    """A stored figure must be its recomputation (``None`` with ``None``)."""
    if stored is None or recomputed is None:
        if stored is not recomputed:
            raise _fail(cls, field, f"stored {stored!r}, recomputed {recomputed!r}")
        return
    if not _close(float(stored), float(recomputed)):
        raise _fail(cls, field, f"stored {stored!r}, recomputed {recomputed!r}")
