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
    """Re-check a :class:`~platoon_design.synthesis.GainDesign` read from JSON.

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
    from .graph_certificates import verify_closed_loop
    from .stability import _as_gain, spectral_radius, stability_region, verify_certificate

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


def triggering_design(td) -> None:
    """Re-check a :class:`~platoon_design.triggering.TriggeringDesign` read from JSON.

    Its gain design was re-checked when it was read. A ``certificate="lmi"`` design must be
    ``sound`` and its S-procedure certificate (``P``, the multipliers, ``σ``, ``α``, ``γ``, the
    budget) must pass :func:`platoon_design.triggering.certificates.recheck` at every
    eigenvalue of ``H`` (for the dynamic rule with its ``ρ, ϑ, θ`` band); the paper's figures
    (``certificate="paper"``) are no certificate and must say so (``sound = False``).

    Parameters
    ----------
    td : TriggeringDesign

    Raises
    ------
    SerializationError
        A check fails (the message names the field).
    """
    from .triggering.certificates import Certificate, recheck

    name = "TriggeringDesign"
    if td.certificate == "paper":
        if td.sound:
            raise _fail(
                name, "sound", "the paper's figures are no certificate (sound must be false)"
            )
        return
    if td.certificate != "lmi":
        raise _fail(name, "certificate", f"expected 'lmi' or 'paper', got {td.certificate!r}")
    if not td.sound:
        raise _fail(name, "sound", "an 'lmi' design is a certificate (sound must be true)")
    if td.scheme not in ("static", "dynamic"):
        raise _fail(name, "scheme", f"expected 'static' or 'dynamic', got {td.scheme!r}")
    for key in ("sigma", "alpha"):
        v = getattr(td, key)
        if v is None or not math.isfinite(v):
            raise _fail(name, key, f"{v!r} is not a finite number")
    if td.multipliers_decay is None:
        raise _fail(name, "multipliers_decay", "missing: the certificate needs its multipliers")
    if td.attack is not None and td.gamma is not None and td.multipliers_growth is None:
        raise _fail(name, "multipliers_growth", "missing: the growth certificate needs them")
    if (td.attack is None) != (td.gamma is None):
        raise _fail(name, "gamma", "a growth rate belongs with an attack, and only with one")
    dyn = {}
    if td.scheme == "dynamic":
        dyn = {"rho": td.rho, "vartheta": td.vartheta, "theta": td.theta}
        if any(v is None or not math.isfinite(v) for v in dyn.values()):
            raise _fail(name, "rho", "the dynamic rule needs finite rho, vartheta and theta")
    try:
        c = Certificate(
            sigma=td.sigma,
            scheme=td.scheme,
            multipliers=td.multipliers,
            alpha=td.alpha,
            gamma=td.gamma,
            budget=td.budget,
            P=td.P,
            multipliers_decay=td.multipliers_decay,
            multipliers_growth=td.multipliers_growth,
            mu_weight=None if td.scheme == "static" else 1.0,
        )
        out = recheck(c, td.gain_design, td.attack, **dyn)
    except (TypeError, ValueError) as exc:
        raise _fail(name, "P", f"the certificate cannot be re-checked: {exc}", exc) from exc
    if out["holds"]:
        return
    if not out["rates_ok"]:
        field = "alpha" if not 0 < td.alpha < 1 else "gamma"
        raise _fail(name, field, "rates outside 0 < alpha < 1, gamma > -1")
    if not out["budget_ok"]:
        raise _fail(name, "budget", f"{td.budget!r} exceeds the bound of alpha and gamma")
    if not out["P_min_eig"] > 0:
        raise _fail(name, "P", "not positive definite")
    if not out["multipliers_ok"]:
        raise _fail(name, "multipliers_decay", "multipliers negative or outside their band")
    which = "alpha" if not out["decay_max_eig"] < 0 else "gamma"
    raise _fail(
        name,
        which,
        "the S-procedure LMI with the stored P and multipliers fails "
        f"(decay max eig {out['decay_max_eig']:.3e}, growth max eig "
        f"{out.get('growth_max_eig', float('nan')):.3e}; both must be < 0)",
    )


def _same(cls: str, field: str, stored, recomputed) -> None:
    """A stored figure must be its recomputation (``None`` with ``None``)."""
    if stored is None or recomputed is None:
        if stored is not recomputed:
            raise _fail(cls, field, f"stored {stored!r}, recomputed {recomputed!r}")
        return
    if not _close(float(stored), float(recomputed)):
        raise _fail(cls, field, f"stored {stored!r}, recomputed {recomputed!r}")


def co_design(cd) -> None:
    """Re-check a :class:`~platoon_design.codesign.CoDesign` read from JSON.

    The static modal certificate is re-checked as :func:`~platoon_design.codesign.co_design`
    does (:func:`~platoon_design.triggering.modal.recheck_modal` on the full closed loop of
    the stored topology and model, :func:`~platoon_design.triggering.modal.recheck.recheck_failures`
    empty); its gain must be the design's ``K`` (and ``attacked_kv`` its attacked gain); the
    design's ``sigma``, ``alpha``, ``gamma``, ``budget`` must be the certificate's (for the
    dynamic rule those of :func:`~platoon_design.triggering.modal.dynamic_certificate`
    recomputed from the static one); ``gain_decay`` must not exceed ``1 − ρ²`` (the exact
    supremum at ``σ = 0`` with a mode-dependent ``P``, ``ρ`` the spectral radius of the closed
    loop); ``covered`` must be ``budget > required_budget``.

    Parameters
    ----------
    cd : CoDesign

    Raises
    ------
    SerializationError
        A check fails (the message names the field).
    """
    from .errors import PlatoonDesignError
    from .model import PlatoonModel
    from .stability import spectral_radius
    from .triggering.modal import dynamic_certificate, recheck_modal
    from .triggering.modal.recheck import recheck_failures

    name = "CoDesign"
    model = cd.model if cd.model is not None else PlatoonModel()
    cert, top = cd.certificate, cd.topology
    K = np.asarray(cd.K, dtype=float)
    if K.shape != (1, 2) or not np.array_equal(np.asarray(cert.K, dtype=float).reshape(K.shape), K):
        raise _fail(name, "K", "not the gain of the stored certificate")
    if (cd.attacked_kv is None) != (cert.Kg is None):
        raise _fail(name, "attacked_kv", "an attacked gain goes with an attacked certificate")
    if cd.attacked_kv is not None:
        _same(name, "attacked_kv", cd.attacked_kv, np.asarray(cert.Kg).ravel()[1])
    try:
        rc = recheck_modal(cert, top, model=model, samples=200, rng=0)
    except (PlatoonDesignError, ValueError, TypeError) as exc:
        raise _fail(name, "certificate", f"cannot be re-checked: {exc}", exc) from exc
    bad = recheck_failures(rc)
    if bad:
        raise _fail(name, "certificate", f"the numpy re-check refutes it: {bad}")
    _same(name, "sigma", cd.sigma, cert.sigma)
    if cd.scheme == "static":
        if cd.dynamic is not None:
            raise _fail(name, "dynamic", "a static design has no dynamic certificate")
        figures = cert
    elif cd.scheme == "dynamic":
        d = cd.dynamic
        if d is None:
            raise _fail(name, "dynamic", "missing: the dynamic rule needs its certificate")
        try:
            again = dynamic_certificate(
                d.static, rho=d.rho, vartheta=d.vartheta, theta=d.theta, model=model
            )
        except (PlatoonDesignError, ValueError, TypeError) as exc:
            raise _fail(name, "dynamic", f"does not hold: {exc}", exc) from exc
        if d.static.to_dict() != cert.to_dict():
            raise _fail(name, "dynamic", "built on another static certificate")
        for attr in ("sigma", "alpha", "gamma", "budget"):
            _same(name, f"dynamic.{attr}", getattr(d, attr), getattr(again, attr))
        if not np.allclose(d.P, again.P, rtol=_RTOL, atol=0.0):
            raise _fail(name, "dynamic.P", "not the recomputed (ϑσ)·P of the static certificate")
        figures = again
    else:
        raise _fail(name, "scheme", f"expected 'static' or 'dynamic', got {cd.scheme!r}")
    for attr in ("alpha", "gamma", "budget"):
        _same(name, attr, getattr(cd, attr), getattr(figures, attr))
    rho = spectral_radius(top, model, K)
    limit = 1.0 - rho * rho
    if not (math.isfinite(cd.gain_decay) and cd.gain_decay <= limit + 1e-9 * max(1.0, limit)):
        raise _fail(
            name,
            "gain_decay",
            f"{cd.gain_decay!r} exceeds 1 − ρ² = {limit:.6g} (ρ = {rho:.6g}, spectral radius)",
        )
    if cd.required_budget is not None:
        covered = cd.budget is not None and cd.budget > cd.required_budget
        if cd.covered is not covered:
            raise _fail(name, "covered", f"{cd.covered!r}, but budget > required is {covered}")
