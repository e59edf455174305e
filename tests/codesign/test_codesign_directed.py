"""Issue 20.3: co_design on directed topologies (PF, PLF, TPF, TPLF) and under partial attacks.

The route certifies design_gains candidates with the graph-weighted per-vehicle S-procedure
of design_triggering and returns a DirectedCoDesign. Each certificate is confirmed here by
an independent dense check written in this file (the full closed loop built vehicle by
vehicle in the original coordinates, V = δᵀ(Π ⊗ P)δ with the returned P and multipliers,
Jacobi-scaled eigenvalues) and by sampled one-step trajectories inside the trigger set.
N = 3 keeps the solves inside the test-time budget (each is a bisection of dense LMIs).
"""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.codesign import CoDesign, DirectedCoDesign, co_design
from platoon_design.errors import (
    InfeasibleDesignError,
    NotSupportedError,
    ResourceLimitError,
    SerializationError,
)
from platoon_design.mitigation import BandwidthLimits

N = 3
CASES = {
    # (topology, model, attack): the four directed families, the three models, none/full/partial
    "pf-euler-full": (
        lambda: Topology.predecessor_following(N),
        lambda: PlatoonModel(0.2),
        GainAttack(),
    ),
    "tplf-lag-none": (
        lambda: Topology.two_predecessor_leader_following(N),
        lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
        None,
    ),
    "plf-zoh-partial": (
        lambda: Topology.predecessor_leader_following(N),
        lambda: PlatoonModel.zoh_double_integrator(0.2),
        GainAttack(targets=(2,)),
    ),
    "tpf-euler-none": (
        lambda: Topology.two_predecessor_following(N),
        lambda: PlatoonModel(0.2),
        None,
    ),
}


@pytest.fixture(scope="module")
def designs():
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # solver accuracy notes are not the point here
        for name, (top, model, attack) in CASES.items():
            out[name] = co_design(
                top(), model=model(), attack=attack, objective="max_sigma", candidates=1, steps=60
            )
    return out


def _closed_loop(top, model, K, attack, attacked):
    """``F`` (nN × 2nN) of δ⁺ = Fζ, built vehicle by vehicle: u_i = K_i q̂_i,
    q̂_i = −Σ_j H_ij(δ_j + e_j)."""
    A, B = np.asarray(model.A), np.asarray(model.B)
    n, H = A.shape[0], np.asarray(top.H, dtype=float)
    Ki = [np.asarray(K, dtype=float).reshape(1, n) for _ in range(top.n)]
    if attacked:
        mask = attack.target_mask(top.n)
        for i in range(top.n):
            if mask[i]:
                Ki[i] = Ki[i].copy()
                Ki[i][0, 1] = attack.attacked_kv  # the velocity gain overwritten
    F = np.zeros((n * top.n, 2 * n * top.n))
    for i in range(top.n):
        r = slice(n * i, n * i + n)
        F[r, r] += A
        for j in range(top.n):
            for off in (0, n * top.n):  # δ_j and e_j enter q̂_i alike
                F[r, off + n * j : off + n * j + n] -= H[i, j] * (B @ Ki[i])
    return F


def _dense_lmi(d: DirectedCoDesign, attacked: bool) -> float:
    """Largest eigenvalue of the S-procedure LMI in the original coordinates (Jacobi scaled)."""
    td, model, top = d.design, d.model, d.topology
    n, Nf = model.n_states, top.n
    F = _closed_loop(top, model, d.K, d.attack, attacked)
    Pi = td.graph_weights
    Wv = np.kron(Pi, td.P)
    rate = 1 + d.gamma if attacked else 1 - d.alpha
    kap = td.multipliers_growth if attacked else td.multipliers_decay
    tau = td.multiplier_weights * np.asarray(kap, dtype=float)
    M = F.T @ Wv @ F
    M[: n * Nf, : n * Nf] -= rate * Wv
    H = np.asarray(top.H, dtype=float)
    for i in range(Nf):
        G = np.zeros((n, 2 * n * Nf))  # q̂_i (up to sign)
        for j in range(Nf):
            G[:, n * j : n * j + n] = H[i, j] * np.eye(n)
            G[:, n * Nf + n * j : n * Nf + n * j + n] = H[i, j] * np.eye(n)
        E = np.zeros((n, 2 * n * Nf))
        E[:, n * Nf + n * i : n * Nf + n * i + n] = np.eye(n)
        M += tau[i] * (d.sigma * G.T @ G - E.T @ E)
    if d.sigma == 0:  # e = 0 in the trigger set: the δ block alone
        M = M[: n * Nf, : n * Nf]
    s = 1 / np.sqrt(np.maximum(np.abs(np.diag(M)), 1e-300))
    return float(np.linalg.eigvalsh(0.5 * (M + M.T) * np.outer(s, s))[-1])


def _sampled_worst(d: DirectedCoDesign, attacked: bool, samples: int = 400) -> float:
    """Largest V(δ⁺)/V(δ) over random ζ in the trigger set ``|e_i|² ≤ σ|q̂_i|²``."""
    td, model, top = d.design, d.model, d.topology
    n, Nf = model.n_states, top.n
    F = _closed_loop(top, model, d.K, d.attack, attacked)
    Wv = np.kron(td.graph_weights, td.P)
    Hn = np.kron(np.asarray(top.H, dtype=float), np.eye(n))
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(samples):
        delta = rng.standard_normal(n * Nf) * np.repeat(rng.uniform(0.1, 1, Nf), n)
        u = rng.standard_normal(n * Nf)
        t = np.sqrt(d.sigma) * float(np.linalg.norm(Hn @ delta))
        for _ in range(60):  # the largest scale on this direction that stays in the set
            e = t * u / np.linalg.norm(u)
            q = (Hn @ (delta + e)).reshape(Nf, n)
            if np.all((e.reshape(Nf, n) ** 2).sum(1) <= d.sigma * (q**2).sum(1)):
                break
            t *= 0.7
        else:
            e = np.zeros_like(u)
        nxt = F @ np.concatenate([delta, e])
        worst = max(worst, float(nxt @ Wv @ nxt) / float(delta @ Wv @ delta))
    return worst


@pytest.mark.parametrize("name", list(CASES))
def test_certificate_confirmed_by_an_independent_dense_check(designs, name):
    d = designs[name]
    _, _, attack = CASES[name]
    assert isinstance(d, DirectedCoDesign) and d.recheck["holds"]
    assert d.sigma > 0 and 0 < d.alpha < 1
    assert _dense_lmi(d, attacked=False) < 1e-9
    assert _sampled_worst(d, attacked=False) <= (1 - d.alpha) * (1 + 1e-9)
    if attack is not None:
        assert _dense_lmi(d, attacked=True) < 1e-9
        assert _sampled_worst(d, attacked=True) <= (1 + d.gamma) * (1 + 1e-9)
    else:
        assert d.gamma is None and d.budget is None
    # the gain is design_gains' on this directed topology; the trigger ranks in simulation
    assert d.search["winner"] == "riccati" and np.isfinite(d.broadcasts["no_attack"])


def test_forged_rates_fail_the_dense_check(designs):
    """The mutants the dense check must kill: a larger α, a smaller γ, a forged P."""
    d = designs["pf-euler-full"]
    td = d.design
    for forged in (
        dataclasses.replace(td, alpha=min(0.99, 50 * td.alpha + 0.01)),
        dataclasses.replace(td, gamma=td.gamma * 0.2 - 0.01, budget=None),
        dataclasses.replace(td, P=td.P * np.array([[1.0, -1.0], [-1.0, 1.0]])),
    ):
        fields = {"alpha": forged.alpha, "gamma": forged.gamma, "budget": forged.budget}
        with pytest.raises(InfeasibleDesignError, match="re-check"):
            dataclasses.replace(d, design=forged, **fields)
        # the test's own dense check agrees that these do not hold
        f = dataclasses.replace(d, design=td)  # a valid copy ...
        object.__setattr__(f, "design", forged)  # ... carrying the forgery, unchecked
        for k, v in fields.items():
            object.__setattr__(f, k, v)
        assert max(_dense_lmi(f, False), _dense_lmi(f, True)) > 0


def test_json_round_trip_and_forged_json(designs):
    d = designs["plf-zoh-partial"]
    data = json.loads(json.dumps(d.to_dict()))
    back = CoDesign.from_dict(data)  # the CoDesign reader dispatches on "kind"
    assert isinstance(back, DirectedCoDesign) and back == d
    assert back.recheck["holds"] and "graph-weighted" in repr(back)
    bad = json.loads(json.dumps(d.to_dict()))
    bad["alpha"] = bad["design"]["alpha"] = 0.5
    with pytest.raises(SerializationError):
        CoDesign.from_dict(bad)
    moved = json.loads(json.dumps(d.to_dict()))  # the certificate moved to another topology
    moved["topology"] = Topology.predecessor_following(N).to_dict()
    with pytest.raises(SerializationError, match="another topology"):
        DirectedCoDesign.from_dict(moved)


def test_size_limit_and_options_the_route_does_not_take():
    lag = PlatoonModel.actuator_lag(0.2, tau=0.5)
    with pytest.raises(ResourceLimitError, match=r"n·N = 99 > 96"):
        co_design(Topology.predecessor_following(33), model=lag, attack=None, objective="max_sigma")
    pf = Topology.predecessor_following(N)
    with pytest.raises(NotSupportedError, match="scheme='dynamic'"):
        co_design(pf, attack=None, scheme="dynamic")
    with pytest.raises(NotSupportedError, match="give a Topology"):
        co_design(BandwidthLimits(3), n=3, attack=GainAttack(targets=(1,)))
    with pytest.raises(NotSupportedError, match="gain= only as a selection"):
        co_design(pf, attack=None, objective="max_sigma", gain=[[0.3, 1.2]])
