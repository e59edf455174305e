"""Issue 20.2: ``attack_tolerance`` (dwell) on directed topologies and two-state non-Euler
models, each certificate confirmed by a dense check written here.

A directed ``H`` takes the full form (node matrices on the whole ``2N``-state error system,
valid for any ``H``). The check rebuilds the safe and attacked maps from ``A, B, K, H``,
recomputes every edge's ``λ_max(M_eᵀP_{q'}M_e, P_q)`` with ``scipy.linalg.eigh`` and walks
random paths of the automaton (each path is an admissible schedule of the certified
class), checking that the node function contracts along every edge. The n-state models
(lag, 3-state ``from_continuous``) are checked in ``test_models.py``.
"""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import GainAttack, PlatoonModel, Topology, _support, design_gains
from platoon_design.attacks import AttackSequence
from platoon_design.errors import NotSupportedError, SerializationError
from platoon_design.tolerance import ToleranceResult, attack_tolerance

ATTACK = GainAttack(attacked_kv=3.25)


def _gd(top, model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(top, model)


def _maps(gd, kv):
    """Safe and attacked one-step maps ``I⊗A − (I⊗B K)(H⊗I)``, written from scratch."""
    top, model = gd.topology, gd.model
    n = top.n
    K = np.asarray(gd.K, dtype=float)
    Kg = K.copy()
    Kg[0, 1] = kv
    out = []
    for Ki in (K, Kg):
        out.append(
            np.kron(np.eye(n), model.A)
            - np.kron(np.eye(n), model.B @ Ki) @ np.kron(top.H, np.eye(2))
        )
    return out


def _confirm(res, gd, rng, method="full"):
    assert res.status == "certified" and res.method == method
    if method == "modal":  # one certificate per distinct eigenvalue of the symmetric H
        lam = np.unique(np.round(np.linalg.eigvalsh(gd.topology.H), 10))
        assert len(res.certificates) == lam.size
        K = np.asarray(gd.K, dtype=float)
        Kg = K.copy()
        Kg[0, 1] = 3.25
        A, B = gd.model.A, gd.model.B
        worst = 0.0
        for cert, lam_l in zip(res.certificates, lam, strict=True):
            maps = (A - lam_l * B @ K, A - lam_l * B @ Kg)
            worst = max(worst, _confirm_block(cert, *maps, rng))
        return worst
    (cert,) = res.certificates
    return _confirm_block(cert, *_maps(gd, 3.25), rng)


def _confirm_block(cert, S, G, rng):
    assert np.allclose(cert.S, S, atol=1e-12) and np.allclose(cert.G, G, atol=1e-12)
    P = np.asarray(cert.P)
    mus = []
    for src, dst, kind, length, _ in cert.edges:
        M = np.linalg.matrix_power(G if kind == "G" else S, int(length))
        Ps, Pd = 0.5 * (P[src] + P[src].T), 0.5 * (P[dst] + P[dst].T)
        mus.append(float(sla.eigh(M.T @ Pd @ M, Ps, eigvals_only=True)[-1]))
    assert max(mus) < 1.0, max(mus)
    # random walks through the automaton: the node function contracts on every edge
    out = {}
    for k, (src, *_rest) in enumerate(cert.edges):
        out.setdefault(src, []).append(k)
    for _ in range(3):
        q = int(rng.choice(list(out)))
        x = rng.standard_normal(S.shape[0])
        for _step in range(60):
            k = int(rng.choice(out[q]))
            src, dst, kind, length, _ = cert.edges[k]
            V0 = x @ P[src] @ x
            x = np.linalg.matrix_power(G if kind == "G" else S, int(length)) @ x
            assert x @ P[dst] @ x <= mus[k] * V0 * (1 + 1e-9) + 1e-300
            q = dst
            if q not in out:
                break
    return max(mus)


@pytest.mark.parametrize(
    ("top", "model"),
    [
        (Topology.predecessor_following(4), PlatoonModel(0.2)),
        (Topology.two_predecessor_leader_following(4), PlatoonModel.zoh_double_integrator(0.2)),
        (
            Topology.from_edges(3, [(0, 1), (1, 2), (2, 3), (3, 2)], directed=True),
            PlatoonModel(0.2),
        ),
    ],
    ids=["PF4-euler", "TPLF4-zoh", "cycle3-euler"],
)
def test_directed_dwell_certificate_confirmed(top, model):
    gd = _gd(top, model)
    seq = AttackSequence.reference(sampling_time=model.sampling_time)
    res = attack_tolerance(gd, attack=(seq, ATTACK), one_step=False)
    _confirm(res, gd, np.random.default_rng(1))
    with pytest.raises(NotSupportedError, match=r"modal form.*symmetric H"):
        attack_tolerance(gd, attack=(seq, ATTACK), one_step=False, method="modal")


def test_two_state_zoh_on_bd_is_confirmed_and_lag_supported():
    """A two-state non-Euler model on an undirected topology (modal form: one certificate
    per eigenvalue, each block rebuilt here); the lag model is no longer refused (the
    support matrix has no attack_tolerance rule for it; its certificates are confirmed in
    ``test_models.py``)."""
    gd = _gd(Topology.bidirectional(3), PlatoonModel.zoh_double_integrator(0.2))
    seq = AttackSequence.reference(sampling_time=0.2)
    res = attack_tolerance(gd, attack=(seq, ATTACK), one_step=False)
    _confirm(res, gd, np.random.default_rng(2), method="modal")
    for topo in ("undirected", "acyclic directed", "directed with cycles"):
        assert _support.cell("attack_tolerance", topo, "lag", "full").status == "supported"


def test_forged_directed_tolerance_results_are_refused():
    """from_dict re-checks every certificate: a forged node matrix, the certificate moved to
    another directed H, and a forged attacked gain are refused."""
    gd = _gd(Topology.predecessor_following(3), PlatoonModel(0.2))
    res = attack_tolerance(gd, attack=(AttackSequence.reference(), ATTACK), one_step=False)
    d = json.loads(json.dumps(res.to_dict()))
    back = ToleranceResult.from_dict(d)
    assert back.certified_budget == res.certified_budget
    forged = copy.deepcopy(d)
    P = np.asarray(forged["certificates"][0]["P"])
    P[1] = 0.2 * P[1]  # edges out of node 1 no longer contract
    forged["certificates"][0]["P"] = P.tolist()
    with pytest.raises(SerializationError, match="re-check fails"):
        ToleranceResult.from_dict(forged)
    moved = copy.deepcopy(d)
    moved["topology"] = Topology.predecessor_leader_following(3).to_dict()
    with pytest.raises(SerializationError, match="not the stored closed loop"):
        ToleranceResult.from_dict(moved)
    kv = dict(copy.deepcopy(d), attacked_kv=5.0)
    with pytest.raises(SerializationError, match="not the stored closed loop"):
        ToleranceResult.from_dict(kv)
