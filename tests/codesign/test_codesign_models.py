"""co_design and the modal certificate on the ZOH, actuator-lag and general models (issue 20.2).

Every certificate returned is confirmed by an independent dense check written here: the full
closed loop ``F = [I⊗A − H⊗BK, −H⊗BK]`` with ``np.kron`` and the returned ``P`` and
multipliers (the S-procedure of the aggregated rule, which the per-vehicle rule (21) implies),
plus trajectories of :func:`simulate_general` along which ``V = δᵀPδ`` must shrink by
``1 − α`` on safe steps and grow by at most ``1 + γ`` on attacked ones. The closed-form
``σ*(λ)`` of the ``n×n`` blocks is compared with a brute-force frequency sweep.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.attacks import AttackSequence
from platoon_design.codesign import CoDesign, co_design
from platoon_design.errors import NotSupportedError, SerializationError
from platoon_design.simulation import StaticTrigger
from platoon_design.simulation.general import simulate_general
from platoon_design.triggering.modal import mode_sigma_limit

N = 3
#: the lag model written as a general continuous model: a' = (u − a)/τ, τ = 0.5
A3 = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -2.0]]
B3 = [[0.0], [0.0], [2.0]]
MODELS = {
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
    "general": lambda: PlatoonModel.from_continuous(A3, B3, 0.2),
}
CASES = [("zoh", True), ("lag", True), ("general", False)]


@pytest.fixture(scope="module")
def designs():
    top = Topology.bidirectional(N)
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, attacked in CASES:
            model = MODELS[name]()
            gd = design_gains(top, model)
            atk = GainAttack(gain_offset=0.3) if attacked else None
            d = co_design(
                top,
                model=model,
                attack=atk,
                objective="max_sigma",
                gain=gd.K,
                candidates=1,
                steps=40,
            )
            out[name] = (d, gd, atk)
    return out


def _dense_max_eig(d, model, Kx, rate, kap) -> float:
    """Largest eigenvalue (relative to the matrix's scale) of the dense S-procedure matrix
    ``FᵀPF − rate·diag(P, 0) + κσ(QᵀQ − EᵀE)`` in ``e = √σ ẽ`` (vehicle coordinates)."""
    H = np.asarray(d.topology.H, dtype=float)
    n, k = H.shape[0], model.n_states
    A, B = model.A, model.B
    P, s2 = d.certificate.P, d.sigma
    s = np.sqrt(s2)
    BK = np.kron(H, B @ Kx)
    Fd = np.kron(np.eye(n), A) - BK
    F = np.hstack([Fd, -s * BK])
    Ik = np.eye(k * n)
    Q = -np.kron(H, np.eye(k)) @ np.hstack([Ik, s * Ik])
    E = np.hstack([np.zeros((k * n, k * n)), Ik])
    Z = np.zeros_like(P)
    M = F.T @ P @ F - rate * np.block([[P, Z], [Z, Z]]) + kap * s2 * (Q.T @ Q - E.T @ E)
    M = 0.5 * (M + M.T)
    dg = 1.0 / np.sqrt(np.abs(np.diag(M)))
    return float(np.linalg.eigvalsh(dg[:, None] * M * dg[None, :])[-1])


@pytest.mark.parametrize("name,attacked", CASES)
def test_certificate_holds_on_the_dense_closed_loop(designs, name, attacked):
    d, gd, _ = designs[name]
    model = MODELS[name]()
    k = model.n_states
    assert d.K.shape == (1, k) and np.array_equal(d.K, gd.K)
    assert d.certificate.P_modes.shape == (N, k, k) and d.certificate.P.shape == (k * N, k * N)
    assert np.linalg.eigvalsh(d.certificate.P)[0] > 0
    assert d.sigma > 0 and 0 < d.alpha < 1
    c = d.certificate
    assert _dense_max_eig(d, model, d.K, 1.0 - d.alpha, c.tau_decay) < 1e-7
    # co_design's own re-check: the worst admissible e found for sampled δ reaches the exact
    # supremum of V⁺/V for this P (its search works for n×n blocks), below 1 − α
    rc = d.recheck
    assert rc["dense_check"] == 1.0
    assert rc["sampled_decay_ratio"] == pytest.approx(rc["worst_decay_ratio"], rel=1e-8)
    assert rc["worst_decay_ratio"] <= (1.0 - d.alpha) * (1 + 1e-9)
    # a rate 1 % better than claimed is refuted by the same check (it can fail)
    assert _dense_max_eig(d, model, d.K, 1.0 - 1.01 * d.alpha, c.tau_decay) > 0
    if attacked:
        Kg = d.K.copy()
        Kg[0, 1] += 0.3  # the attack overwrites k_v = K[0, 1] only
        assert np.allclose(c.Kg, Kg) and d.attacked_kv == pytest.approx(Kg[0, 1])
        assert _dense_max_eig(d, model, Kg, 1.0 + d.gamma, c.tau_growth) < 1e-7
        assert _dense_max_eig(d, model, Kg, 1.0 + 0.99 * d.gamma, c.tau_growth) > 0
        assert d.budget == pytest.approx(
            np.log(1 / (1 - d.alpha)) / (np.log(1 / (1 - d.alpha)) + np.log1p(d.gamma))
        )
    else:
        assert d.gamma is None and d.attacked_kv is None


@pytest.mark.parametrize("name,attacked", CASES)
def test_trajectories_stay_inside_the_certified_envelope(designs, name, attacked):
    d, gd, atk = designs[name]
    steps = 80
    rng = np.random.default_rng(3)
    x0 = np.zeros((N + 1, gd.model.n_states))
    x0[0, 1] = 12.0
    x0[1:, 0] = -20.0 * np.arange(1, N + 1)
    x0[1:, 1] = 12.0
    x0[1:] += rng.normal(0.0, 2.0, (N, gd.model.n_states))
    attack = None
    if attacked:
        seq = AttackSequence.from_mask(np.arange(steps) % 5 == 2, sampling_time=0.2)
        attack = (seq, atk)
    r = simulate_general(
        d.topology, gd, trigger=StaticTrigger(d.sigma), attack=attack, steps=steps, initial_state=x0
    )
    delta = r.tracking_errors.reshape(steps + 1, -1)
    V = np.einsum("ta,ab,tb->t", delta, d.certificate.P, delta)
    ratio = V[1:] / V[:-1]
    hit = r.attacked.any(axis=1) if attacked else np.zeros(steps, dtype=bool)
    bound = np.where(hit, 1.0 + (d.gamma or 0.0), 1.0 - d.alpha)
    assert np.all(ratio <= bound * (1 + 1e-9)), float((ratio / bound).max())
    assert r.triggers[1:].mean() < 1.0  # the rule saved broadcasts
    assert hit.any() == attacked


@pytest.mark.parametrize("name", ["lag", "general"])
def test_mode_sigma_limit_matches_a_brute_force_sweep(designs, name):
    d, gd, _ = designs[name]
    model = gd.model
    lam = np.sort(np.asarray(d.topology.eigenvalues, dtype=float))
    A, BK = model.A, model.B @ d.K
    k = A.shape[0]
    w = np.linspace(0.0, np.pi, 20001)
    ref = []
    for lj in lam:
        Al = A - lj * BK
        z = np.exp(1j * w)[:, None, None]
        G = lj * (np.eye(k) - np.linalg.inv(z * np.eye(k) - Al) @ (lj * BK))
        ref.append(1.0 / np.linalg.svd(G, compute_uv=False)[:, 0].max() ** 2)
    got = mode_sigma_limit(d.K, lam, model=model)
    assert np.allclose(got, ref, rtol=1e-6)
    # a gain that destabilises some modes: σ* = 0 exactly there (ρ by numpy eigenvalues)
    K5 = 5.0 * d.K
    rho = [np.abs(np.linalg.eigvals(A - lj * model.B @ K5)).max() for lj in lam]
    s5 = mode_sigma_limit(K5, lam, model=model)
    assert any(r >= 1 for r in rho) and np.all((s5 == 0) == (np.array(rho) >= 1))
    assert d.sigma <= got.min() * (1 + 1e-6)  # the LMI never certifies beyond the closed form


def test_general_model_equal_to_the_lag_model_gets_the_same_certificate(designs):
    lag, gen = designs["lag"][0], designs["general"][0]
    assert np.allclose(MODELS["lag"]().A, MODELS["general"]().A, atol=1e-12)
    assert gen.sigma == pytest.approx(lag.sigma, rel=1e-6)
    assert gen.gain_decay == pytest.approx(lag.gain_decay, rel=1e-6)  # σ = 0, no attack in both


def test_json_round_trip_and_a_forged_certificate_is_refused(designs):
    d = designs["lag"][0]
    data = json.loads(json.dumps(d.to_dict()))
    back = CoDesign.from_dict(data)
    assert back == d and back.K.shape == (1, 3)
    assert "K=[" in repr(back) and f"{d.K[0, 2]:.4g}" in repr(back)
    forged = json.loads(json.dumps(d.to_dict()))
    forged["certificate"]["alpha"] *= 1.5
    forged["alpha"] = forged["certificate"]["alpha"]
    with pytest.raises(SerializationError, match="re-check refutes"):
        CoDesign.from_dict(forged)
    short = json.loads(json.dumps(d.to_dict()))
    short["K"] = [d.K[0, :2].tolist()]
    with pytest.raises(SerializationError, match="K"):
        CoDesign.from_dict(short)


def test_gain_grid_of_a_lag_model_contains_the_designed_gain():
    top = Topology.bidirectional(N)
    model = MODELS["lag"]()
    K0 = design_gains(top, model).K
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = co_design(
            top, model=model, attack=None, objective="max_sigma", grid=3, candidates=1, steps=40
        )
    assert d.K.shape == (1, 3) and d.search["screened"] >= 1
    s_win = mode_sigma_limit(d.K, top.eigenvalues, model=model).min()
    s_k0 = mode_sigma_limit(K0, top.eigenvalues, model=model).min()
    assert s_win >= s_k0 * (1 - 1e-9)  # max_sigma ranks by the closed form; K0 is a candidate
    assert _dense_max_eig(d, model, d.K, 1.0 - d.alpha, d.certificate.tau_decay) < 1e-7


def test_partial_attacks_take_the_graph_weighted_route():
    # issue 20.3: a partial attack takes the dense per-vehicle route (its certificates are
    # tested in test_codesign_directed.py); a gain that is no design_gains candidate of it
    # is refused by name there, not certified with the modal blocks
    model = MODELS["lag"]()
    top = Topology.bidirectional(N)
    with pytest.raises(NotSupportedError, match="gain= only as a selection"):
        co_design(
            top, model=model, attack=GainAttack(targets=(1,)), objective="max_sigma",
            gain=[[0.3, 1.2, 0.1]],
        )  # fmt: skip
    with pytest.raises(ValueError, match=r"\(1, 3\)"):
        co_design(top, model=model, attack=None, objective="max_sigma", gain=[[0.3, 1.2]])
