"""The paper's scenario co-designed on the ZOH double integrator — the vehicle SUMO drives —
with its certified gap confirmed in SUMO.

The design is what ``co_design(Topology.bidirectional(6),
model=PlatoonModel.zoh_double_integrator(0.2), attack=GainAttack(attacked_kv=3.25),
budget=DwellTime(3, 88), objective="max_sigma", grid=6, candidates=1, steps=100)`` returns
(``data/paper_codesign_zoh.json``, K = [0.1843, 2.518], re-checked on load; tutorial 9 runs
that call).
The reference attack's class D(12, 88) is out of reach on this plant for every gain with a
one-step certificate (test below, with the closed form of why), so the class certified is
D(3, 88): the reference attack's gaps with attacks of at most 3 steps.
"""

from __future__ import annotations

import json
import pathlib

import libsumo  # noqa: F401  (the sumo extra is part of the test extra: a missing SUMO fails loudly)
import numpy as np
import pytest

from platoon_design import GainAttack, InfeasibleDesignError
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import CoDesign
from platoon_design.safety.gap_search import worst_case_gaps
from platoon_design.safety.gaps import certified_gaps
from platoon_design.sumo import engine_model, simulate_sumo

DATA = pathlib.Path(__file__).parent / "data" / "paper_codesign_zoh.json"
REF = DwellTime.from_sequence(AttackSequence.reference())
SHORT = DwellTime(3, REF.min_gap)
LENGTH = 4.0


@pytest.fixture(scope="module")
def zoh():
    return CoDesign.from_dict(json.loads(DATA.read_text()))


def test_the_design_is_for_sumos_vehicle(zoh):
    """SUMO's vehicle without engine lag (``engine_model(T, 0)``: ``a = u``) restricted to
    ``[p, v]`` is the model the design is certified for."""
    T = zoh.model.T
    sumo = engine_model(T, 0.0)
    np.testing.assert_allclose(zoh.model.A, sumo.A[:2, :2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(zoh.model.B, sumo.B[:2], rtol=0, atol=1e-15)
    assert np.all(sumo.A[:2, 2] == 0)  # with τ = 0 the last acceleration does not enter


def test_reference_class_is_out_of_reach_on_the_zoh_plant(zoh):
    """On the ZOH loop of mode λ, ``1 + tr + det = 4 − 2λT·k_v`` whatever ``k_p``: with the
    attack's ``k_v = 3.25`` and ``λ_max T k_v > 2`` the attacked top mode has an eigenvalue
    below −1 for every gain, so a one-step certificate grows by ``ρ_g² ≥`` that eigenvalue²
    per attacked step; over a dense gain grid no one-step certificate covers 12 attacked
    steps per 100 (the certificate's refusal is typed)."""
    T = zoh.model.T
    lam = np.sort(np.linalg.eigvalsh(np.asarray(zoh.topology.H, float)))
    assert lam[-1] * T * zoh.attacked_kv > 2
    A, B = zoh.model.A, zoh.model.B
    kp = np.geomspace(0.01, 30, 80)[:, None, None]
    kv = np.linspace(0.05, 10, 80)[None, :, None]

    def radius(kp, kv, lam):  # ρ(A − λB[k_p, k_v]) on the grid, dense eigenvalues
        kp, kv, lam = np.broadcast_arrays(kp, kv, lam)
        M = A - lam[..., None, None] * (B[None, None, None] * np.stack([kp, kv], -1)[..., None, :])
        return np.abs(np.linalg.eigvals(M)).max(axis=-1)

    for k in kp.ravel():
        G = A - lam[-1] * B @ np.array([[k, zoh.attacked_kv]])
        assert np.trace(G) + np.linalg.det(G) + 1 == pytest.approx(
            4 - 2 * lam[-1] * T * zoh.attacked_kv, abs=1e-9
        )
    rg = radius(kp, zoh.attacked_kv, lam[None, None]).max(axis=-1)  # (kp, 1)
    rs = radius(kp, kv, lam[None, None]).max(axis=-1)  # (kp, kv)
    assert np.all(rg > 1)
    ok = rs < 1  # the largest share a/(a + g) of attacked steps a one-step V can cover
    best = (-np.log(rs[ok]) / (np.log(np.broadcast_to(rg, rs.shape)[ok]) - np.log(rs[ok]))).max()
    assert 0 < best < REF.max_attack / (REF.max_attack + REF.min_gap)
    with pytest.raises(InfeasibleDesignError, match="not covered"):
        certified_gaps(zoh, REF, initial_error_bound=1.0)


def test_certified_gap_holds_against_1000_attacks_and_in_sumo(zoh):
    """‖δ(0)‖₂ ≤ 1 m at 20 m spacing over D(3, 88): the window bound covers the whole gap
    (K = g + 1); 1000 searched attacks (24-step horizon: every schedule's attacks start
    in it) never undercut it and the certificate
    is within 2× of the worst found; SUMO replays the worst one on the same trajectory and
    stays above the certified minimum."""
    cert = certified_gaps(zoh, SHORT, initial_error_bound=1.0, vehicle_length=LENGTH)
    assert cert.window == SHORT.min_gap + 1 and cert.collision_free
    # the loops the window bound unrolls are the ZOH vehicle's (B = [T²/2, T]), written here
    T, H = zoh.model.T, np.asarray(zoh.topology.H, float)
    b = np.array([[T * T / 2], [T]])
    drift = np.kron(np.eye(6), np.array([[1.0, T], [0.0, 1.0]]))
    kg = np.array([[zoh.K.ravel()[0], zoh.attacked_kv]])
    np.testing.assert_allclose(cert.loop_safe, drift - np.kron(H, b @ zoh.K), atol=1e-14)
    np.testing.assert_allclose(cert.loop_attacked, drift - np.kron(H, b @ kg), atol=1e-14)
    assert cert.compression < cert.level_bounds.max()
    found = worst_case_gaps(cert, zoh, scenarios=1000, rng=0, steps=24)
    assert found.scenarios == 1000 and found.undercut == 0
    assert found.min_gaps.min() >= cert.min_gap and 1.0 <= found.ratio <= 2.0
    seq = AttackSequence.from_mask(found.worst_mask, sampling_time=zoh.model.T)
    assert SHORT.contains(seq)
    run = simulate_sumo(
        zoh.K, topology=zoh.topology, model=zoh.model, trigger=zoh.trigger,
        attack=(seq, GainAttack(attacked_kv=zoh.attacked_kv)),
        initial_state=found.worst_initial_state, spacing=cert.spacing, steps=found.steps,
        vehicle_length=LENGTH, stop_at_collision=True,
    )  # fmt: skip
    assert not run.collided and run.states.shape[0] == found.steps + 1
    centre = run.states[:, :-1, 0] - run.states[:, 1:, 0]
    assert centre.min() >= cert.min_gap
    # SUMO is the plant the design was certified for: the same smallest gap to rounding
    assert centre.min() == pytest.approx(found.min_gap, abs=1e-9)
