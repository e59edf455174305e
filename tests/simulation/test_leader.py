"""LeaderProfile: sampled accelerations against closed forms and brute-force quadrature."""

import json

import numpy as np
import pytest

from platoon_design.simulation.leader import LeaderProfile, as_leader


def _mean_by_quadrature(f, steps, T, m=2000):
    """Mean of ``f`` over each step by the midpoint rule on ``m`` sub-intervals."""
    t = (np.arange(steps)[:, None] + (np.arange(m)[None, :] + 0.5) / m) * T
    return f(t).mean(axis=1)


def test_braking_removes_exactly_decel_times_duration_also_off_grid():
    prof = LeaderProfile.braking(decel=1.3, duration=2.05, start=0.37)
    a = prof.acceleration(40, 0.2)
    assert a.sum() * 0.2 == pytest.approx(-1.3 * 2.05, rel=1e-12)
    brute = _mean_by_quadrature(
        lambda t: np.where((t >= 0.37) & (t < 0.37 + 2.05), -1.3, 0.0), 40, 0.2
    )
    np.testing.assert_allclose(a, brute, atol=1e-3)
    assert a[0] == 0.0 and a[-1] == 0.0 and a.min() == -1.3


def test_sinusoid_is_the_step_mean():
    prof = LeaderProfile.sinusoid(amplitude=0.7, period=3.0)
    a = prof.acceleration(30, 0.1)
    brute = _mean_by_quadrature(lambda t: 0.7 * np.sin(2 * np.pi * t / 3.0), 30, 0.1)
    np.testing.assert_allclose(a, brute, atol=1e-7)


def test_trace_resampling():
    rec = np.array([0.5, -1.0, 2.0, 0.0, -0.25])
    prof = LeaderProfile.trace(rec, 0.2)
    np.testing.assert_array_equal(prof.acceleration(5, 0.2), rec)
    np.testing.assert_allclose(prof.acceleration(10, 0.1), np.repeat(rec, 2))
    # coarser: the mean of two samples; zero after the end of the trace
    np.testing.assert_allclose(prof.acceleration(4, 0.4), [-0.25, 1.0, -0.125, 0.0])


def test_constant_and_as_leader():
    assert not LeaderProfile.constant().acceleration(7, 0.2).any()
    assert as_leader(None) is None
    assert as_leader(LeaderProfile.constant()) is None
    assert as_leader(LeaderProfile.braking(decel=0.0)) is None
    b = LeaderProfile.braking()
    assert as_leader(b) is b
    with pytest.raises(TypeError, match="leader"):
        as_leader("braking")


@pytest.mark.parametrize(
    "profile",
    [
        LeaderProfile.constant(),
        LeaderProfile.braking(decel=2.0, duration=1.5, start=3.0),
        LeaderProfile.sinusoid(0.4, 8.0),
        LeaderProfile.trace([0.1, -0.2, 0.3], 0.05),
    ],
)
def test_json_round_trip_and_repr(profile):
    back = LeaderProfile.from_dict(json.loads(json.dumps(profile.to_dict())))
    assert back == profile
    assert repr(back) == repr(profile)
    assert repr(profile).startswith(f"LeaderProfile.{profile.kind}(")
    np.testing.assert_array_equal(back.acceleration(20, 0.1), profile.acceleration(20, 0.1))


@pytest.mark.parametrize(
    ("build", "name"),
    [
        (lambda: LeaderProfile.braking(decel=-1.0), "decel"),
        (lambda: LeaderProfile.braking(duration=float("nan")), "duration"),
        (lambda: LeaderProfile.braking(start=-2.0), "start"),
        (lambda: LeaderProfile.sinusoid(1.0, 0.0), "period"),
        (lambda: LeaderProfile.trace([], 0.1), "accelerations"),
        (lambda: LeaderProfile.trace([[1.0, 2.0]], 0.1), "accelerations"),
        (lambda: LeaderProfile.trace([1.0, np.inf], 0.1), "accelerations"),
        (lambda: LeaderProfile.trace([1.0], -0.1), "sampling_time"),
        (lambda: LeaderProfile.from_dict({"kind": "swerve"}), "kind"),
        (lambda: LeaderProfile.braking().acceleration(-1, 0.1), "steps"),
        (lambda: LeaderProfile.braking().acceleration(5, 0.0), "T"),
    ],
)
def test_bad_input_names_the_argument(build, name):
    with pytest.raises(ValueError, match=name):
        build()


def test_frozen():
    prof = LeaderProfile.trace([1.0, 2.0], 0.1)
    with pytest.raises(AttributeError):
        prof.decel = 3.0
    with pytest.raises(ValueError):
        prof.accelerations[0] = 5.0
