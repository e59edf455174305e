"""The numpy re-check of a CoDesign read from JSON (issue 23): :mod:`platoon_design._recheck`
states the rule; this module sits with the result it re-checks so that imports point down."""

from __future__ import annotations

import math

import numpy as np

from .._recheck import _RTOL, _fail, _same

__all__ = ["co_design", "episode"]


def episode(cd) -> None:
    """Re-check a :class:`~platoon_design.codesign.CoDesign`'s episode certificate (numpy).

    It must be of the design's ``sigma``, gain ``K``, attacked gain, model and the distinct
    eigenvalues of its topology, for the required class, with ``period_decay`` its own
    (its construction already recomputed every edge's contraction and refused a factor
    ``≥ 1``). Raises :class:`~platoon_design.errors.SerializationError` naming the field.
    """
    from ..model import PlatoonModel
    from ._episode import _distinct

    name = "CoDesign"
    ep = cd.episode
    if ep is None:
        if cd.period_decay is not None:
            raise _fail(name, "period_decay", "a certified decay per period needs its episode")
        return
    model = cd.model if cd.model is not None else PlatoonModel()
    _same(name, "episode.sigma", ep.sigma, cd.sigma)
    if cd.period_decay is None:
        raise _fail(name, "period_decay", "missing: the episode certificate's decay per period")
    _same(name, "period_decay", cd.period_decay, ep.period_decay)
    K = np.asarray(cd.K, dtype=float).reshape(1, -1)
    if not np.array_equal(np.asarray(ep.K).reshape(K.shape), K):
        raise _fail(name, "episode.K", "not the design's gain")
    if cd.attacked_kv is None:
        raise _fail(name, "episode", "an episode certificate needs an attack")
    Kg = K.copy()
    Kg[0, 1] = cd.attacked_kv
    if not np.allclose(np.asarray(ep.Kg).reshape(Kg.shape), Kg, rtol=_RTOL, atol=0.0):
        raise _fail(name, "episode.Kg", "not the design's attacked gain")
    if not (np.array_equal(ep.A, model.A) and np.array_equal(ep.B, model.B)):
        raise _fail(name, "episode", "not of the design's vehicle model")
    lam = _distinct(cd.topology.eigenvalues)
    if ep.lambdas.shape != lam.shape or not np.allclose(ep.lambdas, lam, rtol=1e-9, atol=1e-12):
        raise _fail(name, "episode.lambdas", "not the distinct eigenvalues of the topology's H")
    rc = cd.required_class
    if not (isinstance(rc, dict) and "max_attack" in rc):
        raise _fail(name, "episode", "an episode certificate needs a required dwell class")
    if (ep.max_attack, ep.min_gap) != (int(rc["max_attack"]), int(rc["min_gap"])):
        raise _fail(
            name,
            "episode",
            f"certifies D({ep.max_attack}, {ep.min_gap}), not the required "
            f"D({rc['max_attack']}, {rc['min_gap']})",
        )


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
    from ..errors import PlatoonDesignError
    from ..gains.stability import spectral_radius
    from ..model import PlatoonModel
    from ..triggering.modal import dynamic_certificate, recheck_modal
    from ..triggering.modal.recheck import recheck_failures

    name = "CoDesign"
    model = cd.model if cd.model is not None else PlatoonModel()
    cert, top = cd.certificate, cd.topology
    K = np.asarray(cd.K, dtype=float)
    if K.shape != (1, model.n_states) or not np.array_equal(
        np.asarray(cert.K, dtype=float).reshape(K.shape), K
    ):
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
        covered = cd.episode is not None or (
            cd.budget is not None and cd.budget > cd.required_budget
        )
        if cd.covered is not covered:
            raise _fail(name, "covered", f"{cd.covered!r}, but budget > required is {covered}")
