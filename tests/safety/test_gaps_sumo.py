"""Certified gaps under attack, confirmed in SUMO: the worst attack found keeps the gap above
the certified minimum, and a design the bound does not clear collides in SUMO.

The design is the paper's scenario co-design of ``test_gaps.py`` (BD, N = 6, T = 0.2, every
follower attacked with ``k_v = 3.25``, the reference attack's class D(12, 88)), loaded from
``data/paper_codesign.json`` and re-checked on load; the last test takes what ``co_design``
returns today (``data/paper_codesign_current.json``). SUMO's vehicles are the exact ZOH double
integrator (``p⁺ = p + Tv + T²u/2``), not the toolbox's model (1) the certificate is proved
for (``p⁺ = p + Tv``): SUMO is the independent check here, not the proof. Gaps below are centre
to centre (the certificate's convention), read from the states SUMO reported; SUMO's own
``min_gap`` is bumper to bumper (``vehicle_length`` less).
"""

from __future__ import annotations

import json
import pathlib

import libsumo  # noqa: F401  (the sumo extra is part of the test extra: a missing SUMO fails loudly)
import numpy as np
import pytest

from platoon_design import GainAttack
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import CoDesign
from platoon_design.safety.gap_search import worst_case_gaps
from platoon_design.safety.gaps import certified_gaps
from platoon_design.simulation import simulate_batch
from platoon_design.sumo import simulate_sumo

DATA = pathlib.Path(__file__).parent / "data" / "paper_codesign.json"
REF = DwellTime.from_sequence(AttackSequence.reference())
LENGTH = 4.0  # vehicle length (m): SUMO's default in simulate_sumo


@pytest.fixture(scope="module")
def paper():
    return CoDesign.from_dict(json.loads(DATA.read_text()))


def _sumo(paper, mask, x0, spacing):
    """Replay one schedule from one state in SUMO (stops at SUMO's first collision)."""
    seq = AttackSequence.from_mask(mask, sampling_time=paper.model.T)
    return simulate_sumo(
        paper.K, topology=paper.topology, model=paper.model, trigger=paper.trigger,
        attack=(seq, GainAttack(attacked_kv=paper.attacked_kv)), initial_state=x0,
        spacing=spacing, steps=mask.size, vehicle_length=LENGTH, stop_at_collision=True,
    )  # fmt: skip


def _centre_gaps(states):
    return states[:, :-1, 0] - states[:, 1:, 0]


def test_worst_attack_found_keeps_the_certified_gap_in_sumo(paper):
    """‖δ(0)‖₂ ≤ 1 at 20 m spacing: certified collision-free over D(12, 88); the worst of
    1000 searched attacks, replayed in SUMO, stays above the certified minimum gap."""
    cert = certified_gaps(paper, REF, initial_error_bound=1.0, vehicle_length=LENGTH)
    assert cert.collision_free and cert.min_gap > LENGTH
    found = worst_case_gaps(cert, paper, scenarios=1000, rng=0)
    assert found.undercut == 0 and 1.0 <= found.ratio <= 2.0
    assert REF.contains(AttackSequence.from_mask(found.worst_mask, sampling_time=paper.model.T))
    run = _sumo(paper, found.worst_mask, found.worst_initial_state, cert.spacing)
    assert not run.collided and run.states.shape[0] == found.steps + 1
    gaps = _centre_gaps(run.states)
    assert gaps.min() >= cert.min_gap
    assert run.min_gap == pytest.approx(gaps.min() - LENGTH, abs=1e-6)
    # SUMO (ZOH plant) and the toolbox's model agree on the worst run's smallest gap to 1 %
    assert gaps.min() == pytest.approx(found.min_gap, rel=1e-2)


def _closing(spacing, closing_speed=3.0, speed=20.0):
    """The formation at ``spacing`` with follower ``i`` ``i·closing_speed`` faster than the
    leader: every vehicle closes on its predecessor at ``closing_speed``."""
    x = np.zeros((7, 2))
    x[:, 1] = speed
    x[1:, 0] = -spacing * np.arange(1, 7)
    x[1:, 1] += closing_speed * np.arange(1, 7)
    return x


def test_a_design_the_bound_does_not_clear_collides_in_sumo(paper):
    """8 m spacing, every vehicle closing at 3 m/s: the certified minimum gap is below the
    vehicle length (the bound says a collision may happen), the schedules searched from that
    state reach a gap below it in simulate_batch, and SUMO reports the collision."""
    spacing = 8.0
    x0 = _closing(spacing)
    assert _centre_gaps(x0[None]).min() > LENGTH  # every bumper gap is open at t = 0
    cert = certified_gaps(paper, REF, initial_states=x0, spacing=spacing, vehicle_length=LENGTH)
    assert not cert.collision_free and cert.min_gap < LENGTH
    found = worst_case_gaps(cert, paper, scenarios=200, rng=0, initial_state=x0)
    assert found.undercut == 0 and found.min_gap >= cert.min_gap
    assert found.min_gap < LENGTH  # the toolbox's simulator collides ...
    np.testing.assert_array_equal(found.worst_initial_state, x0)
    run = _sumo(paper, found.worst_mask, x0, spacing)
    assert run.collided  # ... and so does SUMO
    step, collider, victim = run.collisions[0]
    assert collider == victim + 1  # a follower runs into its predecessor
    assert cert.gaps()[collider - 1] < LENGTH  # where the bound says it may
    # the centre gap SUMO reports at the collision step is below the vehicle length
    assert _centre_gaps(run.states)[step, victim] < LENGTH
    # the same state at a spacing the found compression clears: no collision in SUMO
    wide = spacing + (spacing - found.min_gap)
    safe = _sumo(paper, found.worst_mask, _closing(wide), wide)
    assert not safe.collided


def test_given_initial_state_must_be_covered(paper):
    cert = certified_gaps(paper, REF, initial_error_bound=1.0)
    far = _closing(20.0, closing_speed=5.0)
    with pytest.raises(ValueError, match="initial_state"):
        worst_case_gaps(cert, paper, scenarios=5, initial_state=far)
    with pytest.raises(ValueError, match="initial_state"):
        worst_case_gaps(cert, paper, scenarios=5, initial_state=np.zeros((6, 2)))
    # a covered state: every run starts there, and the gaps are the simulator's own
    x0 = _closing(20.0, closing_speed=0.05)
    found = worst_case_gaps(cert, paper, scenarios=20, rng=0, initial_state=x0)
    mask = found.worst_mask
    ref = simulate_batch(
        paper.topology, paper.K, trigger=paper.trigger,
        attack=(mask[None], GainAttack(attacked_kv=paper.attacked_kv)), initial_state=x0[None],
        steps=mask.size, gaps=True,
    )  # fmt: skip
    assert found.min_gap == pytest.approx(float(ref.min_gap[0]), rel=1e-12)


def test_sumo_plant_is_not_the_certified_model(paper):
    """The certificate is proved for model (1) (``B = [0, T]``); SUMO's ZOH vehicles
    (``B = [T²/2, T]``) close another loop. Under the attack (broadcasts every step) the ZOH
    loop of this design is unstable while model (1)'s is not: SUMO's agreement above is a check
    over the searched (12-step) attacks, not a consequence of the certificate."""
    T = paper.model.T
    H = np.asarray(paper.topology.H, dtype=float)
    kp, kv = np.ravel(paper.K)

    def radius(B, gain_v):
        loop = np.kron(np.eye(6), paper.model.A) - np.kron(H, B @ np.array([[kp, gain_v]]))
        return float(np.abs(np.linalg.eigvals(loop)).max())

    euler, zoh = np.array([[0.0], [T]]), np.array([[T * T / 2], [T]])
    np.testing.assert_allclose(paper.model.B, euler)
    assert radius(euler, kv) < 1 and radius(euler, paper.attacked_kv) < 1
    assert radius(zoh, kv) < 1 < radius(zoh, paper.attacked_kv)


def test_current_codesign_is_certified_on_the_model_and_departs_in_sumo():
    """What ``co_design`` returns for the paper's scenario since the nested gain lattice
    (``data/paper_codesign_current.json``, K = [10, 3.03], re-checked on load): its certified
    gap over D(12, 88) holds against 1000 searched attacks within 2× on model (1); SUMO's ZOH
    loop of that gain is unstable even without attack, and SUMO's platoon collides below the
    certified minimum — the obstruction to confirming this design in SUMO is the plant, not
    the certificate."""
    from platoon_design.simulation import paper_initial_state

    cur = CoDesign.from_dict(json.loads((DATA.parent / "paper_codesign_current.json").read_text()))
    cert = certified_gaps(cur, REF, initial_states=paper_initial_state(6))
    found = worst_case_gaps(cert, cur, scenarios=1000, rng=0)
    assert found.undercut == 0 and found.min_gaps.min() >= cert.min_gap
    assert 1.0 <= found.ratio <= 2.0
    small = certified_gaps(cur, REF, initial_error_bound=1.0, vehicle_length=LENGTH)
    assert small.collision_free
    T = cur.model.T
    H = np.asarray(cur.topology.H, dtype=float)
    zoh = np.kron(np.eye(6), cur.model.A) - np.kron(H, np.array([[T * T / 2], [T]]) @ cur.K)
    assert np.abs(np.linalg.eigvals(zoh)).max() > 1
    x0 = worst_case_gaps(small, cur, scenarios=20, rng=0).worst_initial_state
    run = _sumo(cur, np.zeros(300, dtype=bool), x0, small.spacing)
    assert run.collided and _centre_gaps(run.states).min() < small.min_gap
