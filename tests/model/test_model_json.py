"""Models read from JSON (issues 23/24): everything that defines a model round-trips, nothing else.

References are independent of the toolbox's routes: the spectral radius of the full closed loop
``I_N ⊗ A − H ⊗ BK`` by ``numpy.linalg.eigvals`` on the ``nN × nN`` matrix, and the family
matrices written out from their definitions (Euler ``B = [0, T]ᵀ``, ZOH ``B = [T²/2, T]ᵀ``).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.errors import ModelError, SerializationError
from platoon_design.gains.stability import is_stable, stability_region

T6 = Topology.bidirectional(6)

CONSTRUCTORS = {
    "paper": lambda: PlatoonModel(0.2),
    "euler": lambda: PlatoonModel.euler_double_integrator(0.1),
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
    "matrices": lambda: PlatoonModel.from_matrices([[1.0, 0.2], [0.0, 1.0]], [[0.04], [0.4]], 0.2),
    "continuous": lambda: PlatoonModel.from_continuous([[0, 1], [0, -0.5]], [[0], [1]], 0.2),
}


def _json(m: PlatoonModel) -> dict:
    return json.loads(json.dumps(m.to_dict()))


def rho_ref(topo: Topology, model: PlatoonModel, K) -> float:
    """Spectral radius of the whole closed loop, straight from its definition."""
    K = np.asarray(K, dtype=float).reshape(model.n_inputs, model.n_states)
    J = np.kron(np.eye(topo.n), model.A) - np.kron(topo.H, model.B @ K)
    return float(np.abs(np.linalg.eigvals(J)).max())


@pytest.mark.parametrize("name", list(CONSTRUCTORS))
def test_round_trip_keeps_matrices_kind_and_design(name):
    m = CONSTRUCTORS[name]()
    back = PlatoonModel.from_dict(_json(m))
    np.testing.assert_array_equal(back.A, m.A)
    np.testing.assert_array_equal(back.B, m.B)
    assert (back.kind, back.tau, back.sampling_time) == (m.kind, m.tau, m.sampling_time)
    assert back == m and repr(back) == repr(m)
    d0, d1 = design_gains(T6, m), design_gains(T6, back)
    np.testing.assert_array_equal(d1.K, d0.K)
    np.testing.assert_array_equal(d1.P, d0.P)
    strip = ("solver_stats",)  # wall-clock solve times differ run to run
    assert {k: v for k, v in d1.to_dict().items() if k not in strip} == {
        k: v for k, v in d0.to_dict().items() if k not in strip
    }


def test_legacy_paper_json_still_loads():
    back = PlatoonModel.from_dict({"sampling_time": 0.25})
    assert back.is_paper_model
    np.testing.assert_array_equal(back.A, [[1.0, 0.25], [0.0, 1.0]])
    np.testing.assert_array_equal(back.B, [[0.0], [0.25]])


def test_matrices_without_kind_are_a_general_model():
    """A JSON with A and B but no kind was read as the paper's model (closed forms applied)."""
    T = 0.2
    data = {"sampling_time": T, "A": [[1.0, T], [0.0, 1.0]], "B": [[T * T], [2 * T]]}
    m = PlatoonModel.from_dict(data)
    assert not m.is_paper_model and m.kind == "custom"
    np.testing.assert_array_equal(m.B, data["B"])
    K = np.array([[0.3, 2.5]])
    rho = rho_ref(T6, m, K)
    assert rho > 1.5  # unstable: kv = 2.5 is far outside this model's window
    assert bool(is_stable(T6, m, K)) == (rho < 1)
    # a stabilising gain of this model: its k_v window against the reference radius
    Kin = np.array([[0.15, 0.6]])
    assert rho_ref(T6, m, Kin) < 1
    r = stability_region(T6, m, gain=Kin)
    for edge in (r.kv_low, r.kv_high):
        assert np.isfinite(edge)
        step = 1e-6 * max(1.0, abs(edge))
        inside = edge + step if edge == r.kv_low else edge - step
        outside = edge - step if edge == r.kv_low else edge + step
        assert rho_ref(T6, m, [[0.15, inside]]) < 1 <= rho_ref(T6, m, [[0.15, outside]])
    gd = design_gains(T6, m, method="lmi")
    assert gd.spectral_radius == pytest.approx(rho_ref(T6, m, gd.K), abs=1e-9)
    edge = gd.attack_threshold_kv
    kp = gd.kp
    assert (
        rho_ref(T6, m, [[kp, edge * (1 - 1e-6)]]) < 1 <= rho_ref(T6, m, [[kp, edge * (1 + 1e-6)]])
    )


@pytest.mark.parametrize(
    "kind, A, B, tau",
    [
        ("euler", [[1.0, 0.2], [0.0, 1.0]], [[0.02], [0.2]], None),  # the ZOH matrices
        ("zoh", [[1.0, 0.2], [0.0, 1.0]], [[0.0], [0.2]], None),  # the Euler matrices
        ("euler", [[1.0, 0.2], [0.0, 0.9]], [[0.0], [0.2]], None),
        ("euler", np.eye(3), [[0.0], [0.0], [1.0]], None),
        ("lag", None, None, 0.7),  # the tau=0.5 matrices under tau=0.7
    ],
)
def test_kind_that_does_not_match_the_matrices_is_refused(kind, A, B, tau):
    if A is None:
        lag = PlatoonModel.actuator_lag(0.2, tau=0.5)
        A, B = lag.A, lag.B
    with pytest.raises(ModelError, match=f"kind='{kind}' does not match"):
        PlatoonModel(0.2, A=A, B=B, kind=kind, tau=tau)
    data = {"sampling_time": 0.2, "kind": kind, "A": np.asarray(A).tolist()}
    data["B"] = np.asarray(B).tolist()
    if tau is not None:
        data["tau"] = tau
    with pytest.raises(ModelError, match="does not match"):
        PlatoonModel.from_dict(data)


def test_matching_kind_with_its_matrices_is_accepted():
    z = PlatoonModel.zoh_double_integrator(0.2)
    again = PlatoonModel(0.2, A=z.A, B=z.B, kind="zoh")
    assert again == z
    e = PlatoonModel(0.2, A=[[1.0, 0.2], [0.0, 1.0]], B=[[0.0], [0.2]], kind="euler")
    assert e == PlatoonModel(0.2) and e.is_paper_model


@pytest.mark.parametrize(
    "data, key",
    [
        ({"sampling_time": 0.2, "smapling_time": 0.3}, "smapling_time"),
        ({**PlatoonModel.zoh_double_integrator(0.2).to_dict(), "C": [[1.0, 0.0]]}, "C"),
        ({"sampling_time": 0.2, "tau": 0.5}, "tau"),
        ({"sampling_time": 0.2, "A": [[1.0]]}, "B"),
        ({"kind": "euler"}, "sampling_time"),
        ({"sampling_time": 0.2, "kind": "zoh"}, "A"),
    ],
)
def test_bad_model_json_names_the_key(data, key):
    with pytest.raises(SerializationError, match=f"'{key}'"):
        PlatoonModel.from_dict(data)


def test_non_mapping_is_a_serialization_error():
    with pytest.raises(SerializationError, match="mapping"):
        PlatoonModel.from_dict([0.2])


def test_repr_of_a_general_model_shows_its_matrices():
    m = PlatoonModel.from_matrices([[1.0, 0.2], [0.0, 1.0]], [[0.04], [0.4]], 0.2)
    assert repr(m) == (
        "PlatoonModel(sampling_time=0.2, kind='custom', n_states=2, n_inputs=1, "
        "A=[[1, 0.2], [0, 1]], B=[[0.04], [0.4]])"
    )
    assert repr(PlatoonModel(0.2)) == "PlatoonModel(sampling_time=0.2)"


#: every way to build a model: the class constructors above, the defaults and ``__init__``
#: with matrices (a family label checked against them, or none: "custom")
EVERY_CONSTRUCTOR = {
    **CONSTRUCTORS,
    "default": lambda: PlatoonModel(),
    "init_custom": lambda: PlatoonModel(0.1, A=[[1.0, 0.1], [0.0, 0.95]], B=[[0.005], [0.1]]),
    "init_zoh": lambda: PlatoonModel(
        0.2, A=[[1.0, 0.2], [0.0, 1.0]], B=[[0.2 * 0.2 / 2], [0.2]], kind="zoh"
    ),
    "euler_default": lambda: PlatoonModel.euler_double_integrator(),
    "continuous_3": lambda: PlatoonModel.from_continuous(
        [[0, 1, 0], [0, 0, 1], [0, 0, -1 / 0.4]], [[0], [0], [1 / 0.4]], 0.1
    ),
}


def _bits(a) -> tuple:
    a = np.asarray(a)
    assert a.dtype == np.float64
    return a.shape, a.tobytes()


@pytest.mark.parametrize("method", ["riccati", "lmi"])
@pytest.mark.parametrize("name", list(EVERY_CONSTRUCTOR))
def test_every_constructor_round_trips_to_identical_matrices_and_designs(name, method):
    """``from_dict(json(to_dict()))``: A, B, T, kind, tau bit for bit, the JSON a fixed point,
    and the Riccati and LMI designs on both models identical (K, P, decay, the whole record)."""
    m = EVERY_CONSTRUCTOR[name]()
    back = PlatoonModel.from_dict(_json(m))
    assert _bits(back.A) == _bits(m.A) and _bits(back.B) == _bits(m.B)
    assert back.sampling_time.hex() == m.sampling_time.hex()
    assert (back.kind, back.tau, back.is_paper_model) == (m.kind, m.tau, m.is_paper_model)
    assert _json(back) == _json(m)
    top = Topology.bidirectional(3)
    d0, d1 = design_gains(top, m, method=method), design_gains(top, back, method=method)
    assert _bits(d1.K) == _bits(d0.K) and _bits(d1.P) == _bits(d0.P)
    assert d1.decay_rate.hex() == d0.decay_rate.hex()
    strip = ("solver_stats",)  # wall-clock solve times differ run to run
    assert {k: v for k, v in d1.to_dict().items() if k not in strip} == {
        k: v for k, v in d0.to_dict().items() if k not in strip
    }
    # the design is of this model, not of a model the JSON lost: its closed loop, from scratch
    assert d0.spectral_radius == pytest.approx(rho_ref(top, m, d0.K), abs=1e-9)


@pytest.mark.parametrize(
    ("forged", "message"),
    [
        ({"kind": "bogus"}, "kind must be one of"),  # no such family
        ({"kind": "euler"}, "kind='euler' does not match"),  # ZOH matrices labelled Euler
        ({"kind": "lag", "tau": 0.5}, "kind='lag' does not match"),  # not an actuator lag
        ({"kind": "custom"}, None),  # relabelled custom: accepted, same matrices
        ({"kind": "zoh", "tau": 0.5}, "tau applies to kind='lag' only"),
    ],
)
def test_a_forged_kind_in_json_is_refused(forged, message):
    """A ``kind`` (or ``tau``) that is not the family of the stored A and B is refused, naming
    it; ``"custom"`` is no claim about the family, so it keeps the matrices as they are."""
    z = PlatoonModel.zoh_double_integrator(0.2)
    data = {**_json(z), **forged}
    if message is None:
        m = PlatoonModel.from_dict(data)
        assert m.kind == "custom" and _bits(m.A) == _bits(z.A) and _bits(m.B) == _bits(z.B)
        return
    with pytest.raises(ValueError, match=re.escape(message)):
        PlatoonModel.from_dict(data)
