"""Speed of the simulator, with baselines measured in the same process.

Prints vehicle-steps per second (followers × steps / wall time, best of a few repeats) for

* single scenarios with N ∈ {6, 100, 10⁴} under the periodic rule (exact LTI path) and the
  static rule (the shared vectorised step), attack on;
* a batch of 10⁴ scenarios × N = 6 × 500 steps (static rule, random admissible attacks);
* baselines: a plain per-vehicle Python loop (``simulation.reference``) and
  ``scipy.signal.dlsim`` on the periodic closed loop ``I ⊗ A − H ⊗ BK``;

and the ratios against the targets of issue 4: batch ≥ 2·10⁷ vehicle-steps/s, batch ≥ 100×
the plain loop, periodic single scenario no slower than ``dlsim``; and of issue 16.13: batch
≥ 10⁸ vehicle-steps/s on one core and a single N = 6 static run no slower than the plain
loop; and of issue 23: the batch kernel as a fraction of three limits of the same update
``x ← M x`` (the 2N×2N closed loop on all scenarios), each measured here on ONE core — numpy
matmul with BLAS held to one thread (a child process), a compiled sparse CSR update (numba),
and the flop roofline (2·nnz(M) flops per scenario-step at the one-core dgemm rate) — with the
kernel on one thread (``PLATOON_DESIGN_THREADS=1``), and the arithmetic ceiling: the kernel's
floating-point operations per scenario-step (two decision rounds, counted from the code and
the padded rows of ``H``) against the sparse update's ``2·nnz(M)``, i.e. the fraction
reachable at the sparse update's own flop rate; the kernel against the sparse update also on
thread CPU time, alternately (under load the wall clock counts other processes' time); and
the batch on all the process's CPUs (threads over ranges
of chunks, ``nogil``) against one thread, timed alternately, with the load average.

Run: ``.venv/bin/python benchmarks/bench_simulate.py`` (``--quick`` for a smaller batch).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time

import numpy as np
import scipy
import scipy.signal

from platoon_design import (
    AttackBudget,
    AttackSequence,
    PlatoonModel,
    Topology,
    design_gains,
    stability_region,
)
from platoon_design.simulation import (
    PeriodicTrigger,
    StaticTrigger,
    _kernel,
    random_attack_masks,
    random_initial_state,
    simulate,
    simulate_batch,
)
from platoon_design.simulation.lti import closed_loop_matrix
from platoon_design.simulation.reference import simulate_reference


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def best_of_pair(fa, fb, repeats: int) -> tuple[float, float]:
    """Best times of ``fa`` and ``fb``, run alternately so that both see the same load."""
    ta, tb = [], []
    for _ in range(repeats):
        for fn, acc in ((fa, ta), (fb, tb)):
            t0 = time.perf_counter()
            fn()
            acc.append(time.perf_counter() - t0)
    return min(ta), min(tb)


def gain_for(topo: Topology) -> np.ndarray:
    if topo.n == 6:
        return design_gains(topo, xi=0.98**0.5).K
    r = stability_region(topo, PlatoonModel(), 0.1)  # Lemma 1 midpoint: stable, no solver
    return np.array([[0.1, 0.5 * (r.kv_low + r.kv_high)]])


def range_topology(n: int) -> Topology:
    """Links between vehicles at most 2 apart, leader pins 1 and 2 (bounded bandwidth)."""
    edges = [(i, j) for i in range(n + 1) for j in (i + 1, i + 2) if j <= n]
    return Topology.from_edges(n, edges)


_CHILD = """
import json, sys, time
import numpy as np
M = np.array(json.loads(sys.argv[1])); B, steps = int(sys.argv[2]), int(sys.argv[3])
X = np.ascontiguousarray(np.random.default_rng(0).standard_normal((M.shape[0], B)))
Y = np.empty_like(X)
def bare():
    a, b = X.copy(), Y
    for _ in range(steps):
        np.matmul(M, a, out=b)
        a, b = b, a
ts = []
for _ in range(3):
    t0 = time.perf_counter(); bare(); ts.append(time.perf_counter() - t0)
n = 1024
A1 = np.random.default_rng(1).standard_normal((n, n)); A2 = A1.copy()
A1 @ A2
tg = []
for _ in range(3):
    t0 = time.perf_counter(); A1 @ A2; tg.append(time.perf_counter() - t0)
print(json.dumps({"matmul_seconds": min(ts), "dgemm_flops": 2.0 * n**3 / min(tg)}))
"""


def _one_core_limits(M: np.ndarray, B: int, steps: int) -> dict:
    """The bare matmul update and the dgemm flop rate with every BLAS held to one thread."""
    env = dict(os.environ)
    for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = "1"
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(M.tolist()), str(B), str(steps)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def _compiled_sparse_runner(Ms, B: int, steps: int):
    """``steps`` compiled CSR updates ``x <- M x`` on ``B`` scenarios (one thread), compiled; or
    None without numba."""
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is in the test extra
        print("numba missing: no compiled sparse floor")
        return None

    @numba.njit(cache=False, fastmath=False)
    def run(indptr, indices, data, X, Y, steps):
        n, nb = X.shape
        for _ in range(steps):
            for i in range(n):
                for b in range(nb):
                    Y[i, b] = 0.0
                for k in range(indptr[i], indptr[i + 1]):
                    j, a = indices[k], data[k]
                    for b in range(nb):
                        Y[i, b] += a * X[j, b]
            X, Y = Y, X
        return X

    X = np.ascontiguousarray(np.random.default_rng(0).standard_normal((Ms.shape[0], B)))
    Y = np.empty_like(X)
    args = (Ms.indptr, Ms.indices, Ms.data)
    run(*args, X.copy(), Y, 2)  # compile
    return lambda: run(*args, X.copy(), Y, steps)


def _compiled_sparse_seconds(Ms, B: int, steps: int) -> float | None:
    """Best time of ``steps`` compiled CSR updates ``x <- M x`` on ``B`` scenarios, 1 thread."""
    fn = _compiled_sparse_runner(Ms, B, steps)
    return None if fn is None else best_of(fn, 3)


def best_cpu_of_pair(fa, fb, repeats: int) -> tuple[float, float]:
    """Best thread CPU times of ``fa`` and ``fb`` (both on this thread), run alternately: under
    load the wall clock also counts the time other processes hold the CPU."""
    ta, tb = [], []
    for _ in range(repeats):
        for fn, acc in ((fa, ta), (fb, tb)):
            t0 = time.thread_time()
            fn()
            acc.append(time.thread_time() - t0)
    return min(ta), min(tb)


def one_thread(fn):
    """``fn()`` with the batch kernel on one thread."""
    old = os.environ.get("PLATOON_DESIGN_THREADS")
    os.environ["PLATOON_DESIGN_THREADS"] = "1"
    try:
        return fn()
    finally:
        if old is None:
            del os.environ["PLATOON_DESIGN_THREADS"]
        else:
            os.environ["PLATOON_DESIGN_THREADS"] = old


def kernel_flops(n: int, terms: int) -> int:
    """Floating-point operations of one scenario-step of the batch kernel
    (``simulation/_kernel_jit.py``, ``_v_chunk``), counted from its code, for ``n`` followers
    and ``terms`` padded terms of ``H``'s rows (``_kernel.ell_stack``: each row's nonzeros,
    padded with ``0·0`` terms to a multiple of three). Two decision rounds, each per term 2
    products and 2 sums (position and velocity) and per row ``‖q̂‖²`` (3) and the rule
    ``σ‖q̂‖²`` vs ``‖e‖²`` (2); per row the input (3: ``q̂_p k_p + q̂_v k_v``, the sign flip not
    counted) and the end of the step (15: ``e_p`` 2, ``e_v`` 2, ``δ_p`` 2, ``δ_v`` 2 (``u T``
    is formed in both), ``‖e‖²`` 3, ``x̂ = δ + e`` 2, ``max |δ_v|`` 2). Further rounds (a few
    columns) and integer tallies are not counted."""
    return 2 * (4 * terms + 5 * n) + 3 * n + 15 * n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="batch of 2000 scenarios instead of 10^4")
    args = ap.parse_args()
    steps = 500
    print(
        "platform:",
        platform.platform(),
        "| python",
        platform.python_version(),
        "| numpy",
        np.__version__,
        "| scipy",
        scipy.__version__,
    )
    threads = {
        k: os.environ.get(k, "unset")
        for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    }
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("n/a",)
    print(f"cpus: {os.cpu_count()} | thread settings: {threads} | load average: {load}")
    # first call: numba compiles the kernels (or loads them from its cache)
    t0 = time.perf_counter()
    t6 = Topology.bidirectional(6)
    simulate(t6, [[0.5, 2.0]], trigger=StaticTrigger(1e-3), steps=5)
    simulate_batch(t6, [[0.5, 2.0]], trigger=StaticTrigger(1e-3), steps=5, scenarios=2, rng=0)
    first = time.perf_counter() - t0
    print(
        f"fused kernel: {'on (numba)' if _kernel.enabled() else 'OFF (numba missing)'}; "
        f"first call (compile or cache load) {first:.2f} s"
    )
    print()

    rows = []
    seq = AttackSequence.reference(steps)
    rates = {}
    for n in (6, 100, 10_000):
        topo = Topology.bidirectional(6) if n == 6 else range_topology(n)
        K = gain_for(topo)
        x0 = random_initial_state(n, 0)
        reps = 7 if n <= 100 else 2

        def run(trig, topo=topo, K=K, x0=x0):
            return simulate(topo, K, trigger=trig, attack=seq, steps=steps, initial_state=x0)

        t_static = best_of(lambda run=run: run(StaticTrigger(1e-3)), reps)
        if n <= 100:
            # dlsim on the periodic closed loop, timed interleaved with the periodic run
            M = closed_loop_matrix(topo, PlatoonModel(), K).toarray()
            sys = (M, np.zeros((2 * n, 1)), np.eye(2 * n), np.zeros((2 * n, 1)), 0.2)
            u = np.zeros(steps + 1)
            d0 = (x0[1:] - x0[0] - np.c_[-20.0 * np.arange(1, n + 1), np.zeros(n)]).ravel()
            t_per, t_dl = best_of_pair(
                lambda run=run: run(PeriodicTrigger()),
                lambda sys=sys, u=u, d0=d0: scipy.signal.dlsim(sys, u, x0=d0),
                reps,
            )
            rates[("dlsim", n)] = n * steps / t_dl
        else:
            t_per = best_of(lambda run=run: run(PeriodicTrigger()), reps)
        rates[("periodic", n)] = n * steps / t_per
        rows.append((f"simulate, periodic, N={n}", t_per, n * steps / t_per))
        rows.append((f"simulate, static 1e-3, N={n}", t_static, n * steps / t_static))
        rates[("static", n)] = n * steps / t_static
        if n <= 100:
            rows.append((f"scipy.signal.dlsim, periodic LTI, N={n}", t_dl, n * steps / t_dl))

    # batch, interleaved with the plain per-vehicle loop
    topo6 = Topology.bidirectional(6)
    gd6 = design_gains(topo6, xi=0.98**0.5)
    x06 = random_initial_state(6, 0)
    B = 2000 if args.quick else 10_000
    budget = AttackBudget.paper_example1()
    t0 = time.perf_counter()
    masks = random_attack_masks(budget, steps, B, 1)
    t_masks = time.perf_counter() - t0
    x0b = random_initial_state(6, 2, scenarios=B)

    def batch():
        return simulate_batch(
            topo6, gd6, trigger=StaticTrigger(1e-3), attack=masks, initial_state=x0b
        )

    t_loop, t_batch = best_of_pair(
        lambda: simulate_reference(
            topo6, gd6.K, x06, trigger=StaticTrigger(1e-3), steps=steps, attack_mask=seq.mask
        ),
        lambda: one_thread(batch),
        3,
    )
    # the same batch on every CPU of the process (threads over chunks) and on one thread
    cpus = _kernel.threads()
    t_one, t_all = best_of_pair(lambda: one_thread(batch), batch, 3)
    rates["batch_threads"] = B * 6 * steps / t_all
    broadcast_rate = float(batch().counts.sum()) / (B * 6 * (steps - 1))
    rates["loop"] = 6 * steps / t_loop
    # the numpy step (fallback and reference), same inputs, same process
    on = _kernel.ENABLED
    _kernel.ENABLED = False
    t_np = best_of(
        lambda: simulate_batch(
            topo6, gd6, trigger=StaticTrigger(1e-3), attack=masks, initial_state=x0b
        ),
        2,
    )
    t_np1 = best_of(
        lambda: simulate(
            topo6, gd6.K, trigger=StaticTrigger(1e-3), attack=seq, steps=steps, initial_state=x06
        ),
        7,
    )
    _kernel.ENABLED = on
    rates["batch_numpy"] = B * 6 * steps / t_np
    rates["static_numpy_6"] = 6 * steps / t_np1
    rates["batch"] = B * 6 * steps / t_batch
    rows.append(("plain per-vehicle Python loop, static 1e-3, N=6", t_loop, rates["loop"]))
    rows.append(
        (f"simulate_batch, static 1e-3, {B} x N=6 x {steps}, 1 thread", t_batch, rates["batch"])
    )
    rows.append(
        (
            f"simulate_batch, same, {cpus} threads (1 thread alternately: {t_one:.4f} s)",
            t_all,
            rates["batch_threads"],
        )
    )
    rows.append((f"simulate_batch, numpy step (fallback), {B} x N=6", t_np, rates["batch_numpy"]))
    rows.append(("simulate, numpy step (fallback), static 1e-3, N=6", t_np1, 6 * steps / t_np1))
    rows.append(
        (
            f"random_attack_masks, {B} x {steps} (not in the batch time)",
            t_masks,
            B * steps / t_masks,
        )
    )

    # Limits of the same update x <- M x on all scenarios, each on ONE core (issue 23):
    # (a) numpy matmul with BLAS held to one thread: a child process, because OpenBLAS fixes
    #     its thread count at import; (b) a compiled sparse update (numba, CSR of M, one
    #     thread); (c) the flop roofline: 2 nnz(M) flops per scenario-step at the one-core
    #     dgemm rate measured in the same child.
    Ms = closed_loop_matrix(topo6, PlatoonModel(), gd6.K).tocsr()
    one = _one_core_limits(Ms.toarray(), B, steps)
    rates["matmul"] = B * 6 * steps / one["matmul_seconds"]
    rows.append(
        (
            f"bare matmul x <- M x, {B} x N=6 x {steps}, 1 BLAS thread",
            one["matmul_seconds"],
            rates["matmul"],
        )
    )
    sparse_run = _compiled_sparse_runner(Ms, B, steps)
    if sparse_run is not None:
        t_sp = best_of(sparse_run, 3)
        rates["sparse"] = B * 6 * steps / t_sp
        rows.append(
            (f"compiled sparse update (numba CSR), {B} x N=6, 1 thread", t_sp, rates["sparse"])
        )
        # the same two on thread CPU time, alternately (robust to other processes' load)
        cpu_kernel, cpu_sparse = best_cpu_of_pair(lambda: one_thread(batch), sparse_run, 5)
        rows.append(
            ("batch kernel, 1 thread, thread CPU time", cpu_kernel, B * 6 * steps / cpu_kernel)
        )
        rows.append(
            ("compiled sparse update, thread CPU time", cpu_sparse, B * 6 * steps / cpu_sparse)
        )
        rates["cpu_fraction"] = cpu_sparse / cpu_kernel
    flops_per_vehicle_step = 2.0 * Ms.nnz / 6
    rates["roofline"] = one["dgemm_flops"] / flops_per_vehicle_step
    rows.append(
        (
            f"flop roofline: {one['dgemm_flops']:.3e} flop/s (1-core dgemm) / "
            f"{flops_per_vehicle_step:.1f} flop per vehicle-step",
            math.nan,
            rates["roofline"],
        )
    )

    w = max(len(r[0]) for r in rows)
    print(f"{'run':<{w}}  {'seconds':>10}  {'vehicle-steps/s':>16}")
    for name, t, r in rows:
        print(f"{name:<{w}}  {t:>10.4f}  {r:>16.3e}")
    print()
    print("targets (issue 4), measured in this run:")
    ok = rates["batch"] >= 2e7
    print(f"  batch >= 2e7 vehicle-steps/s: {rates['batch']:.3e}  -> {'met' if ok else 'NOT met'}")
    ratio = rates["batch"] / rates["loop"]
    print(f"  batch / plain loop >= 100: {ratio:.0f}x  -> {'met' if ratio >= 100 else 'NOT met'}")
    print("targets (issue 16.13), measured in this run:")
    ok = rates["batch"] >= 1e8
    print(f"  batch >= 1e8 vehicle-steps/s: {rates['batch']:.3e} -> {'met' if ok else 'NOT met'}")
    print("  the batch kernel as a fraction of each one-core limit (issue 23: >= 50 % of the")
    print("  compiled sparse update):")
    for key, label in (
        ("matmul", "numpy matmul, 1 BLAS thread"),
        ("sparse", "compiled sparse update"),
        ("roofline", "flop roofline"),
    ):
        if key in rates:
            print(
                f"    {label:<30} {rates[key]:.3e} vehicle-steps/s: "
                f"{rates['batch'] / rates[key]:.1%}"
            )
    if "cpu_fraction" in rates:
        print(
            f"    compiled sparse update, on thread CPU time (alternately, best of 5): "
            f"{rates['cpu_fraction']:.1%}"
        )
    ok = "sparse" in rates and rates["batch"] >= 0.5 * rates["sparse"]
    print(f"  kernel >= 50 % of the compiled sparse update: {'met' if ok else 'NOT met'}")
    eptr = _kernel.ell_stack(*_kernel.csr_stack([topo6]), 6)[0]
    terms = int(eptr[0, -1] - eptr[0, 0])
    kernel_ops = kernel_flops(6, terms)
    print(
        f"  arithmetic ceiling: the kernel's step has {kernel_ops} flops per scenario "
        f"(2 decision rounds over {terms} padded terms of H (nnz {topo6.H_sparse.nnz}); "
        f"{broadcast_rate:.0%} of vehicle-steps broadcast, so the second round is always "
        f"run), the sparse update {2 * Ms.nnz}: at the sparse update's "
        f"flop rate the kernel reaches {2 * Ms.nnz / kernel_ops:.1%} of it (kernel's flop "
        f"rate now {rates['batch'] / 6 * kernel_ops / (rates['sparse'] / 6 * 2 * Ms.nnz):.1%}"
        " of the sparse update's)"
        if "sparse" in rates
        else ""
    )
    print(
        f"  batch on {cpus} threads / 1 thread: {rates['batch_threads'] / rates['batch']:.2f}x "
        f"(ideal {cpus}x; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)"
    )
    r = rates[("static", 6)] / rates["loop"]
    print(f"  single static N=6 / plain loop >= 1: {r:.2f}x -> {'met' if r >= 1 else 'NOT met'}")
    print(
        f"  fused kernel / numpy step: batch {rates['batch'] / rates['batch_numpy']:.2f}x, "
        f"single static N=6 {rates[('static', 6)] / rates['static_numpy_6']:.2f}x; "
        f"numpy step single N=6 / plain loop {rates['static_numpy_6'] / rates['loop']:.2f}x"
    )
    for n in (6, 100):
        r = rates[("periodic", n)] / rates[("dlsim", n)]
        print(
            f"  periodic single N={n} / dlsim >= 1: {r:.2f}x  -> {'met' if r >= 1 else 'NOT met'}"
        )


if __name__ == "__main__":
    main()
