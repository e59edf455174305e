"""Issue 22: why N = 20 range 2 and N = 100 range 3 miss their targets, computed.

Every reference is written here: ``H`` of the chain topologies by hand, the dense
vehicle-coordinate loop (``np.kron``), an admissible-error falsifier (``e_t = Θ_tδ_t`` with
``‖Θ_t‖ ≤ √σλ/(1 + √σλ)``, so that ``‖e‖ ≤ √σλ‖δ + e‖`` holds on every step), and the
closed-form rate limit of the slowest mode.

* **N = 20, range 2** (stop 27's design, the path, ``K = [0.4472, 1.633]``): the mode of the
  largest ``λ`` alone (a relaxation of the joint certificate) bounds the episode ``σ``; at
  twice that bound an admissible error sequence makes the worst periodic schedule's period
  map expand (ρ > 1), checked on the dense 40-state loop against the per-vehicle rule: no
  certificate that holds for every error the trigger admits (of any form, not only the
  episode family) certifies that ``σ``, and the reference attack's broadcasts there exceed 250.
* **Consensus within 500 steps**: for any gain that keeps the ``λ_max`` mode stable,
  ``det(A − λBK) = 1 − λT(k_v − Tk_p/2)``, so ``ρ(A − λ_min BK) ≥ √(1 − 2λ_min/λ_max)``; on the
  chain topologies the searches pick this leaves, after 500 steps, most of a worst initial
  error in the slowest mode (N = 100). The brute force over gains is the reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _episode_dense import interleaved_chains

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.attacks import AttackSequence
from platoon_design.codesign import _episode as ep
from platoon_design.codesign._inputs import _scenarios
from platoon_design.simulation import StaticTrigger, simulate, simulate_batch
from platoon_design.triggering.modal import mode_sigma_limit

MODEL = PlatoonModel()
T = MODEL.sampling_time
A_, G_ = 12, 88  # the reference attack's class D(12, 88)
KV_ATTACK = 3.25
#: stop 27's N = 20 range 2 episode design (an input here: every figure is recomputed)
K20 = np.array([[0.447213595499958, 1.6332017562886403]])


def chain_edges(n: int, r: int) -> list[tuple[int, int]]:
    """``r`` interleaved chains: the leader pins followers ``1 … r``, follower ``i`` talks to
    ``i + r`` (``r = 1``: the path)."""
    return [(0, k) for k in range(1, r + 1)] + [(i, i + r) for i in range(1, n - r + 1)]


def falsify(lam: float, K, Kg, sigma: float, iters: int = 60):
    """Admissible errors ``e_t = Θ_tδ_t`` over one worst period (``a`` attacked, ``g`` safe
    steps) that maximise the period map's spectral radius (alternating forward/backward
    rank-one updates ``Θ_t = r·u vᵀ``, ``u ∝ E_tᵀy_{t+1}``, ``v ∝ x_t``, the maximiser of
    ``y_{t+1}ᵀ(M_t + E_tΘ_t)x_t`` over ``‖Θ_t‖ ≤ r``); ``(ρ, Θ)`` of the best sequence."""
    A, B = MODEL.A, MODEL.B
    r = math.sqrt(sigma) * lam / (1.0 + math.sqrt(sigma) * lam)
    n = A_ + G_
    Ms = np.array([A - lam * B @ (Kg if t < A_ else K) for t in range(n)])
    Es = np.array([-lam * B @ (Kg if t < A_ else K) for t in range(n)])

    def dominant(P):
        w, V = np.linalg.eig(P)
        v = V[:, int(np.argmax(np.abs(w)))]
        v = v * np.exp(-1j * np.angle(v[int(np.argmax(np.abs(v)))]))
        return float(np.max(np.abs(w))), np.real(v)

    Th = np.zeros((n, 2, 2))
    best = (0.0, Th.copy())
    for _ in range(iters):
        steps = Ms + Es @ Th
        P = np.eye(2)
        for t in range(n):
            P = steps[t] @ P
        rho, x = dominant(P)
        _, y = dominant(P.T)
        if rho > best[0]:
            best = (rho, Th.copy())
        xs = [x]
        for t in range(n):
            z = steps[t] @ xs[-1]
            xs.append(z / np.linalg.norm(z))
        for t in range(n - 1, -1, -1):
            u = Es[t].T @ y
            Th[t] = r * np.outer(u / np.linalg.norm(u), xs[t])
            y = (Ms[t] + Es[t] @ Th[t]).T @ y
            y = y / np.linalg.norm(y)
    return best


def alone(lam: float, K, Kg, sigma: float) -> bool:
    """The episode certificate of D(12, 88) for mode ``λ`` alone (its own multipliers)."""
    out = ep._solve(np.array([lam]), MODEL.A, MODEL.B, K, Kg, A_, G_, sigma, 1.0 - ep.THETA)
    return out is not None


@pytest.fixture(scope="module")
def n20():
    H = interleaved_chains(20, 1)
    top = Topology.from_edges(20, chain_edges(20, 1))
    np.testing.assert_array_equal(np.asarray(top.H, dtype=float), H)
    w, U = np.linalg.eigh(H)
    Kg = K20.copy()
    Kg[0, 1] = KV_ATTACK
    lam = float(w[-1])
    # log-bisection of the λ_max mode alone (the relaxation bounds every joint certificate)
    # below the closed-form σ*(λ_max) of its safe steps (the R → R edge alone needs σ < σ*)
    sigma_star = hi = float(mode_sigma_limit(K20, [lam], model=MODEL)[0])
    lo = hi / 64.0
    assert not alone(lam, K20, Kg, hi) and alone(lam, K20, Kg, lo)
    for _ in range(6):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if alone(lam, K20, Kg, mid) else (lo, mid)
    return {"top": top, "H": H, "U": U, "Kg": Kg, "lam": lam, "bound": lo, "fail": hi,
            "sigma_star": sigma_star}  # fmt: skip


def test_n20_range2_falsified_sigma_is_refused_by_the_episode_certificate(n20):
    """At σ_f = σ*(λ_max)/4 (the closed form of the safe steps, not the episode code) an
    admissible error sequence makes the worst periodic schedule diverge on the dense 40-state
    loop under the per-vehicle rule; the episode certificate of that mode (a relaxation of
    the joint one) must fail there, and its bound is within 4× of σ_f."""
    H, U, lam, Kg = n20["H"], n20["U"], n20["lam"], n20["Kg"]
    sigma_f = n20["sigma_star"] / 4.0
    rho, Th = falsify(lam, K20, Kg, sigma_f)
    assert rho > 1.5
    assert not alone(lam, K20, Kg, sigma_f)  # sound: no certificate at a falsified σ
    assert n20["bound"] >= sigma_f / 4.0  # and not far below it
    # dense 40-state loop, δ₀ = u_max ⊗ (dominant vector of the falsified period map)
    A, B = MODEL.A, MODEL.B
    N = H.shape[0]
    P = np.eye(2)
    for t in range(A_ + G_):
        Kt = Kg if t < A_ else K20
        P = (A - lam * B @ Kt - lam * B @ Kt @ Th[t]) @ P
    w, V = np.linalg.eig(P)
    k = int(np.argmax(np.abs(w)))
    assert abs(w[k].imag) < 1e-9 * abs(w[k])  # a real dominant eigenvalue: ‖δ‖ grows by ρ
    delta = np.kron(U[:, -1], np.real(V[:, k]))
    starts = [float(np.linalg.norm(delta))]
    for t in range(3 * (A_ + G_)):
        Kt = Kg if t % (A_ + G_) < A_ else K20
        e = np.kron(np.eye(N), Th[t % (A_ + G_)]) @ delta
        qhat = -np.kron(H, np.eye(2)) @ (delta + e)
        ei, qi = e.reshape(N, 2), qhat.reshape(N, 2)
        scale = float(np.sum(qi**2))
        # the per-vehicle rule ‖e_i‖² ≤ σ‖q̂_i‖² (rounding allowance relative to the total)
        assert np.all(np.sum(ei**2, 1) <= sigma_f * np.sum(qi**2, 1) + 1e-12 * scale)
        delta = np.kron(np.eye(N), A) @ delta - np.kron(H, B @ Kt) @ (delta + e)
        if (t + 1) % (A_ + G_) == 0:
            starts.append(float(np.linalg.norm(delta)))
    growth = np.array(starts[1:]) / np.array(starts[:-1])
    np.testing.assert_allclose(growth, rho, rtol=1e-6)


def test_n20_range2_episode_bound_is_falsified_within_2x(n20):
    """Twice the λ_max mode's episode bound is already falsified (the family is within 2× of
    every certificate of the admitted-error model for this mode)."""
    rho, _ = falsify(n20["lam"], K20, n20["Kg"], 2.0 * n20["fail"])
    assert rho > 1.0


def test_n20_range2_broadcasts_above_250_below_the_falsified_sigma(n20):
    """The reference attack's broadcasts (co_design's scenario, predictor hold) for this gain
    at every σ of a log grid up to the falsified σ_f exceed 250: no certificate of the
    admitted-error model brings this design to the target."""
    sigma_f = n20["sigma_star"] / 4.0
    x0 = _scenarios(20, 500, None, 0, MODEL)[0]
    mask = np.asarray(AttackSequence.reference(500).mask, dtype=bool)
    counts = []
    for s in np.geomspace(sigma_f / 100.0, sigma_f, 8):
        r = simulate_batch(
            n20["top"], K20, trigger=StaticTrigger(float(s)), attack=(mask[None], GainAttack()),
            steps=500, initial_state=x0[None], model=MODEL, hold="predictor",
        )  # fmt: skip
        counts.append(float(np.asarray(r.counts, dtype=float)[0].mean()))
    assert min(counts) > 250.0
    # the batched count is simulate's (one point re-run one by one)
    one = simulate(
        n20["top"], K20, trigger=StaticTrigger(float(sigma_f)),
        attack=(AttackSequence.reference(500), GainAttack()), steps=500, initial_state=x0,
    )  # fmt: skip
    assert float(one.average_count) == counts[-1]


def _rho2(lam, kp, kv):
    """Spectral radius of ``A − λBK`` over broadcast gain arrays (dense eigvals)."""
    A, B = MODEL.A, MODEL.B
    K = np.stack([kp, kv], axis=-1)[..., None, :]
    M = A - lam * (B @ K)
    return np.max(np.abs(np.linalg.eigvals(M)), axis=-1)


@pytest.mark.parametrize("n, r", [(20, 1), (20, 2), (100, 2), (100, 3)])
def test_slowest_mode_rate_limit(n, r):
    """``ρ(A − λ_min BK) ≥ √(1 − 2λ_min/λ_max)`` for every gain keeping the ``λ_max`` mode
    stable (brute force on a dense gain grid, which also comes within 1 % of it in ``1 − ρ``)."""
    lam = np.linalg.eigvalsh(interleaved_chains(n, r))
    lmin, lmax = float(lam[0]), float(lam[-1])
    bound = math.sqrt(1.0 - 2.0 * lmin / lmax)
    kp, kv = np.meshgrid(np.geomspace(1e-4, 20.0, 100), np.linspace(0.0, 3.0, 801))
    stable = _rho2(lmax, kp, kv) < 1.0
    rho_min = _rho2(lmin, kp, kv)[stable]
    assert rho_min.min() >= bound - 1e-12
    assert 1.0 - rho_min.min() >= 0.99 * (1.0 - bound)
    if n == 100:
        # a worst initial error in the slowest mode keeps more than half its size in 500
        # steps (‖M^t‖ ≥ ρ(M)^t): no consensus from errors of metres per second to 1e-2
        assert bound**500 > 0.5


def test_n100_range3_no_gain_reaches_consensus_time_triggered():
    """co_design's scenario at N = 100 on both range-3 chain topologies, σ = 0 (every step a
    broadcast), with and without the reference attack: no gain of a Lemma 1 grid gets
    ``max_i |v_i − v_0|`` below the docs' 1e-2 within 500 steps."""
    x0 = _scenarios(100, 500, None, 0, MODEL)[0]
    mask = np.asarray(AttackSequence.reference(500).mask, dtype=bool)
    # the harness can see consensus: a short platoon of the same kind reaches it
    x5 = _scenarios(5, 500, None, 0, MODEL)[0]
    res = simulate_batch(
        Topology.from_edges(5, chain_edges(5, 1)), np.array([[0.5, 1.0]]),
        trigger=StaticTrigger(0.0), attack=None, steps=500, initial_state=x5[None],
        model=MODEL, hold="predictor",
    )  # fmt: skip
    assert np.all(np.isfinite(np.asarray(res.consensus_first, dtype=float)))
    for r in (2, 3):
        top = Topology.from_edges(100, chain_edges(100, r))
        lmax = float(np.linalg.eigvalsh(interleaved_chains(100, r))[-1])
        for kp in np.geomspace(0.02, 10.0, 4):
            for f in (0.2, 0.5, 0.8):
                lo, hi = T * kp, 2.0 / (T * lmax) + T * kp / 2.0  # Lemma 1's window
                if not hi > lo:
                    continue
                K = np.array([[kp, lo + f * (hi - lo)]])
                res = simulate_batch(
                    top, K, trigger=StaticTrigger(0.0),
                    attack=(np.stack([mask, np.zeros_like(mask)]), GainAttack()), steps=500,
                    initial_state=np.stack([x0, x0]), model=MODEL, hold="predictor",
                )  # fmt: skip
                assert not np.any(np.isfinite(np.asarray(res.consensus_first, dtype=float)))


def test_every_range_r_topology_has_a_slow_mode():
    """For any links within ``|i − j| ≤ r`` (leader at 0) and any positive weights,
    ``λ_min/λ_max ≤ r(r+1)(2r+1)/(N(2N+1))`` (Rayleigh quotients: ``x_i = i`` for ``λ_min``;
    a unit vector on the heaviest link or pin for ``λ_max``), checked on random weighted link
    sets; at N = 100, r = 3 the rate limit then keeps a worst slow-mode error above
    ``10⁻²/E(0)`` of co_design's scenario for more than 500 steps, whatever the topology."""
    from platoon_design.mitigation import BandwidthLimits

    rng = np.random.default_rng(0)
    for n, r in ((20, 2), (100, 3)):
        ratio = r * (r + 1) * (2 * r + 1) / (n * (2 * n + 1))
        links = BandwidthLimits(r).candidate_links(n)
        for _ in range(20):
            path = {(i, i + 1) for i in range(n)}  # connected (a path is within range)
            keep = sorted(path | {lk for lk in links if rng.random() < 0.6})
            w = rng.uniform(0.1, 3.0, len(keep))
            top = Topology.from_edges(n, [(i, j, x) for (i, j), x in zip(keep, w, strict=True)])
            lam = np.linalg.eigvalsh(np.asarray(top.H, dtype=float))
            assert lam[0] / lam[-1] <= ratio * (1 + 1e-12)
    x0 = _scenarios(100, 500, None, 0, MODEL)[0]
    e0 = float(np.max(np.abs(x0[1:, 1] - x0[0, 1])))  # E(0) = max_i |v_i − v_0|
    rate = math.sqrt(1.0 - 2.0 * 3 * 4 * 7 / (100 * 201))
    assert math.log(e0 / 1e-2) / -math.log(rate) > 500
