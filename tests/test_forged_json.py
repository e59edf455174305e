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
from platoon_design.synthesis import GainDesign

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
    from platoon_design.stability import spectral_radius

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
