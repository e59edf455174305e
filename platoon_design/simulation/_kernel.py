r"""Fused per-step kernel (numba), used by :func:`simulate` and :func:`simulate_batch` when numba
is importable (extra ``fast``); the numpy step of :class:`._stepper._Stepper` is the fallback and
the reference.

Two compiled functions (:mod:`._kernel_jit`) run the very operations of :class:`._stepper._Stepper`
in the same order (the consistent decision in rounds, the dynamic ``μ`` update, the inputs,
the hold rule): :func:`._kernel_jit._run` for one scenario (step by step on vectors of length
``N``, recording the traces of :func:`simulate`), and :func:`._kernel_jit._run_vec` for a
batch, in chunks of :data:`CHUNK` scenarios with arrays ``(N, CHUNK)`` (the numpy layout;
ranges of chunks run on :func:`threads` threads, same bits whatever the split):
each pass over a chunk is one branch-free loop over scenarios that the compiler vectorises;
two decision rounds run on all columns (the second fused with the inputs), further rounds
column by column where a vehicle went on. Each is a short driver over phase helpers
(decision, ``μ``, inputs and tallies, propagation), in the order of :class:`._stepper._Stepper`.
``H`` is applied row by row in CSR order (the nonzeros of row ``i`` in column order), the batch's
rows padded with ``0·0`` terms to three per pass (:func:`ell_stack`), which leaves every sum's
bits unchanged. The only difference from the numpy path is the summation order of
``(H x)_i`` (BLAS may block it differently): results agree to rounding (tested to 1e-12 of
the run's scale), and a broadcast decision can only differ when ``‖e_i‖²`` and ``σ‖q̂_i‖²``
agree to the last bits — exact ties (e.g. ``0 ≥ 0`` when a vehicle and its neighbours have
just broadcast and the state is exactly at consensus) are computed exactly by both paths,
since the terms are formed by the same products and ``0·h`` sums are exact. On a diverging
run rounding is amplified and decisions can part after many steps (both paths are then
equally accurate).

Hot cases only: static, dynamic and periodic rules, both holds, both control modes, attacks
as masks, switches, the paper's double integrator, no envelope check, ``N ≤`` :data:`MAX_N`.
Everything else keeps the numpy path. ``PLATOON_DESIGN_NO_NUMBA=1`` in the environment, or setting :data:`ENABLED` to
``False``, forces the fallback.

This module holds the front ends (plain Python: the plan's parameters in the kernels' form);
all compiled code is in :mod:`._kernel_jit`, in one file because numba's cache is checked
against the source file of the cached function only (see there).
"""

from __future__ import annotations

import os

import numpy as np

from ._kernel_jit import _run, _run_vec, njit

#: Whether numba is importable (extra "fast"); without it the kernels stay plain Python.
AVAILABLE = njit is not None

#: Whether the kernel is used (when numba is importable); tests switch it off to cover numpy.
ENABLED = AVAILABLE and os.environ.get("PLATOON_DESIGN_NO_NUMBA", "") in ("", "0")


#: Largest platoon the kernel is used for: above it the numpy step (sparse ``H`` products)
#: is faster for large N (sparse products; N = 10⁴ was measured when the kernel was written).
MAX_N = 256


def enabled(n: int = 1) -> bool:
    """True when the compiled kernel is available, switched on, and used for ``n`` followers."""
    return AVAILABLE and ENABLED and n <= MAX_N


def ell_stack(ptr, ind, val, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of :func:`csr_stack`'s ``H`` padded for the batch kernel: each row's terms in
    CSR order, then terms ``0·x_N`` (index ``n``, a row of zeros in the kernel) up to a
    multiple of three, at least three; ``(eptr (K, N+1), eind, eval)``."""
    lens = np.diff(ptr, axis=1)
    plen = np.maximum(3, -(-lens // 3) * 3)
    eptr = np.zeros_like(ptr)
    eptr[:, 1:] = np.cumsum(plen, axis=1)
    eptr += (np.cumsum(plen.sum(axis=1)) - plen.sum(axis=1))[:, None]
    total = int(plen.sum())
    eind = np.full(total, n, dtype=np.int64)
    eval_ = np.zeros(total)
    # position of CSR term q of row (k, i) in the padded rows: eptr[k, i] + (q - ptr[k, i])
    rows = np.repeat(np.arange(lens.size), lens.ravel())
    pos = np.arange(ind.size) - np.repeat(ptr[:, :-1].ravel(), lens.ravel())
    dest = eptr[:, :-1].ravel()[rows] + pos
    order = np.concatenate([np.arange(ptr[k, 0], ptr[k, -1]) for k in range(ptr.shape[0])])
    eind[dest] = ind[order]
    eval_[dest] = val[order]
    return eptr, eind, eval_


def csr_stack(topologies) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CSR forms of ``H`` of several topologies, stacked: ``indptr (K, N+1)`` (into the
    shared ``indices`` and ``data``)."""
    ptrs, inds, vals, off = [], [], [], 0
    for tp in topologies:
        Hs = tp.H_sparse.tocsr()
        Hs.sort_indices()
        ptrs.append(Hs.indptr.astype(np.int64) + off)
        inds.append(Hs.indices.astype(np.int64))
        vals.append(Hs.data.astype(float))
        off += Hs.indices.size
    return np.stack(ptrs), np.concatenate(inds), np.concatenate(vals)


# ---------------------------------------------------------------------------- front ends
def _params(plan):
    """Rule, hold and gain parameters of ``plan`` in the kernel's form."""
    from .triggers import DynamicTrigger, PeriodicTrigger

    n, trig = plan.n, plan.trigger
    periodic = isinstance(trig, PeriodicTrigger)
    dynamic = isinstance(trig, DynamicTrigger)

    def pv(value):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=float), (n,)))

    zero = np.zeros(n)
    sigma = zero if periodic else pv(trig.sigma)
    rho, vartheta, theta, mu0 = (
        (pv(trig.rho), pv(trig.vartheta), pv(trig.theta), pv(trig.mu0))
        if dynamic
        else (zero, zero, zero, zero)
    )
    topos, idx = plan.topology_schedule()
    ptr, ind, val = csr_stack(topos)
    forced = np.zeros(plan.steps, dtype=np.bool_)
    forced[plan.forced_steps()] = True
    return (
        ptr, ind, val, idx, forced, periodic, dynamic, plan.hold == "predictor",
        plan.control == "held", plan.kp, plan.kv, plan.kv_attacked,
        float(plan.model.sampling_time), sigma, rho, vartheta, theta, mu0,
    )  # fmt: skip


def run_single(plan, delta0: np.ndarray, v0: float, att_mask):
    """One scenario: ``(δ (steps+1, N, 2), triggers, affected (steps, N), μ or None, lag)``,
    as :func:`.engine._run_single`."""
    from .masks import stop_steps

    n, steps = plan.n, plan.steps
    has_att = att_mask is not None and bool(plan.targets.any())
    mask = (
        np.ascontiguousarray(np.asarray(att_mask, dtype=np.bool_)[None, :steps])
        if has_att
        else np.zeros((1, 1), dtype=np.bool_)
    )
    has_stops = has_att and plan.control == "held"
    stops = np.ascontiguousarray(stop_steps(mask.T).T) if has_stops else np.zeros((1, 1), np.int64)
    p = _params(plan)
    dynamic = p[6]
    E = np.empty((1, steps + 1))
    aff_any = np.empty((1, steps), dtype=np.bool_)
    counts = np.zeros((1, n), dtype=np.int64)
    lag = np.zeros(1, dtype=np.int64)
    final = np.empty(1)
    rec_d = np.empty((steps + 1, n, 2))
    rec_s = np.empty((steps, n), dtype=np.bool_)
    rec_a = np.empty((steps, n), dtype=np.bool_)
    rec_mu = np.empty((steps + 1, n)) if dynamic else np.empty((1, 1))
    targets = np.ascontiguousarray(plan.targets, dtype=np.bool_)
    d0 = np.ascontiguousarray(np.asarray(delta0, dtype=float)[None])
    _run(
        *p, d0, np.array([float(v0)]), mask, targets, stops, has_att, has_stops, True,
        E, aff_any, counts, lag, final, rec_d, rec_s, rec_a, rec_mu,
    )  # fmt: skip
    return rec_d, rec_s, rec_a, (rec_mu if dynamic else None), int(lag[0])


def run_batch(plan, masks_T, stops_T, delta0: np.ndarray, v0: np.ndarray, out) -> None:
    """All scenarios of a batch; ``masks_T``/``stops_T`` ``(steps, B)`` or None as in
    ``_BatchLoop``; fills ``out.E (steps+1, B)``, ``out.aff_any (steps, B)``,
    ``out.counts (N, B)``, ``out.lag``, ``out.final``."""
    has_att = masks_T is not None
    mask = np.ascontiguousarray(masks_T) if has_att else np.zeros((1, 1), dtype=np.bool_)
    has_stops = stops_T is not None
    stops = np.ascontiguousarray(stops_T) if has_stops else np.zeros((1, 1), np.int64)
    T = float(plan.model.sampling_time)
    p = _params(plan)
    args = (
        *p[:3], *ell_stack(*p[:3], plan.n), *p[3:], np.ascontiguousarray(delta0[:, :, 0].T),
        np.ascontiguousarray(delta0[:, :, 1].T), T * np.ascontiguousarray(v0, dtype=float),
        mask, np.ascontiguousarray(plan.targets, dtype=np.bool_), stops, has_att, has_stops,
        CHUNK, out.E, out.aff_any, out.counts, out.lag, out.final,
    )  # fmt: skip
    nchunks = -(-delta0.shape[0] // CHUNK)
    k = min(threads(), nchunks)
    if k <= 1 or delta0.shape[0] * plan.n * plan.steps < MIN_PARALLEL_WORK:
        _run_vec(*args)
        return
    # ranges of chunks on k threads (the compiled driver releases the GIL); threads are
    # joined before returning, so none outlives the call (a later fork stays safe)
    import threading

    bounds = [nchunks * r // k for r in range(k + 1)]
    errors: list[BaseException] = []

    def part(a: int, b: int) -> None:
        try:
            _run_vec(*args, a, b)
        except BaseException as exc:  # pragma: no cover - re-raised below
            errors.append(exc)

    pool = [
        threading.Thread(target=part, args=(bounds[r], bounds[r + 1]), daemon=True)
        for r in range(1, k)
    ]
    for th in pool:
        th.start()
    part(bounds[0], bounds[1])
    for th in pool:
        th.join()
    if errors:
        raise errors[0]


#: Vehicle-steps (scenarios × N × steps) below which a batch runs on one thread.
MIN_PARALLEL_WORK = 2_000_000


def threads() -> int:
    """Threads of the batch kernel: ``PLATOON_DESIGN_THREADS`` from the environment, else 1 in
    a worker process of a pool (a sweep's workers already share the CPUs), else the CPUs this
    process may run on."""
    env = os.environ.get("PLATOON_DESIGN_THREADS", "")
    if env.strip().isdigit() and int(env) >= 1:
        return int(env)
    import multiprocessing

    if multiprocessing.parent_process() is not None:
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


#: Scenarios per chunk of the batch kernel (arrays (N, CHUNK) stay in L1/L2 for small N).
CHUNK = 256
