"""Issue 20.2: ``design_triggering`` on directed topologies (PF, PLF, TPF, TPLF, random
digraphs with a spanning tree from the leader) × Euler, ZOH and lag models.

Every returned certificate is confirmed by an independent dense check written here: the
full closed loop with the returned ``Π ⊗ P`` (``λ_max(Jᵀ(Π⊗P)J, Π⊗P) ≤ 1 − α``), the
per-vehicle S-procedure inequality with the returned multipliers (static and dynamic rule,
decay and growth), and a triggered trajectory simulated with the threshold
(``V(t+1) ≤ (1 − α)V(t)`` on safe steps, ``≤ (1 + γ)V(t)`` on attacked ones). A forged
``P``, a forged rate and a certificate moved to another directed ``H`` must be refused.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.errors import (
    NotSupportedError,
    ResourceLimitError,
    SerializationError,
)
from platoon_design.triggering import TriggeringDesign, design_triggering

MODELS = {
    "euler": lambda: PlatoonModel(0.2),
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
}
TOPS = {
    "PF": Topology.predecessor_following,
    "PLF": Topology.predecessor_leader_following,
    "TPF": Topology.two_predecessor_following,
    "TPLF": Topology.two_predecessor_leader_following,
}
ATTACK = GainAttack(attacked_kv=3.25)
DYN = {"rho": 0.1, "vartheta": 0.6, "theta": 90.0, "mu0": 1e-3}


def _gd(top, model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(top, model)


def _relabelled_pf(n: int, perm) -> Topology:
    """PF whose follower ``k`` (in chain order) carries the label ``perm[k - 1]``."""
    lab = [0, *perm]
    return Topology.from_edges(n, [(lab[k], lab[k + 1]) for k in range(n)], directed=True)


def _random_digraph(n: int, rng, *, extra: int, cycle: bool = False) -> Topology:
    """A spanning tree from the leader (each follower hears an earlier vertex of a random
    order) plus ``extra`` random follower links (they may close cycles)."""
    order = rng.permutation(np.arange(1, n + 1))
    edges = set()
    for k, v in enumerate(order):
        edges.add((int(([0, *order.tolist()])[rng.integers(0, k + 1)]), int(v)))
    if cycle:  # a 2-cycle between two followers
        a, b = (int(x) for x in order[-2:])
        edges |= {(a, b), (b, a)}
    while extra:
        i, j = (int(x) for x in rng.choice(np.arange(1, n + 1), 2, replace=False))
        if (i, j) not in edges:
            edges.add((i, j))
            extra -= 1
    return Topology.from_edges(n, sorted(edges), directed=True)


# ---------------------------------------------------------------------------- the dense check
def _scaling(Pi):
    """``s`` with ``diag(s)`` a congruence that keeps a diagonal ``Π`` (ε^{2j}) well scaled."""
    if np.count_nonzero(Pi - np.diag(np.diag(Pi))) == 0:
        return 1.0 / np.sqrt(np.diag(Pi))
    return np.ones(Pi.shape[0])


def _gains(td, mask_att):
    gd = td.gain_design
    K = gd.K
    Kg = K.copy()
    Kg[0, 1] = 3.25
    return [Kg if a else K for a in mask_att]


def _dense_check(td, attack, scheme):
    """λ_max of the closed-loop decrease and of the S-procedure LMI, written from scratch."""
    gd = td.gain_design
    top, model = gd.topology, gd.model
    A, B = model.A, model.B
    n, nx = top.n, A.shape[0]
    H, Pi, P = top.H, td.graph_weights, td.P
    assert np.allclose(Pi, Pi.T) and np.linalg.eigvalsh(Pi)[0] > 0
    assert np.linalg.eigvalsh(P)[0] > 0
    w = td.multiplier_weights
    s = np.kron(_scaling(Pi), np.ones(nx))
    W = np.kron(Pi, P)
    HI = np.kron(H, np.eye(nx))
    sig = td.sigma
    out = {}
    phases = [("decay", np.zeros(n, bool), 1.0 - td.alpha, td.multipliers_decay)]
    if attack is not None:
        phases.append(("growth", np.ones(n, bool), 1.0 + td.gamma, td.multipliers_growth))
    for name, mask, rate, kt in phases:
        Kb = np.zeros((n, n * nx))
        for i, Ki in enumerate(_gains(td, mask)):
            Kb[i, i * nx : (i + 1) * nx] = Ki[0]
        BKH = np.kron(np.eye(n), B) @ Kb @ HI
        J = np.kron(np.eye(n), A) - BKH
        # e = 0: λ_max(Jᵀ W J, W) with δ = S δ̃ (S = diag(s)): V = δ̃ᵀ(SWS)δ̃, δ̃⁺ = S⁻¹JSδ̃
        Sd = np.diag(s)
        Wt = Sd @ W @ Sd
        R = np.linalg.cholesky(0.5 * (Wt + Wt.T)).T
        Jt = (J * s[None, :]) / s[:, None]
        lam = float(np.linalg.norm(R @ Jt @ np.linalg.inv(R), 2) ** 2)
        out[name + "_closed_loop"] = lam - rate  # must be <= 0
        kap = w * np.asarray(kt, dtype=float)
        assert kap.shape == (n,) and np.all(kap >= 0)
        if scheme == "dynamic":
            lo = DYN["vartheta"]
            hi = DYN["vartheta"] + DYN["theta"] * (
                DYN["rho"] - td.alpha if name == "decay" else DYN["rho"] + td.gamma
            )
            assert np.all(kt >= lo * (1 - 1e-9)) and np.all(kt <= hi * (1 + 1e-9))
        Kap = np.kron(np.diag(kap), np.eye(nx))
        F = np.hstack([J, -BKH])
        G = -np.hstack([HI, HI])
        Z = np.zeros_like(W)
        M = F.T @ W @ F - rate * np.block([[W, Z], [Z, Z]])
        M += sig * G.T @ Kap @ G - np.block([[Z, Z], [Z, Kap]])
        S2 = np.diag(np.concatenate([s, s]))
        Mt = S2 @ M @ S2
        Mt = 0.5 * (Mt + Mt.T)
        if scheme == "static" and sig == 0.0:  # e ≡ 0: the δ block decides
            Mt = Mt[: n * nx, : n * nx]
        ev = np.linalg.eigvalsh(Mt)
        out[name + "_sprocedure"] = float(ev[-1] / max(1.0, np.abs(ev).max()))
    return out


def _trajectory(td, attack, scheme, rng, steps=150):
    """Simulate the triggered loop; return the worst ratio V(t+1) / (rate·V(t))."""
    gd = td.gain_design
    top, model = gd.topology, gd.model
    A, B = model.A, model.B
    n, nx = top.n, A.shape[0]
    HI = np.kron(top.H, np.eye(nx))
    Pi, P, w, sig = td.graph_weights, td.P, td.multiplier_weights, td.sigma
    s = _scaling(Pi)
    # the state in scaled coordinates too (δ_i = s_i δ̃_i keeps every vehicle's V-share O(1))
    delta = np.kron(s, np.ones(nx)) * rng.standard_normal(n * nx)
    xhat = delta + 0.05 * np.kron(s, np.ones(nx)) * rng.standard_normal(n * nx)
    mu = np.full(n, DYN["mu0"]) * s**2 if scheme == "dynamic" else np.zeros(n)
    attacked = rng.random(steps) < (0.3 if attack is not None else 0.0)
    W = np.kron(Pi, P)
    worst, broadcasts = 0.0, 0
    for t in range(steps):
        for _ in range(n + 1):  # broadcasts until every follower satisfies its rule
            e = xhat - delta
            q = -(HI @ xhat)  # q̂ = −(H ⊗ I)(δ + e)
            en = (e.reshape(n, nx) ** 2).sum(1)
            qn = (q.reshape(n, nx) ** 2).sum(1)
            if scheme == "static":
                viol = en > sig * qn
            else:
                viol = DYN["theta"] * (en - sig * qn) > mu
            if not viol.any():
                break
            idx = np.repeat(viol, nx)
            xhat[idx] = delta[idx]
            broadcasts += int(viol.sum())
        V0 = delta @ W @ delta + w @ mu
        Ks = _gains(td, np.full(n, bool(attacked[t])))
        u = np.array([Ks[i] @ q[i * nx : (i + 1) * nx] for i in range(n)]).ravel()
        delta = np.kron(np.eye(n), A) @ delta + np.kron(np.eye(n), B) @ u
        if scheme == "dynamic":
            mu = (1 - DYN["rho"]) * mu + DYN["vartheta"] * (sig * qn - en)
        V1 = delta @ W @ delta + w @ mu
        rate = (1.0 + td.gamma) if attacked[t] else (1.0 - td.alpha)
        worst = max(worst, V1 / (rate * V0))
    return worst, broadcasts


def _confirm(td, attack, scheme, seed=0):
    chk = _dense_check(td, attack, scheme)
    for k, v in chk.items():
        assert v <= 1e-9, (k, v, td)
    worst, _ = _trajectory(td, attack, scheme, np.random.default_rng(seed))
    assert worst <= 1.0 + 1e-9, (worst, td)
    return chk


# ---------------------------------------------------------------------------- the grid
CASES = [  # (topology, N, model, scheme, sigma, attack)
    ("PF", 5, "euler", "static", 1e-4, ATTACK),
    ("PLF", 5, "zoh", "static", 1e-4, ATTACK),
    ("TPF", 5, "lag", "static", 0.0, ATTACK),
    ("TPLF", 5, "euler", "dynamic", 1e-4, ATTACK),
    ("TPLF", 10, "lag", "static", 0.0, ATTACK),
    ("PF", 30, "zoh", "static", 0.0, ATTACK),
]


@pytest.mark.parametrize(
    ("tname", "n", "mname", "scheme", "sigma", "attack"),
    CASES,
    ids=[f"{c[0]}{c[1]}-{c[2]}-{c[3]}" for c in CASES],
)
def test_directed_certificate_confirmed(tname, n, mname, scheme, sigma, attack):
    gd = _gd(TOPS[tname](n), MODELS[mname]())
    kw = {k: DYN[k] for k in DYN} if scheme == "dynamic" else {}
    td = design_triggering(gd, scheme=scheme, sigma=sigma, attack=attack, tol=1e-2, **kw)
    assert td.multipliers == "per_vehicle" and td.sound and td.alpha > 0
    _confirm(td, attack, scheme)
    back = TriggeringDesign.from_dict(td.to_dict())
    assert back.alpha == td.alpha and np.array_equal(back.P, td.P)


def test_largest_sigma_on_pf_is_confirmed():
    """objective='max_sigma' (the default) on PF, N = 4: a positive σ, confirmed."""
    gd = _gd(TOPS["PF"](4), MODELS["euler"]())
    td = design_triggering(gd, attack=None, tol=1e-3)
    assert td.objective == "max_sigma" and td.sigma > 0
    _confirm(td, None, "static")


def test_random_digraphs_and_relabelling():
    """Random digraphs with a spanning tree from the leader (one acyclic with random labels,
    one with a cycle), and PF with permuted labels certifying PF's rate."""
    rng = np.random.default_rng(7)
    acyc = _random_digraph(6, rng, extra=0)
    cyc = _random_digraph(4, rng, extra=1, cycle=True)
    assert acyc.directed and acyc.topological_order is not None
    assert cyc.topological_order is None
    for top, mname, sigma in ((acyc, "lag", 0.0), (cyc, "zoh", 1e-5)):
        td = design_triggering(_gd(top, MODELS[mname]()), sigma=sigma, attack=ATTACK, tol=1e-2)
        _confirm(td, ATTACK, "static", seed=3)
    nat = design_triggering(_gd(TOPS["PF"](4), MODELS["euler"]()), sigma=0.0, attack=None)
    perm = design_triggering(
        _gd(_relabelled_pf(4, [3, 1, 4, 2]), MODELS["euler"]()), sigma=0.0, attack=None
    )
    _confirm(perm, None, "static")
    assert perm.alpha == pytest.approx(nat.alpha, rel=1e-5)


# ---------------------------------------------------------------------------- refusals, forgeries
def test_directed_refusals_are_typed():
    gd = _gd(TOPS["PF"](3), MODELS["euler"]())
    with pytest.raises(NotSupportedError, match=r"aggregated.*symmetric H"):
        design_triggering(gd, sigma=0.0, multipliers="aggregated")
    with pytest.raises(NotSupportedError, match=r"certificate='paper'.*directed"):
        design_triggering(gd, certificate="paper")
    big = _gd(TOPS["TPF"](1000), MODELS["euler"]())  # PF: the chain certificate (test_chain_*)
    with pytest.raises(ResourceLimitError, match=r"topology:.*n\*N <= 96"):
        design_triggering(big, sigma=0.0)


@pytest.fixture(scope="module")
def pf_design():
    gd = _gd(TOPS["PF"](3), MODELS["lag"]())  # the lag model with sigma > 0: the full e block
    td = design_triggering(gd, sigma=1e-5, attack=ATTACK, tol=1e-2)
    _confirm(td, ATTACK, "static")
    return td


def _forge(td, **changes):
    d = td.to_dict()
    d.update(changes)
    return d


def test_forged_directed_certificates_are_refused(pf_design):
    td = pf_design
    d = td.to_dict()
    assert TriggeringDesign.from_dict(d).alpha == td.alpha
    P = np.asarray(td.P)
    with pytest.raises(SerializationError, match="alpha"):  # forged rate
        TriggeringDesign.from_dict(_forge(td, alpha=min(0.99, 3 * td.alpha)))
    with pytest.raises(SerializationError, match="gamma"):  # forged growth
        TriggeringDesign.from_dict(_forge(td, gamma=0.5 * td.gamma - 0.5))
    forged_P = P.copy()
    forged_P[0, 0] *= 0.2  # still positive definite? then the LMI fails
    with pytest.raises(SerializationError):
        TriggeringDesign.from_dict(_forge(td, P=forged_P.tolist()))
    # the same certificate moved to another directed H (TPF: a second predecessor link)
    other = _gd(TOPS["TPF"](3), MODELS["lag"]())
    moved = dict(d, gain_design=other.to_dict())
    with pytest.raises(SerializationError):
        TriggeringDesign.from_dict(moved)
    # and the dense check written here refuses the forged rate as well
    import dataclasses

    bad = dataclasses.replace(td, alpha=min(0.99, 3 * td.alpha))
    assert max(_dense_check(bad, ATTACK, "static").values()) > 0
