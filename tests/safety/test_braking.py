"""braking_test against an independent time-domain simulation: the dense state-space recursion
of the string's error system (:mod:`platoon_design.safety._loop`), written out here."""

import json
import math
import types

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.safety import string_stability
from platoon_design.safety._loop import build_error_system
from platoon_design.safety.braking import BrakingTest, braking_test

T = 0.2
MODEL = PlatoonModel(T)


def _reference(topo, K, *, h=0.0, ff="none", horizon=300.0, speed=20.0, d=20.0, tol=0.1):
    """Braking at 1 m/s² for 2 s from t = 1 s (steps 5..14 at T = 0.2), from the equilibrium
    (error state 0): X⁺ = A X + B w, e = C X; v_i = v_0 + δ_{i,v}; gaps g_i = d + h v_i + e_i."""
    es = build_error_system(topo.H, MODEL.A, MODEL.B, K, T, headway=h, feedforward=ff)
    steps = round(horizon / T)
    w = np.zeros(steps)
    w[5:15] = -1.0
    X = np.zeros(es.n_states)
    E = np.empty((steps + 1, topo.n))
    DV = np.empty((steps + 1, topo.n))
    vel = np.arange(topo.n) * es.n_vehicle + 1  # δ_{i,v} of follower i
    for t in range(steps + 1):
        E[t], DV[t] = es.C @ X, X[vel]
        if t < steps:
            X = es.A @ X + es.B[:, 0] * w[t]
    v0 = speed + T * np.concatenate([[0.0], np.cumsum(w)])
    v = v0[:, None] + DV
    gaps = d + h * v + E
    below = np.abs(E).max(axis=1) <= tol
    bad = np.flatnonzero(~below[5:])
    settle = (bad[-1] + 1) * T if bad.size and below[-1] else (0.0 if not bad.size else math.nan)
    return {
        "compression": (gaps[0] - gaps).max(axis=0),
        "min_gap": gaps.min(),
        "max_u": np.abs(np.diff(v, axis=0)).max() / T,
        "max_e": np.abs(E).max(axis=0),
        "settle": settle,
    }


def _check(res, ref):
    np.testing.assert_allclose(res.compression, np.maximum(ref["compression"], 0), atol=1e-8)
    assert res.min_gap == pytest.approx(ref["min_gap"], abs=1e-8)
    assert res.max_abs_u == pytest.approx(ref["max_u"], rel=1e-8)
    np.testing.assert_allclose(res.max_spacing_error, ref["max_e"], atol=1e-8)
    if math.isnan(ref["settle"]):
        assert math.isnan(res.settling_time)
    else:
        assert res.settling_time == pytest.approx(ref["settle"], abs=1e-9)


@pytest.mark.parametrize(
    ("family", "issue_figure"),
    [("predecessor_following", 9.3), ("bidirectional", 19.8)],
)
def test_default_designs_at_n40_match_the_error_system(family, issue_figure):
    topo = getattr(Topology, family)(40)
    gd = design_gains(topo, MODEL)
    res = braking_test(gd, n=40, horizon=600.0)
    _check(res, _reference(topo, gd.K, horizon=600.0))
    # the figures issue 21 reports for main (19.8 m BD, 9.3 m PF; BD reaches its largest
    # compression late: 19.4 m within 300 s, 19.8 m within 600 s)
    assert res.max_compression == pytest.approx(issue_figure, abs=0.05)
    if family == "bidirectional":  # not back under 0.1 m within 600 s
        assert math.isnan(res.settling_time)


def test_string_stable_cth_design_compresses_less_than_2m_at_n40():
    # PF with time headway h = 0.5 s: string stable by the frequency sweep and the KYP
    # certificate of the worst link; the braking test at N = 40 compresses every gap by less
    # than 2 m (about h·Δv = 1 m: the desired gap shrinks with the speed)
    topo = Topology.predecessor_following(40)
    K = np.array([[0.5, 3.0]])
    design = types.SimpleNamespace(topology=topo, model=MODEL, K=K, headway=0.5)
    ss = string_stability(design)
    assert ss.string_stable
    assert ss.certificate is not None
    res = braking_test(design, n=40)
    ref = _reference(topo, K, h=0.5)
    _check(res, ref)
    assert res.headway == 0.5
    assert res.max_compression <= 2.0
    assert res.min_gap >= 20.0 + 0.5 * 18.0 - 2.0


@pytest.mark.parametrize("ff", ["predecessor", "leader"])
def test_feedforward_designs_match_the_error_system(ff):
    topo = Topology.predecessor_following(12)
    K = np.array([[0.2, 1.0]])
    design = types.SimpleNamespace(topology=topo, model=MODEL, K=K)
    res = braking_test(design, n=12, headway=0.5, feedforward=ff, horizon=60.0)
    _check(res, _reference(topo, K, h=0.5, ff=ff, horizon=60.0))
    assert res.feedforward == ff


def test_resized_family_and_json():
    gd = design_gains(Topology.predecessor_following(5), MODEL)
    res = braking_test(gd, n=8, horizon=40.0)
    _check(res, _reference(Topology.predecessor_following(8), gd.K, horizon=40.0))
    back = BrakingTest.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back == res
    assert "max compression" in repr(res) and "n=8" in repr(res)


@pytest.mark.parametrize(
    ("kwargs", "error", "name"),
    [
        ({"n": 0}, ValueError, "n"),
        ({"decel": -1.0}, ValueError, "decel"),
        ({"speed": 1.0}, ValueError, "speed"),
        ({"headway": -0.5}, ValueError, "headway"),
        ({"feedforward": "ahead"}, ValueError, "feedforward"),
        ({"horizon": 0.0}, ValueError, "horizon"),
        ({"tol": 0.0}, ValueError, "tol"),
        ({"engine": "carla"}, ValueError, "engine"),
        ({"model_lag": 0.5}, ValueError, "model_lag"),
        ({"delay_steps": -1}, ValueError, "delay_steps"),
        ({"filtered": 1}, TypeError, "filtered"),
    ],
)
def test_bad_input_names_the_argument(kwargs, error, name):
    gd = design_gains(Topology.predecessor_following(3), MODEL)
    with pytest.raises(error, match=name):
        braking_test(gd, **kwargs)


def test_delayed_filtered_lag_design_matches_the_error_system():
    # a CACC of Ploeg's form on actuator-lag vehicles with a 0.1 s delay (1 step at T = 0.1):
    # the options are read from the design, the gaps from simulate
    model = PlatoonModel.actuator_lag(0.1, tau=0.5)
    topo = Topology.predecessor_leader_following(6)
    K = np.array([[0.5, 1.0, 0.1]])
    design = types.SimpleNamespace(
        topology=topo, model=model, K=K, headway=0.5, feedforward="predecessor",
        delay_steps=1, filtered=True,
    )  # fmt: skip
    res = braking_test(design, n=6, horizon=60.0)
    es = build_error_system(
        topo.H, model.A, model.B, K, 0.1, headway=0.5, feedforward="predecessor",
        delay_steps=1, filtered=True,
    )  # fmt: skip
    steps = 600
    w = np.zeros(steps)
    w[10:30] = -1.0
    X = np.zeros(es.n_states)
    E = np.empty((steps + 1, 6))
    DV = np.empty((steps + 1, 6))
    vel = np.arange(6) * es.n_vehicle + 1
    for t in range(steps + 1):
        E[t], DV[t] = es.C @ X, X[vel]
        if t < steps:
            X = es.A @ X + es.B[:, 0] * w[t]
    x_lead = np.array([0.0, 20.0, 0.0])  # the leader: x_0⁺ = A x_0 + B w (its speed lags w)
    v0 = np.empty(steps + 1)
    for t in range(steps + 1):
        v0[t] = x_lead[1]
        if t < steps:
            x_lead = model.A @ x_lead + model.B[:, 0] * w[t]
    v = v0[:, None] + DV
    gaps = 20.0 + 0.5 * v + E
    np.testing.assert_allclose(res.max_spacing_error, np.abs(E).max(axis=0), atol=1e-9)
    np.testing.assert_allclose(
        res.compression, np.maximum((gaps[0] - gaps).max(axis=0), 0), atol=1e-9
    )
    assert res.min_gap == pytest.approx(gaps.min(), abs=1e-9)
    assert res.max_abs_u == pytest.approx(np.abs(np.diff(v, axis=0)).max() / 0.1, rel=1e-9)
    assert res.delay_steps == 1 and res.filtered


def test_bad_design():
    with pytest.raises(TypeError, match="design"):
        braking_test(object())
