"""Certificates read from JSON are re-checked (issue 23): a forged file never loads as certified.

Every result class that carries a certificate is written, edited the way a tampered file would
be, and read back. The references that say an edit is a forgery are computed here, by other
means than the toolbox's re-check: the spectral radius of the whole closed loop
``I_N ⊗ A − H ⊗ BK`` by ``numpy.linalg.eigvals``, the exact decay of ``P`` as
``1 − max_λ λ_max(MᵀPM, P)`` by scipy's generalized symmetric eigensolver, and the ``k_v``
window by the same dense spectral radius on either side of its edge.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.config import Config
from platoon_design.errors import ConfigError, SerializationError
from platoon_design.gains.synthesis import GainDesign

T6 = Topology.bidirectional(6)


def rho_ref(topo: Topology, model: PlatoonModel, K) -> float:
    K = np.asarray(K, dtype=float).reshape(model.n_inputs, model.n_states)
    J = np.kron(np.eye(topo.n), model.A) - np.kron(topo.H, model.B @ K)
    return float(np.abs(np.linalg.eigvals(J)).max())


def exact_decay(topo: Topology, model: PlatoonModel, K, P) -> float:
    """Undirected graph: ``(A − λBK)ᵀP(A − λBK) ⪯ (1 − α)P`` at every eigenvalue of ``H``."""
    K = np.asarray(K, dtype=float)
    lams = np.linalg.eigvalsh(topo.H)
    worst = max(
        sla.eigh((model.A - lam * model.B @ K).T @ P @ (model.A - lam * model.B @ K), P)[0][-1]
        for lam in lams
    )
    return 1.0 - float(worst)


def reload(data: dict) -> dict:
    return json.loads(json.dumps(data))


# ------------------------------------------------------------------------------- GainDesign
GAIN_CASES = {
    "paper-riccati": lambda: design_gains(T6, xi=0.98**0.5),
    "paper-lmi-margin": lambda: design_gains(T6, method="lmi", kv_margin=0.5),
    "zoh-lmi": lambda: design_gains(T6, PlatoonModel.zoh_double_integrator(0.2), method="lmi"),
    "directed": lambda: design_gains(Topology.predecessor_following(5)),
}


@pytest.fixture(scope="module", params=list(GAIN_CASES))
def gain(request):
    return GAIN_CASES[request.param]()


def test_genuine_gain_design_loads(gain):
    back = GainDesign.from_dict(reload(gain.to_dict()))
    assert back == gain


def test_destabilising_K_with_the_old_fields_is_refused(gain):
    data = reload(gain.to_dict())
    data["K"] = [[gain.kp, 3.0 * gain.kv]]
    assert rho_ref(gain.topology, gain.model, data["K"]) > 1  # the forgery is unstable
    with pytest.raises(SerializationError, match=r"GainDesign\.from_dict: field 'K'"):
        GainDesign.from_dict(data)


def test_stable_K_that_P_does_not_certify_is_refused(gain):
    """A changed K with its own (recomputed) spectral radius: the old P no longer holds."""
    from platoon_design.gains.stability import spectral_radius

    data = reload(gain.to_dict())
    K = [[gain.kp * 1.5, gain.kv * 0.8]]
    rho = rho_ref(gain.topology, gain.model, K)
    assert rho < 1
    data["K"], data["spectral_radius"] = K, spectral_radius(gain.topology, gain.model, K)
    with pytest.raises(SerializationError, match="from_dict: field"):
        GainDesign.from_dict(data)


def test_forged_decay_rate_is_refused(gain):
    for alpha in (0.5, min(0.99, gain.decay_rate * 1.5)):
        data = reload(gain.to_dict())
        data["decay_rate"] = alpha
        if not gain.topology.directed:
            assert exact_decay(gain.topology, gain.model, gain.K, gain.P) < alpha
        with pytest.raises(SerializationError, match="field 'decay_rate'"):
            GainDesign.from_dict(data)


def test_rate_just_past_the_exact_decay_is_refused():
    gd = design_gains(T6, xi=0.98**0.5)
    a_star = exact_decay(T6, gd.model, gd.K, gd.P)
    assert gd.decay_rate <= a_star + 1e-12
    data = reload(gd.to_dict())
    data["decay_rate"] = a_star * (1 + 1e-3)
    with pytest.raises(SerializationError, match="field 'decay_rate'"):
        GainDesign.from_dict(data)


def test_forged_P_is_refused(gain):
    data = reload(gain.to_dict())
    P = np.array(data["P"])
    R = np.array([[np.cos(0.2), -np.sin(0.2)], [np.sin(0.2), np.cos(0.2)]])
    if P.shape == (2, 2):
        data["P"] = (R @ P @ R.T).tolist()
    else:
        data["P"] = (P + np.diag([P[0, 0], 0.0, 0.0])).tolist()
    with pytest.raises(SerializationError, match=r"field '(P|decay_rate)'"):
        GainDesign.from_dict(data)


def test_forged_spectral_radius_and_region_are_refused(gain):
    data = reload(gain.to_dict())
    data["spectral_radius"] = 0.5
    assert rho_ref(gain.topology, gain.model, gain.K) > 0.6
    with pytest.raises(SerializationError, match="field 'spectral_radius'"):
        GainDesign.from_dict(data)
    data = reload(gain.to_dict())
    kv_high = data["stability_region"]["kv_high"]
    data["stability_region"]["kv_high"] = kv_high * 2.0
    assert rho_ref(gain.topology, gain.model, [[gain.kp, kv_high * 1.5]]) >= 1  # a false edge
    with pytest.raises(SerializationError, match="field 'stability_region'"):
        GainDesign.from_dict(data)


def test_attack_margin_claim_is_rechecked():
    gd = design_gains(T6, method="lmi", kv_margin=0.5)
    data = reload(gd.to_dict())
    data["attack_margin"] = 3.0
    assert rho_ref(T6, gd.model, [[gd.kp, gd.kv + 3.0]]) >= 1  # the margin is false
    with pytest.raises(SerializationError, match="field 'decay_rate'"):
        GainDesign.from_dict(data)


def test_gains_file_with_a_forged_certificate_is_a_config_error(tmp_path):
    gd = design_gains(T6, xi=0.98**0.5)
    data = reload(gd.to_dict())
    data["K"] = [[gd.kp, 3.0 * gd.kv]]
    (tmp_path / "d.json").write_text(json.dumps(data))
    cfg = Config.from_dict({"gains": {"file": "d.json"}}, base_dir=str(tmp_path))
    with pytest.raises(ConfigError, match=r"gains\.file"):
        cfg.gain_design()


# ------------------------------------------------------------------------- TriggeringDesign
def budget_ref(alpha: float, gamma: float) -> float:
    """Largest attacked fraction r with (1 − α)^(1−r)(1 + γ)^r < 1: r < ln(1/(1−α))/ln((1+γ)/(1−α))."""
    return float(np.log(1 / (1 - alpha)) / np.log((1 + gamma) / (1 - alpha)))


@pytest.fixture(scope="module")
def gd_paper():
    return design_gains(T6, xi=0.98**0.5)


@pytest.fixture(scope="module", params=["static", "dynamic"])
def trig(request, gd_paper):
    from platoon_design import GainAttack
    from platoon_design.triggering import design_triggering

    return design_triggering(gd_paper, attack=GainAttack(), scheme=request.param)


def test_genuine_triggering_design_loads(trig):
    from platoon_design.triggering import TriggeringDesign

    assert TriggeringDesign.from_dict(reload(trig.to_dict())) == trig


@pytest.mark.parametrize("field", ["alpha", "sigma", "gamma", "budget", "P", "kappa"])
def test_forged_trigger_certificate_is_refused(trig, field):
    from platoon_design.triggering import TriggeringDesign

    data = reload(trig.to_dict())
    if field == "alpha":
        data["alpha"] = 1 - (1 - trig.alpha) ** 1.5  # a faster decay than certified
    elif field == "sigma":
        data["sigma"] = trig.sigma * 4.0
    elif field == "gamma":
        data["gamma"] = trig.gamma * 0.5
        data["budget"] = budget_ref(trig.alpha, data["gamma"])  # consistent with the forgery
        assert data["budget"] > trig.budget
    elif field == "budget":
        data["budget"] = budget_ref(trig.alpha, trig.gamma) * 1.5
    elif field == "P":
        P = np.array(data["P"])
        data["P"] = (P * np.array([[1.0, 1.2], [1.2, 1.0]])).tolist()
    else:
        data["multipliers_decay"] = (-np.array(data["multipliers_decay"])).tolist()
    with pytest.raises(SerializationError, match=r"TriggeringDesign\.from_dict: field"):
        TriggeringDesign.from_dict(data)


def test_paper_figures_cannot_claim_to_be_sound(gd_paper):
    from platoon_design import GainAttack
    from platoon_design.triggering import TriggeringDesign, design_triggering

    p = design_triggering(gd_paper, attack=GainAttack(), certificate="paper")
    assert TriggeringDesign.from_dict(reload(p.to_dict())) == p
    data = reload(p.to_dict())
    data["sound"] = True
    with pytest.raises(SerializationError, match="field 'sound'"):
        TriggeringDesign.from_dict(data)


def test_triggering_design_with_a_forged_gain_is_refused(trig):
    from platoon_design.triggering import TriggeringDesign

    data = reload(trig.to_dict())
    data["gain_design"]["decay_rate"] = 0.5
    with pytest.raises(SerializationError, match=r"GainDesign\.from_dict: field 'decay_rate'"):
        TriggeringDesign.from_dict(data)


# ------------------------------------------------------------------------------- CoDesign
@pytest.fixture(scope="module")
def codesigns():
    """A static co-design (N = 3, fixed gain) and the dynamic rule built on its certificate."""
    import dataclasses

    from platoon_design import GainAttack
    from platoon_design.codesign import co_design
    from platoon_design.triggering.modal import dynamic_certificate

    s = co_design(Topology.bidirectional(3), attack=GainAttack(), gain=[[0.267, 1.369]])
    dyn = dynamic_certificate(s.certificate, rho=0.1, vartheta=0.6, theta=90.0)
    d = dataclasses.replace(
        s,
        scheme="dynamic",
        dynamic=dyn,
        alpha=dyn.alpha,
        gamma=dyn.gamma,
        budget=dyn.budget,
        mu0=20.0,
    )
    return s, d


def test_empty_codesign_json_names_the_missing_key():
    from platoon_design.codesign import CoDesign

    with pytest.raises(SerializationError, match="missing key 'objective'"):
        CoDesign.from_dict({})
    with pytest.raises(SerializationError, match="mapping"):
        CoDesign.from_dict([])


def test_genuine_codesign_loads(codesigns):
    from platoon_design.codesign import CoDesign

    for cd in codesigns:
        back = CoDesign.from_dict(reload(cd.to_dict()))
        assert back == cd and back.model == cd.model


def _forge_codesign(cd, field):
    data = reload(cd.to_dict())
    if field == "alpha":
        data["alpha"] = cd.alpha * 2.0
    elif field == "sigma":
        data["sigma"] = cd.sigma * 2.0
    elif field == "budget":
        data["budget"] = min(0.99, cd.budget * 10.0)
    elif field == "K":
        data["K"] = [[cd.K[0, 0], cd.K[0, 1] * 1.5]]
    elif field == "gain_decay":
        rho = rho_ref(cd.topology, PlatoonModel(0.2), cd.K)
        data["gain_decay"] = (1 - rho * rho) * 1.5  # past the exact supremum 1 − ρ²
    elif field == "certificate":  # the certificate itself edited, the design's figures too
        c = data["certificate"]
        c["alpha"] = 1 - (1 - c["alpha"]) ** 3
        data["alpha"] = c["alpha"]
    return data


@pytest.mark.parametrize("field", ["alpha", "sigma", "budget", "K", "gain_decay", "certificate"])
def test_forged_codesign_is_refused(codesigns, field):
    from platoon_design.codesign import CoDesign

    for cd in codesigns:
        with pytest.raises(SerializationError, match=r"CoDesign\.from_dict: field"):
            CoDesign.from_dict(_forge_codesign(cd, field))


def test_forged_dynamic_certificate_is_refused(codesigns):
    from platoon_design.codesign import CoDesign

    _, d = codesigns
    data = reload(d.to_dict())
    data["dynamic"]["alpha"] = d.alpha * 1.5
    data["alpha"] = data["dynamic"]["alpha"]
    with pytest.raises(SerializationError, match=r"field 'dynamic\.alpha'"):
        CoDesign.from_dict(data)
