"""Bad arguments raise typed errors that name the argument (issue 23)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import AttackSequence, GainAttack, PlatoonModel, Topology
from platoon_design.codesign import co_design
from platoon_design.errors import ModelError

TOP = Topology.bidirectional(3)


@pytest.mark.parametrize(
    "kwargs, exc, name",
    [
        ({"kp_range": ("a", "b")}, TypeError, r"kp_range\[0\]"),
        ({"kp_range": (0.1, "b")}, TypeError, r"kp_range\[1\]"),
        ({"kp_range": (1.0, math.inf)}, ValueError, r"kp_range\[1\] must be finite"),
        ({"kp_range": (math.nan, 2.0)}, ValueError, r"kp_range\[0\] must be finite"),
        ({"kp_range": (0.0, 2.0)}, ValueError, r"kp_range\[0\] must be > 0"),
        ({"kp_range": (2.0, 1.0)}, ValueError, "kp_range must be"),
        ({"kp_range": 3.0}, TypeError, "kp_range must be a pair"),
        ({"initial_states": "x"}, TypeError, "initial_states"),
        ({"initial_states": [["a", 1.0]]}, TypeError, "initial_states"),
        ({"initial_states": np.zeros((2, 2))}, ValueError, "initial_states"),
    ],
)
def test_co_design_names_the_bad_argument(kwargs, exc, name):
    with pytest.raises(exc, match=name):
        co_design(TOP, attack=None, **kwargs)


@pytest.mark.parametrize(
    "seq, held",
    [
        (AttackSequence((), 50), "holds 0"),
        (AttackSequence(((0, 50),), 50), r"holds 1 \(every step attacked\)"),
        (AttackSequence(((3, 9),), 50), "holds 1: "),
    ],
)
def test_co_design_names_budget_for_a_sequence_without_a_dwell_class(seq, held):
    with pytest.raises(ValueError, match=f"^budget: .*{held}"):
        co_design(TOP, attack=GainAttack(attacked_kv=5.0), budget=seq)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: PlatoonModel(1e-300), "sampling_time = 1e-300"),
        (lambda: PlatoonModel(sampling_time=1e-200), "sampling_time = 1e-200"),
        (lambda: PlatoonModel.zoh_double_integrator(1e-300), "sampling_time = 1e-300"),
        (lambda: PlatoonModel.actuator_lag(1e-300), "sampling_time = 1e-300"),
        (lambda: PlatoonModel.actuator_lag(0.2, tau=1e-300), "tau = 1e-300"),
        (lambda: PlatoonModel.actuator_lag(0.2, tau=5e-324), "tau = 4.94066e-324"),
        (lambda: PlatoonModel.actuator_lag(0.2, tau=1e300), "tau = 1e[+]300"),
    ],
)
def test_model_names_sampling_time_or_tau_when_they_break_the_arithmetic(make, name):
    with pytest.raises(ModelError, match=name):
        make()


def test_extreme_but_representable_lag_and_period_still_build():
    # the checks refuse what double precision cannot represent, not small values as such
    m = PlatoonModel.actuator_lag(0.2, tau=1e-20)
    assert np.all(np.isfinite(m.A)) and m.n_states == 3
    assert PlatoonModel(1e-6).B[1, 0] == 1e-6
