"""PlatoonModel families (issue 14): references written out here, typed errors, round trips."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from platoon_design import PlatoonModel
from platoon_design.errors import ModelError


def lag_reference(T: float, tau: float):
    """Exact discretisation of ṗ = v, v̇ = a, τȧ = u − a, integrated by hand."""
    e = math.exp(-T / tau)
    q = tau * (1.0 - e)  # ∫₀ᵀ e^{−s/τ} ds
    A = np.array([[1.0, T, tau * T - tau * q], [0.0, 1.0, q], [0.0, 0.0, e]])
    B = np.array([[T * T / 2.0 - tau * T + tau * q], [T - q], [1.0 - e]])
    return A, B


def test_default_is_the_paper_model_unchanged():
    m = PlatoonModel(0.2)
    np.testing.assert_array_equal(m.A, [[1.0, 0.2], [0.0, 1.0]])
    np.testing.assert_array_equal(m.B, [[0.0], [0.2]])
    assert m.to_dict() == {"sampling_time": 0.2}
    assert repr(m) == "PlatoonModel(sampling_time=0.2)"
    assert m.is_paper_model and m == PlatoonModel.euler_double_integrator(0.2)
    assert m != PlatoonModel.zoh_double_integrator(0.2)


@pytest.mark.parametrize("T", [0.05, 0.2, 1.0])
def test_zoh_double_integrator(T):
    m = PlatoonModel.zoh_double_integrator(T)
    np.testing.assert_array_equal(m.B.ravel(), [T * T / 2, T])
    c = PlatoonModel.from_continuous([[0, 1], [0, 0]], [[0], [1]], T)
    np.testing.assert_allclose(c.A, m.A, atol=1e-14)
    np.testing.assert_allclose(c.B, m.B, atol=1e-14)


@pytest.mark.parametrize("T, tau", [(0.2, 0.5), (0.1, 0.05), (1.0, 3.0)])
def test_actuator_lag_matches_hand_integration(T, tau):
    m = PlatoonModel.actuator_lag(T, tau=tau)
    A, B = lag_reference(T, tau)
    np.testing.assert_allclose(m.A, A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(m.B, B, rtol=1e-10, atol=1e-14)
    assert m.n_states == 3 and m.n_inputs == 1 and m.offsets_invariant


def test_lag_model_step_matches_continuous_simulation():
    """One sampling period of the lag model equals a fine RK4 integration with u held."""
    T, tau = 0.2, 0.5
    m = PlatoonModel.actuator_lag(T, tau=tau)
    x, u = np.array([1.0, -0.5, 0.3]), 0.7

    def f(x):
        return np.array([x[1], x[2], (u - x[2]) / tau])

    y, h = x.copy(), T / 2000
    for _ in range(2000):
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(m.A @ x + m.B.ravel() * u, y, atol=1e-12)


@pytest.mark.parametrize(
    "m",
    [
        PlatoonModel.zoh_double_integrator(0.1),
        PlatoonModel.actuator_lag(0.2, tau=0.5),
        PlatoonModel.from_matrices([[1.0, 0.1], [0.0, 0.9]], [[0.0], [0.1]], 0.1),
    ],
)
def test_round_trip(m):
    back = PlatoonModel.from_dict(json.loads(json.dumps(m.to_dict())))
    assert back == m and hash(back) == hash(m)
    np.testing.assert_array_equal(back.A, m.A)


@pytest.mark.parametrize(
    "build, exc, match",
    [
        (lambda: PlatoonModel.from_matrices([[1, 1]], [[0], [1]], 0.1), ModelError, "A must be"),
        (lambda: PlatoonModel.from_matrices(np.eye(2), [[0], [1], [1]], 0.1), ModelError, "B must"),
        (lambda: PlatoonModel.from_matrices(np.eye(2), np.zeros((2, 0)), 0.1), ModelError, "B"),
        (lambda: PlatoonModel.from_continuous(np.eye(3), [[1], [0]], 0.1), ModelError, "B must"),
        (lambda: PlatoonModel(0.2, A=np.eye(2)), ModelError, "B is missing"),
        (
            lambda: PlatoonModel.from_matrices([[1, 0.1], [0, 1]], [[1e-3], [0]], 0.1),
            ModelError,
            "not stabilisable",
        ),
        (
            lambda: PlatoonModel.from_matrices([[1.0, 0], [0, 1.2]], [[1.0], [0]], 0.1),
            ModelError,
            "1.2",
        ),
        (lambda: PlatoonModel.from_matrices([[np.nan]], [[1.0]], 0.1), ValueError, "finite"),
        (lambda: PlatoonModel(1e300), ValueError, "sampling_time"),
        (lambda: PlatoonModel(-1.0), ValueError, "sampling_time"),
        (lambda: PlatoonModel.actuator_lag(0.2, tau=0.0), ValueError, "tau"),
        (lambda: PlatoonModel(0.2, kind="lag"), ValueError, "needs A and B"),
        (lambda: PlatoonModel.from_dict({"kind": "zoh"}), ValueError, "sampling_time"),
    ],
)
def test_bad_models(build, exc, match):
    with pytest.raises(exc, match=match):
        build()


def test_stable_uncontrollable_mode_is_stabilisable():
    """PBH only at |μ| >= 1: an uncontrollable but stable mode is accepted."""
    m = PlatoonModel.from_matrices(
        [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5]], [[0.0], [0.1], [0.0]], 0.1
    )
    assert m.n_states == 3


def test_model_error_is_value_error():
    assert issubclass(ModelError, ValueError)
