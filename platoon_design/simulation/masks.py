r"""Random admissible attack masks and their budgets, many scenarios at once.

Conventions
-----------
A mask is a boolean array over steps (``True``: the attack is active at that step); a batch
of masks has shape ``(scenarios, steps)``. Budgets are those of
:class:`~platoon_design.attacks.AttackBudget` (Assumptions 2 and 3), checked over every real
window, as :meth:`AttackSequence.satisfies <platoon_design.attacks.AttackSequence.satisfies>`
does for one sequence.
"""

from __future__ import annotations

import numpy as np

from .._checks import check_int, check_real, check_type
from ..attacks import AttackBudget, AttackSequence  # noqa: F401  (AttackSequence: doctests)
from ._plan import _rng, check_memory

__all__ = [
    "masks_satisfy",
    "masks_tightest",
    "random_attack_masks",
]


def masks_tightest(
    masks, budget: AttackBudget, sampling_time: float = 0.2
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest ``ζ₀`` (given ``budget.tau0``) and ``F₀`` (given ``budget.f0``) of each mask.

    The batched form of :meth:`AttackSequence.tightest`: suprema over every real window,
    attained at step boundaries (durations) and at launches (counts).

    Parameters
    ----------
    masks : array_like of bool, shape (B, steps)
    budget : AttackBudget
        Only ``tau0`` and ``f0`` are used.
    sampling_time : float, default 0.2

    Returns
    -------
    zeta, F : ndarray, shape (B,)
        Per mask, the smallest admissible ``ζ₀`` (s) and ``F₀``.
    """
    check_type("budget", budget, AttackBudget)
    T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
    m = np.asarray(masks, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"masks must have shape (scenarios, steps), got {m.shape}")
    b, steps = m.shape
    g = np.zeros((b, steps + 1))
    np.cumsum(m - budget.tau0, axis=1, out=g[:, 1:])
    zeta = np.maximum(0.0, (g - np.minimum.accumulate(g, axis=1)).max(axis=1) * T)
    launch = m.copy()
    launch[:, 1:] &= ~m[:, :-1]
    k = np.cumsum(launch, axis=1) - 1  # 0-based index of the launch at that step
    ft = budget.per_step(T).f * np.arange(steps)
    w = np.where(launch, k - ft, np.inf)
    v = np.where(launch, k + 1 - ft - np.minimum.accumulate(w, axis=1), -np.inf)
    F = np.maximum(0.0, v.max(axis=1)) if steps else np.zeros(b)
    return zeta, F


def masks_satisfy(
    masks, budget: AttackBudget, sampling_time: float = 0.2, *, rtol: float = 1e-12
) -> np.ndarray:
    """``True`` for each mask ``(B, steps)`` that satisfies Assumptions 2 and 3 over every window.

    Parameters
    ----------
    masks : array_like of bool, shape (B, steps)
    budget : AttackBudget
    sampling_time : float, default 0.2
    rtol : float
        Relative slack for rounding (as :meth:`AttackSequence.satisfies`).

    Returns
    -------
    ndarray of bool, shape (B,)

    Examples
    --------
    >>> b = AttackBudget.paper_example1()
    >>> ref = AttackSequence.reference().mask
    >>> masks_satisfy(np.stack([ref, np.ones(500, bool)]), b).tolist()
    [True, False]
    """
    zeta, F = masks_tightest(masks, budget, sampling_time)
    return (zeta <= budget.zeta0 * (1 + rtol) + 1e-12) & (F <= budget.F0 * (1 + rtol) + 1e-12)


def random_attack_masks(
    budget: AttackBudget,
    steps: int,
    scenarios: int,
    rng=None,
    *,
    sampling_time: float = 0.2,
    max_length: int | None = None,
    intensity: float = 1.0,
) -> np.ndarray:
    """``scenarios`` random admissible attack masks at once, shape ``(scenarios, steps)``.

    A greedy process run on all scenarios at once, one step at a time: at a free step an
    attack is launched with probability ``f₀T·intensity`` and a length drawn uniformly in
    ``[1, max_length]``; an attack continues while it has length left. A launch or a
    continuation happens only if the exact window conditions of Assumptions 2 and 3 still
    hold for every window ending at this step (running maximum-excess recursions), so every
    prefix, hence every mask, is admissible; each mask is verified again with
    :func:`masks_satisfy`. Defaults of ``max_length`` and the launch rate follow
    :meth:`AttackSequence.random`.

    Parameters
    ----------
    budget : AttackBudget
        Assumptions 2 and 3.
    steps, scenarios : int
        Horizon and number of masks.
    rng : int or numpy.random.Generator, optional
        Seed or generator.
    sampling_time : float, default 0.2
        ``T`` in seconds.
    max_length : int, optional
        Longest attack drawn, in steps (default ``⌊(ζ₀/T)/(1 − τ₀)⌋``).
    intensity : float, default 1
        Scales the launch rate ``f₀T`` up.

    Returns
    -------
    ndarray of bool, shape (scenarios, steps)

    Examples
    --------
    >>> b = AttackBudget.paper_example1()
    >>> m = random_attack_masks(b, 500, 200, 1)
    >>> m.shape, bool(masks_satisfy(m, b).all())
    ((200, 500), True)
    """
    check_type("budget", budget, AttackBudget)
    steps = check_int("steps", steps, low=0)
    B = check_int("scenarios", scenarios, low=1)
    T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
    intensity = check_real("intensity", intensity, low=0.0, low_open=True)
    rng = _rng(rng)
    check_memory(
        f"scenarios={B} × steps={steps}",
        B * steps * (1 + 8 + 4 + 1 + 1),
        "the random attack masks and their draws",
    )
    sb = budget.per_step(T)
    if max_length is None:
        max_length = sb.max_length
    max_length = check_int("max_length", max_length, low=1)
    p = min(1.0, sb.f * intensity)
    tau0, fT = sb.tau, sb.f
    zcap = sb.zeta * (1 + 1e-12) + 1e-12
    Fcap = budget.F0 * (1 + 1e-12) + 1e-12
    g = np.zeros(B)
    gmin = np.zeros(B)
    k = np.zeros(B)
    cmin = np.full(B, np.inf)
    remaining = np.zeros(B, dtype=np.int64)
    prev = np.zeros(B, dtype=bool)
    masks = np.zeros((steps, B), dtype=bool)
    draws = rng.random((steps, B)) < p  # launch attempts
    lengths = rng.integers(1, max_length + 1, (steps, B), dtype=np.int32)
    for t in range(steps):
        dur_ok = g + 1.0 - tau0 - gmin <= zcap
        cont = prev & (remaining > 0) & dur_ok
        c_new = np.minimum(cmin, k - fT * t)
        launch = ~prev & draws[t] & dur_ok & (k + 1.0 - fT * t - c_new <= Fcap)
        remaining = np.where(launch, lengths[t], remaining)
        k += launch
        cmin = np.where(launch, c_new, cmin)
        m = cont | launch
        remaining -= m
        masks[t] = m
        g += m - tau0
        np.minimum(gmin, g, out=gmin)
        prev = m
    out = np.ascontiguousarray(masks.T)
    if not masks_satisfy(out, budget, T).all():  # pragma: no cover - guaranteed by construction
        raise RuntimeError("random_attack_masks produced an inadmissible mask")
    return out


def stop_steps(masks: np.ndarray) -> np.ndarray:
    """For masks ``(steps, B)``: end (exclusive) of the attack interval containing each step.

    Entries at inactive steps equal the step itself.
    """
    steps = masks.shape[0]
    t = np.arange(steps, dtype=np.int64)[:, None]
    cand = np.where(masks, steps, t)
    return np.minimum.accumulate(cand[::-1], axis=0)[::-1]
