"""Fuzz every public entry point with hostile argument values (run as a script by test_fuzz.py).

For each public callable of ``platoon_design.__all__`` a *valid* baseline call is built from
small real objects; then each argument in turn is replaced by each hostile value (NaN, ±inf,
negative, huge, wrong type) and the call is made. An outcome is acceptable when it is

* a typed error: an instance of ``ValueError`` or ``TypeError`` whose message names the
  argument (or one of the listed aliases), or
* a result, returned within the time limit and the memory limit, when the hostile value is
  finite (a NaN is never a meaningful input, and ±inf only where listed in ``INF_OK``).

Every call runs under ``signal.alarm`` (``--seconds``, default 30 s) in a process whose address
space is capped at its size after import plus ``--gib`` GiB (default 2), so an allocation of
"7 TiB" surfaces as a ``MemoryError`` (not acceptable) instead of swapping the machine.

Usage: ``python tests/fuzz_api.py --report out.json [--only NAME ...]``. The JSON report lists
every call with its outcome; ``failures`` holds the unacceptable ones.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import signal
import sys
import time
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import platoon_design as pd

NAN, INF = float("nan"), float("inf")
HOSTILE: tuple = (NAN, INF, -INF, -1, 10**12, "x")
#: extra hostile values for the ``data`` of ``from_dict``: empty, unknown key, truncated.
HOSTILE_DATA: tuple = ({}, {"bogus": 1}, [1, 2])

#: (entry, argument) pairs for which an infinite value is meaningful (no limit).
INF_OK = {
    ("search_topologies", "time_limit"),
    ("search_topologies", "list_time_limit"),
    ("pareto_topologies", "time_limit"),
    ("mitigate", "time_limit"),
    ("AttackBudget", "zeta0"),
    ("AttackBudget", "F0"),
    ("attack_tolerance", "growth"),
    ("GainAttack", "gain_offset"),
    ("GainAttack", "attacked_kv"),
    ("spectral_radius", "gain_offset"),
}

#: words an error message may use for an argument instead of its name.
ALIASES = {
    "gains": ("gain", "k"),
    "K": ("gain", "k"),
    "gain_design": ("gaindesign", "gain design"),
    "triggering_design": ("triggeringdesign",),
    "triggering": ("trigger",),
    "Lbar": ("laplacian",),
    "data": ("dict", "key", "field", "mapping"),
    "mask": ("mask",),
    "attacked_kv": ("k_v",),  # an unmet target names the attacked k_v it could not meet
    "topology": ("lambda_max",),  # stability_region(λmax, …) takes a number for the topology
}


class _Timeout(Exception):
    pass


def _alarm(signum, frame):  # pragma: no cover - signal handler
    raise _Timeout


def fixtures() -> dict:
    """Small real objects shared by the baseline calls."""
    topo = pd.Topology.bidirectional(3)
    model = pd.PlatoonModel(0.2)
    gd = pd.design_gains(topo)
    attack = pd.GainAttack(attacked_kv=3.25)
    budget = pd.AttackBudget.paper_example1()
    td = pd.design_triggering(gd, attack=attack, sigma=0.0)
    return {
        "topo": topo,
        "model": model,
        "gd": gd,
        "attack": attack,
        "budget": budget,
        "td": td,
        "seq": pd.AttackSequence.reference(60),
        "limits": pd.BandwidthLimits(2),
        "trigger": pd.StaticTrigger(1e-4),
        "x0": np.zeros((4, 2)),
        "pf": pd.design_gains(pd.Topology.predecessor_following(3)),
    }


def cases(f: dict) -> list[tuple[str, object, dict]]:
    """(entry name, callable, valid keyword arguments) for every public entry point."""
    T, P = pd.Topology, f["gd"].P
    AS = pd.AttackSequence
    return [
        ("Topology.bidirectional", T.bidirectional, {"n": 3}),
        ("Topology.bidirectional_leader", T.bidirectional_leader, {"n": 3}),
        ("Topology.from_edges", T.from_edges, {"n": 2, "edges": [(0, 1), (1, 2)]}),
        ("Topology", T, {"n": 2, "links": ((0, 1), (1, 2)), "weights": (1.0, 1.0)}),
        ("Topology.from_laplacian", T.from_laplacian, {"Lbar": [[1, -1], [-1, 1]]}),
        ("Topology.from_dict", T.from_dict, {"data": f["topo"].to_dict()}),
        ("PlatoonModel", pd.PlatoonModel, {"sampling_time": 0.2}),
        (
            "design_gains",
            pd.design_gains,
            {
                "topology": f["topo"],
                "model": f["model"],
                "xi": 0.99,
                "attack_margin": 0.0,
                "tol": 1e-4,
                "method": "riccati",
                "spectrum": "laplacian",
            },
        ),
        (
            "stability_region",
            pd.stability_region,
            {"topology": f["topo"], "model": f["model"], "kp": 0.1},
        ),
        ("is_stable", pd.is_stable, {"topology": f["topo"], "model": f["model"], "K": f["gd"].K}),
        (
            "spectral_radius",
            pd.spectral_radius,
            {"topology": f["topo"], "model": f["model"], "K": f["gd"].K, "gain_offset": 0.1},
        ),
        (
            "certified_decay",
            pd.certified_decay,
            {"topology": f["topo"], "model": f["model"], "K": f["gd"].K, "P": P},
        ),
        ("xi_window", pd.xi_window, {"topology": f["topo"], "spectrum": "laplacian"}),
        (
            "solve_mare",
            pd.solve_mare,
            {"model": f["model"], "xi": 0.99, "W": None, "method": "sdp", "tol": 1e-13},
        ),
        ("AttackBudget", pd.AttackBudget, {"zeta0": 3.0, "tau0": 0.12, "F0": 4.0, "f0": 0.05}),
        ("GainAttack", pd.GainAttack, {"attacked_kv": 3.25, "targets": (1,)}),
        ("AttackSequence", AS, {"intervals": ((2, 5),), "steps": 20, "sampling_time": 0.2}),
        ("AttackSequence.from_mask", AS.from_mask, {"mask": [0, 1, 1, 0], "sampling_time": 0.2}),
        (
            "AttackSequence.periodic",
            AS.periodic,
            {"period": 10, "length": 2, "steps": 40, "offset": 1, "count": 2},
        ),
        ("AttackSequence.reference", AS.reference, {"steps": 60, "sampling_time": 0.2}),
        (
            "AttackSequence.random",
            AS.random,
            {"budget": f["budget"], "steps": 60, "rng": 1, "max_length": 5, "intensity": 1.0},
        ),
        ("StaticTrigger", pd.StaticTrigger, {"sigma": 1e-4}),
        (
            "DynamicTrigger",
            pd.DynamicTrigger,
            {"sigma": 1e-4, "rho": 0.5, "vartheta": 0.5, "theta": 1.0, "mu0": 1.0},
        ),
        ("TopologySwitch", pd.TopologySwitch, {"at_step": 5, "topology": f["topo"]}),
        (
            "BandwidthLimits",
            pd.BandwidthLimits,
            {"comm_range": 2, "max_degree": 3, "leader_fanout": 2, "max_links": 5},
        ),
        (
            "design_triggering",
            pd.design_triggering,
            {
                "gain_design": f["gd"],
                "attack": f["attack"],
                "sigma": 1e-6,
                "scheme": "static",
                "objective": "max_decay",
                "multipliers": "aggregated",
                "delta_star": 0.0,
            },
        ),
        (
            "secure_consensus",
            pd.secure_consensus,
            {"triggering_design": f["td"], "budget": f["budget"], "delta_star": 0.2},
        ),
        (
            "simulate",
            pd.simulate,
            {
                "design": f["topo"],
                "gains": f["gd"],
                "trigger": f["trigger"],
                "attack": (f["seq"], f["attack"]),
                "steps": 60,
                "initial_state": f["x0"] + 1.0,
                "spacing": 20.0,
                "hold": "predictor",
                "control": "every_step",
                "rng": 0,
                "model": f["model"],
            },
        ),
        (
            "simulate_batch",
            pd.simulate_batch,
            {
                "design": f["topo"],
                "gains": f["gd"],
                "trigger": f["trigger"],
                "attack": (f["budget"], f["attack"]),
                "scenarios": 4,
                "steps": 60,
                "initial_state": f["x0"] + 1.0,
                "consensus_tol": 0.01,
                "rng": 0,
            },
        ),
        (
            "search_topologies",
            pd.search_topologies,
            {"n": 4, "limits": f["limits"], "top": 3, "time_limit": 5.0, "lambda_min_floor": None},
        ),
        (
            "pareto_topologies",
            pd.pareto_topologies,
            {"n": 4, "limits": f["limits"], "points": 3, "time_limit": 5.0},
        ),
        (
            "mitigate",
            pd.mitigate,
            {
                "gain_design": f["gd"],
                "attacked_kv": 3.0,
                "limits": pd.BandwidthLimits(2),
                "time_limit": 5.0,
            },
        ),
        (
            "attack_tolerance",
            pd.attack_tolerance,
            {
                "gain_design": f["gd"],
                "attack": (pd.AttackSequence.reference(), f["attack"]),
                "family": "dwell",
                "episodes": 1,
                "beam": 4,
                "max_gap": 200,
                "tol": 0.05,
                "max_steps": 2000,
            },
        ),
        ("paper_initial_state", pd.paper_initial_state, {"n": 3}),
        (
            "random_initial_state",
            pd.random_initial_state,
            {"n": 3, "rng": 0, "scenarios": 2, "spacing": 20.0},
        ),
        ("DwellTime", pd.DwellTime, {"max_attack": 12, "min_gap": 40}),
        ("PeriodicTrigger", pd.PeriodicTrigger, {}),
        (
            "certified_gaps",
            pd.certified_gaps,
            {
                "design": f["td"],
                "attack_class": pd.DwellTime(1, 400),
                "initial_error_bound": 1.0,
                "spacing": 20.0,
                "vehicle_length": 4.0,
            },
        ),
        (
            "LeaderProfile",
            pd.LeaderProfile,
            {"kind": "braking", "decel": 1.0, "duration": 2.0, "start": 1.0},
        ),
        (
            "LeaderProfile.braking",
            pd.LeaderProfile.braking,
            {"decel": 1.0, "duration": 2.0, "start": 1.0},
        ),
        (
            "string_stability",
            pd.string_stability,
            {"design": f["pf"], "headway": 0.5, "n": 4, "certify": "none", "n_freq": 64},
        ),
        ("string_growth", pd.string_growth, {"design": f["pf"], "ns": [2, 4], "n_freq": 64}),
        (
            "braking_test",
            pd.braking_test,
            {"design": f["pf"], "n": 4, "decel": 1.0, "duration": 2.0, "horizon": 20.0},
        ),
        (
            "design_string_stable",
            pd.design_string_stable,
            {
                "topology": pd.Topology.predecessor_following(3),
                "model": f["model"],
                "headway": 0.5,
                "delay_steps": 1,
                "K0": [1.9, -0.285],
                "search_n": 2,
                "maxfev": 10,
            },
        ),
        (
            "rank_topologies",
            pd.rank_topologies,
            {
                "candidates": [f["topo"], pd.Topology.predecessor_following(3)],
                "model": f["model"],
                "K": f["gd"].K,
                "attacked_kv": 3.0,
            },
        ),
        (
            "static_trigger_bound",
            pd.static_trigger_bound,
            {"gain_design": f["gd"], "decay_fraction": 0.5},
        ),
        (
            "co_design",
            pd.co_design,
            {
                "model": f["model"],
                "topology_or_limits": f["topo"],
                "attack": None,
                "objective": "max_sigma",
                "gain": f["gd"].K,
                "steps": 50,
                "seed": 0,
                "required_decay": 0.0,
                "min_sigma": 0.0,
            },
        ),
        *_from_dict_cases(f),
    ]


def _from_dict_cases(f: dict) -> list[tuple[str, object, dict]]:
    """``Class.from_dict(data)`` for every public class that has one, on real data."""
    sim = pd.simulate(
        f["topo"], f["gd"], trigger=f["trigger"], steps=20, initial_state=f["x0"] + 1.0
    )
    objects = [
        f["topo"],
        f["model"],
        f["gd"],
        f["attack"],
        f["budget"],
        f["td"],
        f["seq"],
        f["limits"],
        f["gd"].stability_region,
        sim,
        pd.TopologySwitch(at_step=5, topology=f["topo"]),
        pd.secure_consensus(f["td"], f["budget"], 0.2),
    ]
    out = []
    for obj in objects:
        cls = type(obj)
        if hasattr(cls, "from_dict") and cls.__name__ in pd.__all__:
            out.append((f"{cls.__name__}.from_dict", cls.from_dict, {"data": obj.to_dict()}))
    return out


def _names_argument(message: str, entry: str, arg: str) -> bool:
    """The message names the argument (or an alias) as a word, not as a letter inside one."""
    text = message.lower()
    words = (arg.lower(), *ALIASES.get(arg, ()))
    return any(
        re.search(rf"(?<![a-z0-9_]){re.escape(w.lower())}(?![a-z0-9_])", text) for w in words
    )


def judge(entry: str, arg: str, value, outcome: BaseException | None) -> str | None:
    """Why an outcome is unacceptable (None when it is acceptable)."""
    if outcome is None:
        if isinstance(value, float) and math.isnan(value):
            return "accepted NaN"
        if isinstance(value, float) and math.isinf(value) and (entry, arg) not in INF_OK:
            return "accepted an infinite value"
        return None
    if isinstance(outcome, _Timeout):
        return "ran past the time limit"
    if isinstance(outcome, MemoryError):
        return "ran out of the memory limit"
    if not isinstance(outcome, (ValueError, TypeError)):
        return f"untyped error {type(outcome).__name__}"
    if not _names_argument(str(outcome), entry, arg):
        return f"{type(outcome).__name__} does not name {arg!r}"
    return None


def probe(entry: str, fn, kwargs: dict, seconds: int) -> list[dict]:
    """The baseline call, then every (argument, hostile value) variant of it, judged."""
    # The baseline call must be valid: a harness whose baseline fails tests nothing.
    t0 = time.perf_counter()
    fn(**kwargs)
    rows = [
        {
            "entry": entry,
            "arg": None,
            "value": None,
            "problem": None,
            "seconds": time.perf_counter() - t0,
        }
    ]
    signal.signal(signal.SIGALRM, _alarm)
    for arg in kwargs:
        for value in HOSTILE + (HOSTILE_DATA if arg == "data" else ()):
            outcome = None
            t0 = time.perf_counter()
            signal.alarm(seconds)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fn(**dict(kwargs, **{arg: value}))
            except BaseException as exc:
                if isinstance(exc, KeyboardInterrupt):
                    raise
                outcome = exc
            finally:
                signal.alarm(0)
            rows.append(
                {
                    "entry": entry,
                    "arg": arg,
                    "value": repr(value),
                    "problem": judge(entry, arg, value, outcome),
                    "error": None
                    if outcome is None
                    else f"{type(outcome).__name__}: {str(outcome)[:300]}",
                    "seconds": time.perf_counter() - t0,
                }
            )
    return rows


def run(seconds: int, only: list[str] | None) -> dict:
    f = fixtures()
    rows = []
    for entry, fn, kwargs in cases(f):
        if not only or entry in only:
            rows += probe(entry, fn, kwargs, seconds)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB → GiB
    return {"rows": rows, "failures": [r for r in rows if r.get("problem")], "peak_rss_gib": peak}


def _cap_memory(gib: float) -> None:
    with open("/proc/self/status") as fh:
        vm = next(int(line.split()[1]) for line in fh if line.startswith("VmSize:")) * 1024
    limit = vm + int(gib * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", required=True)
    ap.add_argument("--seconds", type=int, default=30)
    ap.add_argument("--gib", type=float, default=2.0)
    ap.add_argument("--only", nargs="*")
    ns = ap.parse_args(argv)
    _cap_memory(ns.gib)
    report = run(ns.seconds, ns.only)
    with open(ns.report, "w") as fh:
        json.dump(report, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
