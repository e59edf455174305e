"""Issue 20.2: ``design_triggering`` on every vehicle model, for undirected topologies.

For BD(5) and a random connected undirected graph (N = 6, fixed seed) × {ZOH T = 0.1,
actuator lag τ = 0.5 T = 0.1, a ``from_continuous`` damped double integrator} × {static,
dynamic} × {aggregated, per-vehicle multipliers} the returned certificate is confirmed by
checks written here, independent of the library's LMI code:

* the S-procedure matrix of the **dense** closed loop ``δ⁺ = (I⊗A − H⊗BK)δ − (H⊗BK)e``
  (attacked: ``K_g`` with the velocity gain ``K[0, 1]`` overwritten), built with ``np.kron``
  from the model's ``A``, ``B``, the gain and ``H``, with the returned ``P`` and multipliers:
  ``Fᵀ(I⊗P)F − r·diag(I⊗P, 0) + Σ_i κ_i(σG_iᵀG_i − E_iᵀE_i) ⪯ 0`` (numpy eigenvalues), for
  the dynamic rule with ``κ_i`` inside ``[ϑ, ϑ + θ(ρ − α)]`` (growth ``ρ + γ``);
* the hard limit of any one-step quadratic certificate, ``α ≤ 1 − ρ(F_δ)²`` with the dense
  spectral radius (so the rate is not vacuous in the other direction);
* trajectories of :func:`simulate_general` under the designed trigger (and an attack
  sequence): ``V = δᵀ(I⊗P)δ (+ Σμ_i)`` decreases by ``1 − α`` on every safe step and grows by
  at most ``1 + γ`` on every attacked one, while the trigger holds broadcasts back.

A forged ``P`` or rate is refused: by the JSON re-check (``TriggeringDesign.from_dict``), and
inside the design when the exact rates are tampered with (the numpy re-check raises).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, _support, design_gains
from platoon_design.attacks import AttackSequence
from platoon_design.errors import InfeasibleDesignError, NotSupportedError, SerializationError
from platoon_design.simulation.general import simulate_general
from platoon_design.triggering import (
    PAPER_DYNAMIC,
    TriggeringDesign,
    certify,
    design_triggering,
    paper_vs_rigorous,
    recheck,
)
from platoon_design.triggering import sprocedure as _sp

T = 0.1
SIGMA = 1e-5
#: trigger thresholds: about 40 % of the smallest largest certified one of each topology's
#: designs (largest_sigma, aggregated: BD(5) 2.6e-5 (lag) to 1.2e-4; random6 4.0e-5 (lag) to
#: 1.7e-4)
SIGMAS = {"bd5": SIGMA, "random6": 1.5e-5}
DYN = {k: PAPER_DYNAMIC[k] for k in ("rho", "vartheta", "theta")}
#: an attack the lag model survives with a moderate growth rate (the default k_v = 3.25 is
#: far below the lag design's k_v ≈ 5.5 and makes the growth search slow)
ATTACK = GainAttack(gain_offset=-1.0)

MODELS = {
    "zoh": lambda: PlatoonModel.zoh_double_integrator(T),
    "lag": lambda: PlatoonModel.actuator_lag(T, tau=0.5),
    "continuous": lambda: PlatoonModel.from_continuous(
        [[0.0, 1.0], [0.0, -0.2]], [[0.0], [1.0]], T
    ),
}


def _random_connected(n: int, seed: int) -> Topology:
    """A random connected undirected graph: a random spanning tree of the followers, a few
    extra links and one to three followers pinned to the leader."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(np.arange(1, n + 1))
    edges = {
        (int(min(a, b)), int(max(a, b)))
        for a, b in ((order[k], order[rng.integers(k)]) for k in range(1, n))
    }
    for _ in range(n // 2):
        a, b = rng.choice(np.arange(1, n + 1), 2, replace=False)
        edges.add((int(min(a, b)), int(max(a, b))))
    for i in rng.choice(np.arange(1, n + 1), int(rng.integers(1, 4)), replace=False):
        edges.add((0, int(i)))
    return Topology.from_edges(n, sorted(edges))


TOPOLOGIES = {
    "bd5": lambda: Topology.bidirectional(5),
    "random6": lambda: _random_connected(6, 2026),
}


@pytest.fixture(scope="module")
def gains():
    out = {}
    for t, top in TOPOLOGIES.items():
        for m, model in MODELS.items():
            out[t, m] = design_gains(top(), model())
    return out


def _design(gd, scheme, multipliers, attack=ATTACK, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # solver accuracy notes: the certificate is re-checked
        return design_triggering(
            gd,
            scheme=scheme,
            sigma=kw.pop("sigma", SIGMA),
            attack=attack,
            multipliers=multipliers,
            **kw,
        )


# ---------------------------------------------------------------------------- the oracle
def _attacked(K: np.ndarray, attack: GainAttack) -> np.ndarray:
    """The velocity gain K[0, 1] overwritten or offset (written here from the definition)."""
    Kg = np.array(K, dtype=float)
    Kg[0, 1] = (
        attack.attacked_kv if attack.attacked_kv is not None else K[0, 1] + attack.gain_offset
    )
    return Kg


def _dense_F(model, H, Ks) -> tuple[np.ndarray, np.ndarray]:
    """``F_δ = I⊗A − (I⊗B)·blockdiag(K_i)·(H⊗I)`` and ``F_e = −(I⊗B)·blockdiag(K_i)·(H⊗I)``."""
    A, B = np.asarray(model.A), np.asarray(model.B)
    N, n = H.shape[0], A.shape[0]
    Kblk = np.zeros((N * B.shape[1], N * n))
    for i, Ki in enumerate(Ks):
        Kblk[i * B.shape[1] : (i + 1) * B.shape[1], i * n : (i + 1) * n] = Ki
    BKH = np.kron(np.eye(N), B) @ Kblk @ np.kron(H, np.eye(n))
    return np.kron(np.eye(N), A) - BKH, -BKH


def _dense_sprocedure(model, H, Ks, P, kappa, sigma, rate) -> np.ndarray:
    """The S-procedure matrix on ``ζ = [δ; e]`` (``q̂ = −(H⊗I)(δ + e)``), dense."""
    N, n = H.shape[0], P.shape[0]
    Fd, Fe = _dense_F(model, H, Ks)
    F = np.hstack([Fd, Fe])
    IP = np.kron(np.eye(N), P)
    Z = np.zeros_like(IP)
    G = -np.kron(H, np.eye(n)) @ np.hstack([np.eye(N * n), np.eye(N * n)])
    E = np.hstack([np.zeros((N * n, N * n)), np.eye(N * n)])
    D = np.diag(np.repeat(np.broadcast_to(np.asarray(kappa, float), (N,)), n))
    M = F.T @ IP @ F - rate * np.block([[IP, Z], [Z, Z]]) + sigma * G.T @ D @ G - E.T @ D @ E
    return 0.5 * (M + M.T)


def _max_eig_equilibrated(M: np.ndarray) -> float:
    """Largest eigenvalue of ``DMD`` with ``D = diag(1/√|M_ii|)`` (a congruence: same sign)."""
    d = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(M)), 1e-300))
    return float(np.linalg.eigvalsh(d[:, None] * M * d[None, :])[-1])


def _gains(gd, attack, phase):
    N = gd.topology.n
    K = np.asarray(gd.K)
    if phase == "nom":
        return [K] * N
    mask = attack.target_mask(N)
    return [_attacked(K, attack) if mask[i] else K for i in range(N)]


def _confirm(gd, d, attack, *, tight=True):
    """Every claim of ``d`` against the dense oracle (raises AssertionError when one fails).

    ``tight``: the rates are also the best ones ``(P, κ)`` certify (the design reports the
    exact rates of its ``P`` and multipliers, ``min(10⁻⁸, 10⁻³α)`` inside): a little further
    (``3·10⁻³`` relative plus ``2·10⁻⁸`` for ``α``, ``10⁻³`` for ``γ``) the dense matrix
    (or, for the dynamic rule, the multiplier band) fails. A certificate computed for the
    wrong closed loop (another attacked entry, another ``H``) is told apart this way even
    when it happens to hold.
    """
    H, P = gd.topology.H, np.asarray(d.P)
    assert P.shape == gd.model.A.shape
    assert np.linalg.eigvalsh(P)[0] > 0
    assert 0 < d.alpha < 1
    kd = np.asarray(d.multipliers_decay, float)
    assert np.all(kd >= 0)
    Md = _dense_sprocedure(gd.model, H, _gains(gd, attack, "nom"), P, kd, d.sigma, 1 - d.alpha)
    assert _max_eig_equilibrated(Md) < 0
    # not vacuous the other way: below the hard limit of any one-step certificate (e = 0)
    Fd, _ = _dense_F(gd.model, H, _gains(gd, attack, "nom"))
    rho = np.abs(np.linalg.eigvals(Fd)).max()
    assert d.alpha <= 1 - rho**2 + 1e-12
    if d.scheme == "dynamic":
        assert np.all(kd >= d.vartheta * (1 - 1e-9))
        assert np.all(kd <= (d.vartheta + d.theta * (d.rho - d.alpha)) * (1 + 1e-9))
    if tight:
        a2 = d.alpha * (1 + 3e-3) + 2e-8  # reported min(1e-8, 1e-3 α) inside the exact rate
        Md2 = _dense_sprocedure(gd.model, H, _gains(gd, attack, "nom"), P, kd, d.sigma, 1 - a2)
        band = d.scheme == "dynamic" and kd.max() > d.vartheta + d.theta * (d.rho - a2)
        assert _max_eig_equilibrated(Md2) > 0 or band, "alpha is not the rate of (P, kappa)"
    if attack is None:
        assert d.gamma is None
        return
    kg = np.asarray(d.multipliers_growth, float)
    assert np.all(kg >= 0)
    Mg = _dense_sprocedure(gd.model, H, _gains(gd, attack, "att"), P, kg, d.sigma, 1 + d.gamma)
    assert _max_eig_equilibrated(Mg) < 0
    Fg, _ = _dense_F(gd.model, H, _gains(gd, attack, "att"))
    assert 1 + d.gamma >= np.abs(np.linalg.eigvals(Fg)).max() ** 2 - 1e-12
    if d.scheme == "dynamic":
        assert np.all(kg <= (d.vartheta + d.theta * (d.rho + d.gamma)) * (1 + 1e-9))
    if tight:
        g2 = d.gamma - 1e-3 * max(1.0, abs(d.gamma))
        Mg2 = _dense_sprocedure(gd.model, H, _gains(gd, attack, "att"), P, kg, d.sigma, 1 + g2)
        band = d.scheme == "dynamic" and kg.max() > d.vartheta + d.theta * (d.rho + g2)
        assert _max_eig_equilibrated(Mg2) > 0 or band, "gamma is not the rate of (P, kappa)"
    a, g = -np.log1p(-d.alpha), np.log1p(d.gamma)
    assert d.budget <= (1.0 if a + g <= 0 else a / (a + g)) * (1 + 1e-12)


def _trajectory_rates(gd, d, attack, steps=120):
    """``V(t+1)/V(t)`` along a simulation under the designed trigger (and an attack sequence
    with three 10-step intervals when ``attack`` is given); the attacked-step mask."""
    seq = AttackSequence(((10, 20), (50, 60), (90, 100)), steps, sampling_time=T)
    res = simulate_general(
        gd.topology, gd, trigger=d, attack=None if attack is None else (seq, attack), steps=steps
    )
    delta = res.tracking_errors  # (steps+1, N, n)
    V = np.einsum("tia,ab,tib->t", delta, np.asarray(d.P), delta)
    if d.scheme == "dynamic":
        V = V + res.mu.sum(axis=1)
    attacked = res.attacked.any(axis=1)
    return V[1:] / V[:-1], attacked, res


# ---------------------------------------------------------------------------- the cases
CASES = [
    pytest.param(t, m, s, mult, id=f"{t}-{m}-{s}-{mult}")
    for t in TOPOLOGIES
    for m in MODELS
    for s in ("static", "dynamic")
    for mult in ("aggregated", "per_vehicle")
]


@pytest.mark.parametrize(("topo", "model", "scheme", "mult"), CASES)
def test_certificate_confirmed_by_dense_check_and_trajectories(gains, topo, model, scheme, mult):
    gd = gains[topo, model]
    # per-vehicle: the decay certificate, bisection tolerance 1e-3 (the per-vehicle LMI of the
    # 3-state lag model is one dense 36-row PSD cone on random6: 0.2-0.4 s per solve measured,
    # 26 solves at tol=1e-6, 13 at 1e-3; its growth search costs 10-20 s); aggregated: decay
    # and growth under the velocity-gain attack. Dynamic: the paper's rho, vartheta, theta, mu0.
    attack, kw = (ATTACK, {}) if mult == "aggregated" else (None, {"tol": 1e-3})
    d = _design(gd, scheme, mult, attack, sigma=SIGMAS[topo], **kw)
    assert d.sound and d.multipliers == mult and d.P.shape == gd.model.A.shape
    _confirm(gd, d, attack)
    ratio, attacked, res = _trajectory_rates(gd, d, attack)
    safe = ~attacked
    assert np.all(ratio[safe] <= (1 - d.alpha) * (1 + 1e-9)), ratio[safe].max()
    if attack is not None:
        assert attacked.sum() == 30
        assert np.all(ratio[attacked] <= (1 + d.gamma) * (1 + 1e-9)), ratio[attacked].max()
    # the trigger holds broadcasts back (e != 0 on those steps): the rule is exercised
    assert (~res.triggers[1:]).sum() >= 5


def test_default_design_is_largest_sigma_on_lag(gains):
    """The default objective (largest certified σ) on the lag model; confirmed densely, and a
    σ 5 % larger has no decay certificate with the same rule (the edge is the edge)."""
    gd = gains["bd5", "lag"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = design_triggering(gd, attack=None)
    assert d.objective == "max_sigma" and d.sigma > SIGMA
    _confirm(gd, d, None)
    with pytest.raises(InfeasibleDesignError):
        _design(gd, "static", "aggregated", None, sigma=1.05 * d.sigma)


def test_partial_attack_overwrites_one_velocity_gain(gains):
    """A partial attack (per-vehicle multipliers): the attacked follower's velocity gain only."""
    gd = gains["bd5", "zoh"]
    att = GainAttack(gain_offset=-1.0, targets=(2,))
    d = _design(gd, "static", "auto", att)
    assert d.multipliers == "per_vehicle"
    _confirm(gd, d, att)
    Kg = _attacked(np.asarray(gd.K), att)
    assert Kg[0, 0] == gd.K[0, 0] and Kg[0, 1] == gd.K[0, 1] - 1.0
    ratio, attacked, res = _trajectory_rates(gd, d, att)
    assert np.array_equal(res.attacked.any(axis=0), att.target_mask(5))  # follower 2 only
    assert attacked.sum() == 30
    assert np.all(ratio[~attacked] <= (1 - d.alpha) * (1 + 1e-9))
    assert np.all(ratio[attacked] <= (1 + d.gamma) * (1 + 1e-9))


def test_two_input_model_decay_only():
    """``from_matrices`` with two inputs (K is 2×3): the decay certificate holds densely and
    along a trajectory; an attack is refused by name (no single velocity gain)."""
    lag = PlatoonModel.actuator_lag(T, tau=0.5)
    B2 = np.hstack([np.asarray(lag.B), [[0.0], [0.05], [0.0]]])
    gd = design_gains(Topology.bidirectional(4), PlatoonModel.from_matrices(lag.A, B2, T))
    assert gd.K.shape == (2, 3)
    d = _design(gd, "static", "aggregated", None)
    _confirm(gd, d, None)
    ratio, _, res = _trajectory_rates(gd, d, None)
    # (this gain's predictor error outgrows the threshold at once: every vehicle broadcasts
    # every step, even at the largest certified sigma 2.1e-4 — measured)
    assert np.all(ratio <= (1 - d.alpha) * (1 + 1e-9)) and res.triggers.all()
    with pytest.raises(NotSupportedError, match=r"attack: .*2 inputs"):
        _design(gd, "static", "aggregated", ATTACK)


def test_lag_attack_keeps_position_and_acceleration_gains():
    K = np.array([[1.0, 5.5, 2.5]])
    Kg = _sp._attacked_gain(GainAttack(attacked_kv=3.25), K)
    assert np.array_equal(Kg, [[1.0, 3.25, 2.5]])
    assert np.array_equal(_sp._attacked_gain(GainAttack(gain_offset=0.5), K), [[1.0, 6.0, 2.5]])
    with pytest.raises(ValueError, match="K"):
        _sp._attacked_gain(GainAttack(), np.array([[1.0]]))


# ---------------------------------------------------------------------------- forgeries
@pytest.fixture(scope="module")
def lag_designs(gains):
    gd = gains["bd5", "lag"]
    return {s: _design(gd, s, "aggregated") for s in ("static", "dynamic")}


@pytest.mark.parametrize("scheme", ["static", "dynamic"])
def test_json_round_trip_and_forgeries_refused(lag_designs, gains, scheme):
    d = lag_designs[scheme]
    text = json.dumps(d.to_dict())
    back = TriggeringDesign.from_dict(json.loads(text))
    assert np.array_equal(back.P, d.P) and back.alpha == d.alpha and back.gamma == d.gamma
    assert "TriggeringDesign(" in repr(d)
    forged = {
        "alpha": dataclasses.replace(d, alpha=min(0.999, d.alpha * 1.01)),
        "gamma": dataclasses.replace(d, gamma=d.gamma * 0.99),
        "P": dataclasses.replace(d, P=d.P + 0.05 * np.abs(d.P).max() * np.diag([1.0, -1.0, 0.5])),
    }
    gd = gains["bd5", "lag"]
    _confirm(gd, back, ATTACK)
    for f in forged.values():
        with pytest.raises(AssertionError):
            _confirm(gd, f, ATTACK)  # the oracle sees the forgery too
        with pytest.raises(SerializationError):
            TriggeringDesign.from_dict(json.loads(json.dumps(f.to_dict())))


@pytest.mark.parametrize("model", ["zoh", "lag"])
def test_a_failed_recheck_raises_inside_the_design(gains, monkeypatch, model):
    """Exact rates tampered with after the solve: the numpy re-check of the design raises."""
    gd = gains["bd5", model]
    real = _sp._Family.certified_rates

    def inflated(self, sol, sp):  # the searches see the true rates, the final re-check not
        a, g, info = real(self, sol, sp)
        if sys._getframe(1).f_code.co_name != "_finish":
            return a, g, info
        return a * 1.05 + 1e-3, (None if g is None else g * 0.9), info

    monkeypatch.setattr(_sp._Family, "certified_rates", inflated)
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        _design(gd, "static", "aggregated", ATTACK)


def test_paper_certificate_refused_for_other_models(gains):
    with pytest.raises(NotSupportedError, match=r"certificate='paper'.*Euler"):
        design_triggering(gains["bd5", "zoh"], certificate="paper")
    with pytest.raises(NotSupportedError, match=r"paper_vs_rigorous.*Euler"):
        paper_vs_rigorous(gains["bd5", "lag"])


def test_certify_runs_on_a_directed_topology():
    """Issue 20.2: the public certificate function accepts a directed H (PF): the
    graph-weighted per-vehicle certificate re-checks, a forged rate does not (the dense
    confirmation is tests/triggering/test_directed_acceptance.py)."""
    gd = design_gains(Topology.predecessor_following(3), MODELS["lag"]())
    assert _support.cell("design_triggering", "acyclic directed", "lag", "none").supported
    c = certify(gd, sigma=1e-6, multipliers="auto", tol=1e-2)
    assert c.multipliers == "per_vehicle" and recheck(c, gd)["holds"]
    assert not recheck(dataclasses.replace(c, alpha=min(0.99, 2 * c.alpha)), gd)["holds"]
