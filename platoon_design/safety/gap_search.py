"""A worst-case search of admissible attacks in simulation, against a :class:`GapCertificate`.

:func:`worst_case_gaps` runs :func:`~platoon_design.simulate_batch` over schedules of the
certificate's attack class (random, periodic at every phase, front-loaded, greedy on ``V``)
and initial states on the certified level set, for the smallest gap actually reached: a
lower bound on the worst case, from above, that the certified minimum gap must not exceed
(:mod:`platoon_design.safety.gaps` states the certificate and its conventions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_int, check_type
from ..attacks import AttackSequence, DwellTime, GainAttack
from ._gap_source import _class_object, _Source, _source
from .gaps import GapCertificate, _errors_of_states, _leader_bound, spacing_rows

__all__ = ["GapSearch", "worst_case_gaps"]


@dataclass(frozen=True, eq=False)
class GapSearch(_serial.Record):
    """The smallest gaps a worst-case search of admissible attacks reached in simulation.

    Attributes
    ----------
    scenarios : int
        Runs of :func:`~platoon_design.simulate_batch` (one schedule and one initial state
        each, every initial state at the certificate's level ``V(0)``).
    steps : int
    min_gap : float
        Smallest gap over every run, step and follower (m).
    compression : float
        ``spacing − min_gap`` (m).
    certified_compression : float
        The certificate's ``max_i error_bounds_i`` (m).
    ratio : float
        ``certified_compression / compression`` (``≥ 1`` unless the certificate is refuted).
    undercut : int
        Runs whose smallest gap is below the certified one (``1e-9`` relative slack).
    min_gaps : ndarray (scenarios,)
        Smallest gap of every run.
    worst_mask : ndarray of bool (steps,)
        The attack schedule of the worst run.
    worst_initial_state : ndarray (N+1, 2)
    kinds : dict
        Runs per kind of schedule (``"random"``, ``"front"``, ``"greedy"``, ``"periodic"``).
    """

    scenarios: int
    steps: int
    min_gap: float
    compression: float
    certified_compression: float
    ratio: float
    undercut: int
    min_gaps: np.ndarray = field(repr=False)
    worst_mask: np.ndarray = field(repr=False)
    worst_initial_state: np.ndarray = field(repr=False)
    kinds: dict = field(repr=False, default_factory=dict)


def _dwell_random(a: int, g: int, steps: int, count: int, rng) -> np.ndarray:
    """``count`` random admissible ``D(a, g)`` masks: lengths in 1..a, gaps g..2g+a, random
    first start in 0..g (vectorised over the masks, a loop over attacks only)."""
    masks = np.zeros((count, steps), dtype=bool)
    start = rng.integers(0, g + 1, size=count)
    t = np.arange(steps)
    while np.any(start < steps):
        length = rng.integers(1, a + 1, size=count)
        # full-length attacks are the dangerous ones: take them half of the time
        length = np.where(rng.random(count) < 0.5, a, length)
        masks |= (t[None] >= start[:, None]) & (t[None] < (start + length)[:, None])
        start = (
            start + length + g + rng.integers(0, g + a + 1, size=count) * (rng.random(count) < 0.5)
        )
    return masks


def _dwell_periodic(a: int, g: int, steps: int, shift: int) -> np.ndarray:
    t = np.arange(steps) - shift
    return (t >= 0) & (t % (a + g) < a)


def _loop_matrices(src: _Source, n: int):
    top = src.topology
    H = np.asarray(top.H, dtype=float)
    A, B = np.asarray(src.model.A, float), np.asarray(src.model.B, float)
    K = src.K
    Kg = K if src.attack is None else src.attack.attacked_gain(K)
    tmask = np.ones(n, bool) if src.attack is None else src.attack.target_mask(n)
    safe = np.kron(np.eye(n), A) - np.kron(H, B @ K)
    D = np.diag(tmask.astype(float))
    att = np.kron(np.eye(n), A) - np.kron(D @ H, B @ Kg) - np.kron((np.eye(n) - D) @ H, B @ K)
    return safe, att


def _greedy_dwell(safe, att, P, a, g, steps, d0) -> np.ndarray:
    """The schedule that, from ``d0``, attacks whenever allowed and it raises ``V`` more than a
    safe step would (the linear loop with broadcasts every step decides)."""
    mask = np.zeros(steps, dtype=bool)
    d, run, since = d0.copy(), 0, g  # run: current attack length; since: safe steps since
    for t in range(steps):
        can = (run > 0 and run < a) or (run == 0 and since >= g)
        ds, da = safe @ d, att @ d
        if can and da @ P @ da >= ds @ P @ ds:
            mask[t], d, run, since = True, da, run + 1, 0
        else:
            d, since = ds, since + 1
            run = 0
    return mask


def worst_case_gaps(
    certificate: GapCertificate,
    design,
    *,
    scenarios: int = 1000,
    steps: int | None = None,
    rng=0,
    topology=None,
    leader=None,
    initial_state=None,
) -> GapSearch:
    r"""Search admissible attacks and initial states for the smallest gap, in simulation.

    Every run is one :func:`~platoon_design.simulate_batch` scenario with the design's own
    static rule and gain attack and ``control="every_step"``. Schedules of a dwell class
    ``D(a, g)``: random admissible ones, the periodic worst (``a`` on, ``g`` off) at every
    phase, attacks from step 0, and greedy ones (attack whenever allowed and it raises ``V``
    more than a safe step); of a budget: :func:`~platoon_design.simulation.random_attack_masks`
    (the first scenario of each draw attacks from step 0 as long as allowed). For each schedule
    the initial state is chosen on the certificate's initial ellipsoid ``{δᵀPδ = V(0)}`` to
    maximise the compression of the linear loop (broadcasts every step) at the step and follower
    where that schedule compresses most: ``δ(0) = −√V(0)·P⁻¹Φ_kᵀc_i/√(c_iᵀΦ_kP⁻¹Φ_kᵀc_i)``;
    or, with ``initial_state``, every schedule starts from that one state (a search over the
    schedules only, from a state the certificate covers). The gaps themselves are measured by
    the simulator with the real trigger.

    Parameters
    ----------
    certificate : GapCertificate
    design : CoDesign, TriggeringDesign or ModalCertificate
        The design the certificate was built from (its loop is simulated).
    scenarios : int, default 1000
    steps : int, optional
        Horizon; default ``3(a + g)`` for a dwell class, 400 otherwise.
    rng : int or Generator
    topology : Topology, optional
        Needed for a :class:`ModalCertificate`.
    leader : LeaderProfile, optional
        A leader manoeuvre shared by every run (its ``|a_0|`` must not exceed the
        certificate's ``leader_bound``).
    initial_state : array_like (N+1, 2), optional
        Absolute initial state (leader first) shared by every run instead of the adversarial
        ones; its ``V`` must not exceed the certificate's ``V(0)`` (else ``ValueError``: the
        certificate says nothing about it).

    Returns
    -------
    GapSearch
    """
    from ..simulation import LeaderProfile, random_attack_masks, simulate_batch

    check_type("certificate", certificate, GapCertificate)
    src = _source(design, None)
    if topology is not None:
        src = _Source(**{**src.__dict__, "topology": topology})
    if src.topology is None:
        raise ValueError("topology is required to simulate a ModalCertificate")
    if not np.allclose(src.P, certificate.P, rtol=1e-12, atol=0):
        raise ValueError("design: not the design the certificate was built from (P differs)")
    check_type("leader", leader, LeaderProfile, allow_none=True)
    if leader is not None and _leader_bound(leader) > certificate.leader_bound * (1 + 1e-12):
        raise ValueError(
            f"leader: |a_0| up to {_leader_bound(leader):g} exceeds the certificate's "
            f"leader_bound {certificate.leader_bound:g}"
        )
    scenarios = check_int("scenarios", scenarios, low=1)
    gen = np.random.default_rng(rng)
    n, cls = certificate.n, certificate.attack_class
    dwell = cls is not None and cls["kind"] == "dwell"
    if steps is None:
        steps = 3 * (cls["max_attack"] + cls["min_gap"]) if dwell else 400
    steps = check_int("steps", steps, low=1)
    safe, att = _loop_matrices(src, n)
    P, V0 = certificate.P, certificate.initial_level
    kinds: dict = {}
    if cls is None:
        masks = np.zeros((scenarios, steps), dtype=bool)
        kinds["none"] = scenarios
    elif dwell:
        a, g = cls["max_attack"], cls["min_gap"]
        periodic = [_dwell_periodic(a, g, steps, s) for s in range(min(a + g, scenarios // 4))]
        front = [_dwell_periodic(a, g + k, steps, 0) for k in range(min(20, scenarios // 20))]
        # greedy from the directions that maximise each follower's compression at t = 0
        Pinv_c = np.linalg.solve(P, spacing_rows(n).T)
        greedy = [_greedy_dwell(safe, att, P, a, g, steps, -Pinv_c[:, i]) for i in range(n)] + [
            _greedy_dwell(safe, att, P, a, g, steps, Pinv_c[:, i]) for i in range(n)
        ]
        if initial_state is not None:  # and greedy from the given state itself
            d_given = _given_initial_states(initial_state, 1, P, V0, n, certificate.spacing)
            d_given = _errors_of_states(d_given, n, certificate.spacing)[0]
            greedy.append(_greedy_dwell(safe, att, P, a, g, steps, d_given))
        rest = max(0, scenarios - len(periodic) - len(front) - len(greedy))
        parts = [np.array(x, dtype=bool).reshape(-1, steps) for x in (periodic, front, greedy)]
        parts.append(_dwell_random(a, g, steps, rest, gen))
        masks = np.concatenate(parts)[:scenarios]
        kinds = {"periodic": len(periodic), "front": len(front), "greedy": len(greedy),
                 "random": rest}  # fmt: skip
    else:
        budget = _class_object(cls)
        masks = random_attack_masks(budget, steps, scenarios, gen, sampling_time=src.model.T)
        L = budget.per_step(src.model.T).max_length
        masks[0] = False
        masks[0, :L] = True
        kinds = {"random": scenarios - 1, "front": 1}
    _check_admissible(masks, cls, src.model.T)
    if initial_state is None:
        x0 = _worst_initial_states(masks, safe, att, P, V0, n, certificate.spacing)
    else:
        x0 = _given_initial_states(initial_state, masks.shape[0], P, V0, n, certificate.spacing)
    res = simulate_batch(
        src.topology, src.K, trigger=src.trigger,
        attack=(masks, src.attack if src.attack is not None else GainAttack()),
        initial_state=x0, steps=steps, spacing=certificate.spacing, model=src.model,
        leader=leader, gaps=True,
    )  # fmt: skip
    gaps = np.asarray(res.min_gap, dtype=float)
    k = int(np.argmin(gaps))
    comp = certificate.spacing - float(gaps[k])
    tol = 1e-9 * max(1.0, abs(certificate.min_gap))
    return GapSearch(
        scenarios=int(masks.shape[0]), steps=steps, min_gap=float(gaps[k]), compression=comp,
        certified_compression=certificate.compression,
        ratio=certificate.compression / comp if comp > 0 else math.inf,
        undercut=int(np.count_nonzero(gaps < certificate.min_gap - tol)), min_gaps=gaps,
        worst_mask=masks[k].copy(), worst_initial_state=x0[k].copy(), kinds=kinds,
    )  # fmt: skip


def _check_admissible(masks, cls, T) -> None:
    """Every searched schedule belongs to the class (a search outside it proves nothing)."""
    from ..simulation import masks_satisfy

    if cls is None:
        ok = not masks.any()
    elif cls["kind"] == "dwell":
        c = DwellTime(cls["max_attack"], cls["min_gap"])
        ok = all(c.contains(AttackSequence.from_mask(m, sampling_time=T)) for m in masks)
    else:
        ok = bool(masks_satisfy(masks, _class_object(cls), T).all())
    if not ok:
        raise RuntimeError("worst_case_gaps built a schedule outside the attack class (a bug)")


def _given_initial_states(x, count, P, V0, n, spacing) -> np.ndarray:
    """``initial_state`` checked (shape, finite, ``V ≤ V(0)``) and repeated for every run."""
    x = np.asarray(x, dtype=float)
    if x.shape != (n + 1, 2) or not np.all(np.isfinite(x)):
        raise ValueError(f"initial_state must be a finite ({n + 1}, 2) array, got {x.shape}")
    d = _errors_of_states(x[None], n, spacing)[0]
    v = float(d @ P @ d)
    if v > V0 * (1 + 1e-9) + 1e-12:
        raise ValueError(
            f"initial_state: V = {v:.6g} exceeds the certificate's initial level {V0:.6g}"
        )
    return np.broadcast_to(x, (count, n + 1, 2)).copy()


def _worst_initial_states(masks, safe, att, P, V0, n, spacing) -> np.ndarray:
    """Per schedule, the initial state on ``{δᵀPδ = V0}`` that maximises the linear loop's
    largest compression ``−c_iᵀΦ_kδ(0)`` over steps ``k`` and followers ``i`` (vectorised over
    schedules in chunks of at most 2·10⁶ matrix entries; a loop over steps)."""
    S = masks.shape[0]
    chunk = max(1, 2_000_000 // (2 * n) ** 2)
    d0 = np.concatenate(
        [_worst_errors(masks[lo : lo + chunk], safe, att, P, V0, n) for lo in range(0, S, chunk)]
    )
    x0 = np.zeros((S, n + 1, 2))
    x0[:, 0] = [0.0, 12.0]
    x0[:, 1:] = d0.reshape(S, n, 2) + x0[:, :1]
    x0[:, 1:, 0] -= spacing * np.arange(1, n + 1)
    return x0


def _worst_errors(masks, safe, att, P, V0, n) -> np.ndarray:
    """The stacked ``δ(0)`` ``(S, 2N)`` of :func:`_worst_initial_states` for one chunk."""
    S, steps = masks.shape
    C = spacing_rows(n)
    Linv = np.linalg.inv(np.linalg.cholesky(P))
    Phi = np.broadcast_to(np.eye(2 * n), (S, 2 * n, 2 * n)).copy()
    best = np.zeros((S,))
    best_row = np.broadcast_to(C[0], (S, 2 * n)).copy()
    for t in range(steps + 1):
        R = C[None] @ Phi  # (S, N, 2N): rows c_iᵀΦ_k
        Y = Linv[None] @ np.swapaxes(R, 1, 2)  # (S, 2N, N): L⁻¹Φ_kᵀc_i
        val = np.einsum("sji,sji->si", Y, Y)
        i = val.argmax(axis=1)
        v = val[np.arange(S), i]
        up = v > best
        best[up] = v[up]
        best_row[up] = R[up, i[up], :]
        if t == steps:
            break
        Phi = np.where(masks[:, t, None, None], att[None], safe[None]) @ Phi
    return -np.sqrt(V0) * np.linalg.solve(P, best_row.T).T / np.sqrt(best)[:, None]
