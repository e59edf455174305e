"""Issue 20.2: the N-independent chain certificate of a predecessor string (PF, PLF).

The whole-string S-procedure matrix is rebuilt here by an independent sparse assembly
(Kronecker products of the scaled ``H̃ = SHS⁻¹``, ``S = diag(ε^{pos})``, in the ``[δ; e]``
ordering, then permuted to one vehicle after the other) and its negative definiteness is
decided by a banded **Cholesky** factorisation of ``−DMD`` (LAPACK ``pbtrf``), not by the
banded eigensolver the library uses. At ``N = 8`` the same matrix is dense and compared
eigenvalue for eigenvalue with the library's banded value, and the chain certificate is
compared with the dense per-vehicle route of :mod:`platoon_design.triggering.sprocedure`.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains, lmi
from platoon_design.errors import ResourceLimitError, SerializationError
from platoon_design.triggering import TriggeringDesign, design_triggering
from platoon_design.triggering import chain as _chain
from platoon_design.triggering.certificates import _certify, recheck

KV = 3.25


def _gd(top, model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(top, model)


def _string_matrix(gd, P, kappa, sigma, rate, *, attacked: bool, e_free: bool):
    """The whole string's S-procedure matrix (sparse), vehicle after vehicle."""
    top, model = gd.topology, gd.model
    A, B, K = np.asarray(model.A), np.asarray(model.B), np.array(gd.K, dtype=float)
    if attacked:
        K[0, 1] = KV
    n, N = A.shape[0], top.n
    eps = gd.weighting.epsilon
    pos = np.arange(N)  # PF/PLF: natural labels are a topological order
    Hc = sp.coo_matrix(top.H)  # H̃_ij = ε^{pos_i − pos_j} H_ij (no ε^{±2N} formed)
    Ht = sp.csr_matrix((Hc.data * eps ** (pos[Hc.row] - pos[Hc.col]), (Hc.row, Hc.col)))
    I_N, I_n = sp.identity(N), sp.identity(n)
    BK = B @ K
    Jd = sp.kron(I_N, A) - sp.kron(Ht, BK)
    Je = -sp.kron(Ht, BK)
    Q = sp.kron(Ht, I_n)
    Pb = sp.kron(I_N, P)
    kap = sp.kron(sp.diags(np.broadcast_to(kappa, (N,))), I_n)
    if e_free:
        M = Jd.T @ Pb @ Jd - rate * Pb
        return sp.csr_matrix(M)
    J = sp.hstack([Jd, Je])
    QQ = sp.hstack([Q, Q])
    Z = sp.csr_matrix((n * N, n * N))
    M = J.T @ Pb @ J + sigma * (QQ.T @ kap @ QQ)
    M = M - sp.bmat([[rate * Pb, Z], [Z, kap]])
    # [δ_1..δ_N, e_1..e_N] -> [(δ_1, e_1), …, (δ_N, e_N)]
    perm = np.arange(2 * n * N).reshape(2, N, n).transpose(1, 0, 2).ravel()
    return sp.csr_matrix(M)[perm][:, perm]


def _negative_definite(M) -> bool:
    """Banded Cholesky of ``−DMD`` (``D = diag(|M_ii|^-1/2)``): succeeds iff ``M ≺ 0``."""
    d = np.abs(M.diagonal())
    D = sp.diags(1.0 / np.sqrt(d))
    M = sp.csr_matrix(D @ M @ D)
    dim = M.shape[0]
    bw = int(max(abs(r - c) for r, c in zip(*M.nonzero(), strict=True)))
    band = np.zeros((bw + 1, dim))
    for k in range(bw + 1):
        band[k, : dim - k] = -M.diagonal(-k)
    try:
        sla.cholesky_banded(band, lower=True)
    except np.linalg.LinAlgError:
        return False
    return True


def _check_design(d, *, attacked: bool):
    gd, e_free = d.gain_design, d.scheme == "static" and d.sigma == 0
    args = (gd, d.P, d.multipliers_decay, d.sigma)
    assert _negative_definite(_string_matrix(*args, 1 - d.alpha, attacked=False, e_free=e_free))
    # static: a rate 1 % beyond the certified one fails with the same P, κ (the check bites;
    # the dynamic rule's α is capped by its multiplier band, not by this matrix)
    assert d.scheme == "dynamic" or not _negative_definite(
        _string_matrix(*args, 1 - d.alpha * 1.01 - 1e-3, attacked=False, e_free=e_free)
    )
    if attacked:
        gargs = (gd, d.P, d.multipliers_growth, d.sigma)
        assert _negative_definite(_string_matrix(*gargs, 1 + d.gamma, attacked=True, e_free=e_free))


# ---------------------------------------------------------------------------- N = 1000
@pytest.fixture(scope="module")
def pf_euler():
    gd = _gd(Topology.predecessor_following(1000), PlatoonModel(0.2))
    return design_triggering(gd, sigma=0.0, attack=GainAttack(attacked_kv=KV))


@pytest.mark.parametrize(
    ("topology", "model", "kw"),
    [
        (None, None, None),  # the module's PF Euler design (static, σ = 0, attacked k_v)
        ("PF", PlatoonModel.actuator_lag(0.2, tau=0.5), {"sigma": 1e-4, "attack": None}),
        ("PLF", PlatoonModel.zoh_double_integrator(0.2), {"sigma": 0.0, "attack": None}),
        ("PF", PlatoonModel(0.2), {"scheme": "dynamic", "sigma": 1e-4, "attack": None}),
    ],
    ids=["PF-euler-static-attack", "PF-lag-static-sigma", "PLF-zoh-static", "PF-euler-dynamic"],
)
def test_string_of_1000_is_certified(pf_euler, topology, model, kw):
    if topology is None:
        d, attacked = pf_euler, True
    else:
        top = {"PF": Topology.predecessor_following, "PLF": Topology.predecessor_leader_following}
        d, attacked = design_triggering(_gd(top[topology](1000), model), **kw), False
    assert d.alpha > 0 and d.multipliers == "per_vehicle"
    assert d.margins["string_decay_max_eig"] < 0
    assert np.ptp(d.multipliers_decay) == 0 and d.multipliers_decay.shape == (1000,)
    _check_design(d, attacked=attacked)
    back = TriggeringDesign.from_dict(d.to_dict())  # the banded re-check on reading
    assert back.alpha == d.alpha


def test_forged_string_certificate_is_refused(pf_euler):
    d, att = pf_euler, GainAttack(attacked_kv=KV)
    gd = d.gain_design
    lim = d.margins["alpha_spectral_bound"]
    assert recheck(_as_cert(d), gd, att)["holds"]
    forged_a = dataclasses.replace(d, alpha=0.5 * (d.alpha + lim))  # inside the spectral limit
    forged_P = dataclasses.replace(d, P=np.diag([1.0, 3.0]) @ d.P @ np.diag([1.0, 3.0]))
    forged_g = dataclasses.replace(d, gamma=d.gamma - 0.05, budget=None)
    for forged, field in ((forged_a, "alpha"), (forged_P, "alpha"), (forged_g, "gamma")):
        assert not recheck(_as_cert(forged), gd, att)["holds"]
        with pytest.raises(SerializationError, match=field):
            TriggeringDesign.from_dict(forged.to_dict())


def _as_cert(d):
    from platoon_design.triggering.certificates import Certificate

    return Certificate(
        sigma=d.sigma,
        scheme=d.scheme,
        multipliers=d.multipliers,
        alpha=d.alpha,
        gamma=d.gamma,
        budget=d.budget,
        P=d.P,
        multipliers_decay=d.multipliers_decay,
        multipliers_growth=d.multipliers_growth,
    )


# ---------------------------------------------------------------------------- N = 8
KW = {
    "scheme": "static",
    "multipliers": "per_vehicle",
    "objective": "max_decay",
    "required_budget": None,
    "rho": None,
    "vartheta": None,
    "theta": None,
    "solver": "CLARABEL",
    "tol": 1e-4,
    "warm": True,
}


@pytest.mark.parametrize("sigma", [0.0, 1e-4])
def test_chain_against_dense_route_at_8(sigma):
    gd = _gd(Topology.predecessor_following(8), PlatoonModel(0.2))
    att = GainAttack(attacked_kv=KV) if sigma == 0 else None
    dense = _certify(gd, sigma=sigma, attack=att, chain=False, **KW)
    ch = _certify(gd, sigma=sigma, attack=att, chain=True, **KW)
    assert 0 < ch.alpha <= dense.alpha
    assert ch.alpha > 0.9 * dense.alpha
    assert "string_decay_max_eig" in ch.margins and "string_decay_max_eig" not in dense.margins
    for c in (dense, ch):  # both pass the dense per-vehicle re-check (N = 8: the dense route)
        assert recheck(c, gd, att)["holds"]
    e_free = sigma == 0
    for c in (dense, ch):  # the library's banded λ_max is the dense one of the matrix built here
        cases = [(c.multipliers_decay, 1 - c.alpha, False)]
        if att is not None:
            cases.append((c.multipliers_growth, 1 + c.gamma, True))
        for kap, rate, attacked in cases:
            M = _string_matrix(gd, c.P, kap, sigma, rate, attacked=attacked, e_free=e_free)
            gains = None
            if attacked:
                Kg = np.array(gd.K, dtype=float)
                Kg[0, 1] = KV
                gains = np.broadcast_to(Kg, (8, *Kg.shape))
            ours = _chain.string_max_eig(gd, c.P, kap, sigma, rate, gains=gains, e_free=e_free)
            Md = M.toarray()
            dd = 1.0 / np.sqrt(np.abs(np.diag(Md)))
            Md = dd[:, None] * Md * dd[None, :]
            ref = np.linalg.eigvalsh(Md)[-1] / np.abs(Md).sum(axis=1).max()
            assert ours == pytest.approx(ref, rel=3e-3)
            assert ref < 0 and lmi.rel_max_eig(M.toarray()) < 0


def test_other_directed_graphs_keep_the_limit():
    gd = _gd(Topology.two_predecessor_following(100), PlatoonModel(0.2))
    assert _chain.string_rows(gd) is None
    with pytest.raises(ResourceLimitError, match=r"topology:.*n\*N <= 96"):
        design_triggering(gd, sigma=0.0)


def test_chain_lmi_telescopes_for_every_length():
    """The argument itself: the solver's point (P̃, τ, R) satisfies the chain and head LMIs
    with a storage R ⪰ 0, and then the whole string's matrix is negative definite at every N
    (dense, N = 1, 2, 5, 40) with the same P, κ — no re-solve per N."""
    from platoon_design.triggering.sprocedure import _T_FEAS

    gd = _gd(Topology.predecessor_leader_following(40), PlatoonModel(0.2))
    fam = _chain._ChainFamily(gd, None, "per_vehicle", "static", None, None, None, "CLARABEL")
    spar = fam.sigma_params(1e-4)
    stats = {"num_solves": 0, "failures": 0, "inaccurate": 0, "solve_time": 0.0}
    sol = fam.solve(False, spar, 0.05, None, stats)
    assert sol["t"] > _T_FEAS
    R = sol["R"]["nom"]
    assert np.linalg.eigvalsh(R)[0] >= -1e-9 * np.abs(R).max()
    alpha, _, _ = fam.certified_rates(sol, spar)
    assert alpha >= 0.05 * (1 - 1e-6)
    P = fam.L.T @ sol["P"] @ fam.L
    kap = sol["tau"]["nom"][0] / 1e-4
    for N in (1, 2, 5, 40):
        gN = _gd(Topology.predecessor_leader_following(N), PlatoonModel(0.2))
        gN = dataclasses.replace(gN, K=gd.K, P=gd.P, weighting=gd.weighting)
        M = _string_matrix(gN, P, kap, 1e-4, 1 - 0.05, attacked=False, e_free=False)
        assert np.linalg.eigvalsh(M.toarray())[-1] < 0
