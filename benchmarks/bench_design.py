"""Benchmark of design_gains: both methods, BD and range-3 topologies, N up to 10⁴.

Prints absolute times and ratios against two baselines measured in the same process:
the extreme-eigenvalue computation of the same topology (the cost floor of any design that
uses λ_min and λ_max), and, for the LMI bisection, the same number of bisection steps with the
cvxpy problem rebuilt (and recompiled) at every step instead of the DPP problem compiled once
(one fresh build, compilation and solve of the same problem, timed, times the design's number
of solves).

Directed topologies and general models (issue 14): predecessor following (PF) for the
paper's model and the actuator-lag model, N = 10 and 1000, both routes; baseline: the same
design for BD with the paper's model at the same N (the closed-form fast path). Target: PF,
N = 1000, design < 5 s.

MARE SDP (issue 16.10): the DPP problem compiled once against a fresh cvxpy problem built and
compiled at every call (the pre-DPP code path), same ξ; and the warm Riccati design at N = 6
(target < 8 ms; issue 23: ≤ 2× scipy's DARE on the same model, timed interleaved; the
``verify="sdp"`` design, which also solves (14) as an SDP, is printed beside it).

Run: ``python benchmarks/bench_design.py`` (``--riccati``: the warm N = 6 line only;
``--large``: the LMI and Riccati designs of BD at N = 10⁵ and 10⁶, certificates re-checked
in exact arithmetic). Thread settings are printed: on a 2-core machine
BLAS threads competing with another busy process can distort dense linear algebra.
"""

from __future__ import annotations

import os
import statistics
import time
import warnings

import cvxpy as cp
import numpy as np

from platoon_design import PlatoonModel, SolverError, Topology, design_gains, lmi
from platoon_design.gains import _paper_lmi
from platoon_design.gains.mare import _mare_sdp_once, mare_closed_form

SIZES = (6, 100, 1000, 10_000)


def range_k(n: int, k: int = 3) -> Topology:
    links = [(i, j) for i in range(n + 1) for j in range(i + 1, min(i + k, n) + 1)]
    return Topology.from_edges(n, links)


def timed(fn, repeat: int = 3) -> float:
    """Median wall time of ``repeat`` warm calls (one warm-up call first)."""
    return timed_min(fn, repeat)[1]


def eig_time(make) -> float:
    def run():
        t = make()
        _ = t.lambda_min, t.lambda_max, t.laplacian_extremes()

    return timed(run)


def main() -> None:
    threads = {
        k: os.environ.get(k, "unset")
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    }
    print(f"threads: {threads}; cores: {os.cpu_count()}")
    header = f"{'topology':<9} {'N':>6} {'eig [ms]':>9} {'riccati [ms]':>13} {'lmi [ms]':>9} {'lmi/eig':>8} {'rebuild/DPP':>12}"
    print(header)
    print("-" * len(header))
    warnings.simplefilter("ignore")
    for name, make in (("BD", Topology.bidirectional), ("range-3", range_k)):
        for n in SIZES:
            topo = make(n)
            te = eig_time(lambda n=n, make=make: make(n))
            try:
                tr = f"{1e3 * timed(lambda topo=topo: design_gains(topo)):13.1f}"
            except SolverError as exc:
                tr = f"{'error':>13}"
                note = str(exc).split(";")[-1].strip()
                print(f"  riccati N={n}: {type(exc).__name__}: {note[:90]}")
            tl = timed(lambda topo=topo: design_gains(topo, method="lmi"))
            steps = design_gains(topo, method="lmi").solver_stats.num_solves
            tb = steps * timed(lambda topo=topo: _lmi_fresh_step(topo, topo_model), repeat=3)
            print(
                f"{name:<9} {n:>6} {1e3 * te:9.2f} {tr} {1e3 * tl:9.1f} {tl / te:8.1f} {tb / tl:12.2f}"
            )


def _lmi_fresh_step(topo, model) -> None:
    """Baseline step: the decay LMI of :mod:`platoon_design.gains._paper_lmi` built, compiled and
    solved afresh (no attack margin, same scaled data, α at the start of the bisection)."""
    _paper_lmi._LMI_CACHE.pop(False, None)
    prob, _, _, alpha, AmI, lamB, _ = _paper_lmi._lmi_problem(False)
    lams = (topo.lambda_min, topo.lambda_max)
    S = np.diag([(lams[0] / lams[1]) ** 0.5, 1.0])
    AmI.value = S @ model.A @ np.linalg.inv(S) - np.eye(2)
    for k in range(2):
        lamB[k].value = lams[k] * (S @ model.B)
    alpha.value = min(0.5, 2.0 * lams[0] * (2.0 / lams[1] + model.sampling_time))
    try:
        lmi.solve(prob, "CLARABEL", what="baseline decay LMI", warn=False)
    except SolverError:  # the design's probe halves α on a failure; the attempt is timed alike
        pass


def _mare_fresh(model, xi, W):
    """Baseline: the MARE SDP built (and compiled) from scratch at every call, with the same
    exact rewritings (N = A − I, S and D scalings) as the DPP problem, as before issue 16.10."""
    P_cf = mare_closed_form(model, xi, W)
    A, B = model.A, model.B
    Nm = A - np.eye(2)
    g = 1 - xi * xi

    def blocks(P):
        return Nm.T @ P + P @ Nm + Nm.T @ P @ Nm + W, A.T @ P @ B, (B.T @ P @ B) / g

    S = np.diag(np.sqrt(np.abs(np.diag(P_cf))))
    r11, _, r22 = blocks(P_cf)
    D = np.diag(1 / np.sqrt(np.concatenate([np.abs(np.diag(r11)), np.abs(np.diag(r22))])))
    Pt = cp.Variable((2, 2), symmetric=True)
    m11, m12, m22 = blocks(S @ Pt @ S)
    M = D @ cp.bmat([[m11, m12], [m12.T, m22]]) @ D
    prob = cp.Problem(cp.Maximize(cp.trace(Pt)), [0.5 * (M + M.T) >> 0, Pt >> 0])
    lmi.solve(prob, "CLARABEL", what="baseline MARE")
    return S @ Pt.value @ S


def main_mare() -> None:
    model, xi, W = PlatoonModel(), 0.98**0.5, np.eye(2)
    t_fresh = timed(lambda: _mare_fresh(model, xi, W), repeat=5)
    t_dpp = timed(
        lambda: _mare_sdp_once(model, xi, W, "CLARABEL", mare_closed_form(model, xi, W)), repeat=5
    )
    P1 = _mare_fresh(model, xi, W)
    P2 = _mare_sdp_once(model, xi, W, "CLARABEL", mare_closed_form(model, xi, W))[0]
    diff = float(np.linalg.norm(P1 - P2) / np.linalg.norm(P1))
    print(
        f"MARE SDP: fresh {1e3 * t_fresh:.2f} ms, DPP {1e3 * t_dpp:.2f} ms "
        f"(ratio {t_fresh / t_dpp:.1f}x, same P to {diff:.1e})"
    )
    main_riccati_warm()


def timed_min(fn, repeat: int) -> tuple[float, float]:
    """``(min, median)`` wall time of ``repeat`` warm calls (one warm-up call first); the
    minimum is the figure least disturbed by other processes on a shared machine."""
    fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out), statistics.median(out)


def main_riccati_warm(repeat: int = 200) -> None:
    """Issue 16.10: the warm Riccati design at N = 6 (second and later calls in a process),
    against scipy's DARE (and python-control's ``dlqr`` when installed) on the same model,
    timed interleaved in this process. Target: < 8 ms (minimum of ``repeat`` calls)."""
    import scipy.linalg

    model = PlatoonModel()
    bd6 = Topology.bidirectional(6)
    Q, R = np.eye(2), np.eye(1)
    cases = {
        "riccati N=6": lambda: design_gains(bd6),
        "scipy solve_discrete_are": lambda: scipy.linalg.solve_discrete_are(model.A, model.B, Q, R),
        "riccati N=6 verify='sdp'": lambda: design_gains(bd6, verify="sdp"),
    }
    try:
        import control

        cases["control.dlqr"] = lambda: control.dlqr(model.A, model.B, Q, R)
    except ImportError:
        print("  (python-control not installed: no dlqr baseline)")
    res = {name: timed_min(fn, repeat) for name, fn in cases.items()}
    t_min, t_med = res["riccati N=6"]
    dare = res["scipy solve_discrete_are"][0]
    for name, (mn, med) in res.items():
        ratio = "" if name == "riccati N=6" else f"  riccati/this {t_min / mn:6.1f}x"
        print(f"  {name:<26} min {1e3 * mn:7.3f} ms  median {1e3 * med:7.3f} ms{ratio}")
    print(
        f"riccati design N=6 warm: min {1e3 * t_min:.2f} ms (median {1e3 * t_med:.2f} ms) "
        f"-- target < 8 ms: {'met' if t_min < 8e-3 else 'MISSED'}; "
        f"{t_min / dare:.2f}x DARE -- target <= 2x: {'met' if t_min <= 2 * dare else 'MISSED'}"
    )


def main_directed() -> None:
    header = f"{'model':<6} {'N':>5} {'route':<8} {'PF [ms]':>9} {'BD/paper [ms]':>14} {'PF/BD':>7}"
    print(header)
    print("-" * len(header))
    for mname, model in (
        ("euler", PlatoonModel()),
        ("lag", PlatoonModel.actuator_lag(0.2, tau=0.5)),
    ):
        for n in (10, 1000):
            pf, bd = Topology.predecessor_following(n), Topology.bidirectional(n)
            for route in ("riccati", "lmi"):
                tp = timed(
                    lambda pf=pf, model=model, route=route: design_gains(pf, model, method=route),
                    repeat=1,
                )
                try:
                    tb = timed(lambda bd=bd, route=route: design_gains(bd, method=route), repeat=1)
                    tbs, ratio = f"{1e3 * tb:14.1f}", f"{tp / tb:7.2f}"
                except SolverError:
                    tbs, ratio = f"{'error':>14}", f"{'-':>7}"
                flag = (
                    "  (target < 5 s: " + ("met" if tp < 5 else "MISSED") + ")" if n == 1000 else ""
                )
                print(f"{mname:<6} {n:>5} {route:<8} {1e3 * tp:9.1f} {tbs} {ratio}{flag}")


def main_large_lmi(sizes=(10**5, 10**6)) -> None:
    """Issue 23: the LMI design of BD at N = 10⁵ and 10⁶ (it raised SolverError from N = 5·10⁴
    on), with the Riccati design on the same topology; the baseline is the topology's extreme
    eigenvalues (computed once, shared). Each certificate is re-checked here in exact
    rational arithmetic at ``α(1 − 10⁻⁹)`` at both ends (the convexity lemma covers the
    eigenvalues between)."""
    from fractions import Fraction

    def exact_ok(d, lams) -> bool:
        a = Fraction(d.decay_rate) * (1 - Fraction(1, 10**9))
        A = [[Fraction(v) for v in r] for r in d.model.A.tolist()]
        b = [Fraction(v) for v in d.model.B[:, 0].tolist()]
        k = [Fraction(v) for v in d.K[0].tolist()]
        P = [[Fraction(v) for v in r] for r in d.P.tolist()]
        for lam in map(Fraction, lams):
            F = [[A[i][j] - lam * b[i] * k[j] for j in range(2)] for i in range(2)]
            M = [
                [
                    (1 - a) * P[i][j]
                    - sum(F[m][i] * P[m][q] * F[q][j] for m in range(2) for q in range(2))
                    for j in range(2)
                ]
                for i in range(2)
            ]
            if not (M[0][0] >= 0 and M[1][1] >= 0 and M[0][0] * M[1][1] >= M[0][1] ** 2):
                return False
        return True

    print(f"load average: {os.getloadavg()}")
    print(f"{'N':>8} {'eig [s]':>8} {'route':<8} {'design [s]':>10} {'decay':>11} {'exact':>6}")
    for n in sizes:
        t0 = time.perf_counter()
        topo = Topology.bidirectional(n)
        lams = (topo.lambda_min, topo.lambda_max)
        te = time.perf_counter() - t0
        for route, kw in (("lmi", {"method": "lmi"}), ("riccati", {"spectrum": "pinned"})):
            t0 = time.perf_counter()
            d = design_gains(topo, **kw)
            td = time.perf_counter() - t0
            ok = exact_ok(d, lams)
            print(f"{n:>8} {te:8.2f} {route:<8} {td:10.2f} {d.decay_rate:11.4e} {ok!s:>6}")


if __name__ == "__main__":
    import sys

    topo_model = PlatoonModel()
    if "--riccati" in sys.argv:
        main_riccati_warm()
        raise SystemExit
    if "--large" in sys.argv:
        warnings.simplefilter("ignore")
        main_large_lmi()
        raise SystemExit
    if "--directed" in sys.argv or "--all" in sys.argv or len(sys.argv) == 1:
        main_mare()
        main_directed()
    if "--directed" not in sys.argv:
        main()
