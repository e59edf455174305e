"""The help text of ``platoon-design``'s flags: one line per config key, nothing else.

Types, choices and defaults are not written here: :mod:`platoon_design._cli_parser`
reads them from the config schema and from the API the key feeds.
"""

from __future__ import annotations

import argparse

PROG = "platoon-design"


# ---------------------------------------------------------------------------- value parsers
def _edges(text: str) -> list:
    """``"0-1,0-2,1-4:0.5"`` → ``[[0, 1], [0, 2], [1, 4, 0.5]]``."""
    out = []
    for item in text.replace(" ", "").split(","):
        if not item:
            continue
        link, _, w = item.partition(":")
        i, sep, j = link.partition("-")
        try:
            e = [int(i), int(j)] + ([float(w)] if w else [])
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"edges must look like 0-1,1-2 or 0-1:0.5 (weighted), got {item!r}"
            ) from None
        if not sep:
            raise argparse.ArgumentTypeError(f"an edge is i-j, got {item!r}")
        out.append(e)
    return out


def _ints(text: str) -> list:
    try:
        return [int(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected integers separated by commas, got {text!r}"
        ) from None


# ---------------------------------------------------------------------------- help text
#: The search's algorithm and time limit (also offered by ``mitigate``).
_SEARCH_ALGORITHM = (
    ("--search-method", "search.method", "exact branch and bound or heuristic", {}),
    ("--time-limit", "search.time_limit", "seconds", {}),
)

#: group → ``(flag, config key, help, extra argparse keywords)``. Types, choices and
#: defaults are not written here: they come from the schema and the API.
_HELP: dict[str, list[tuple[str, str, str, dict]]] = {
    "model": [
        (
            "--model",
            "model.kind",
            "vehicle model: Euler or exact (ZOH) double integrator, actuator lag, or "
            "matrices A, B (discrete, or continuous and sampled) given with --set",
            {},
        ),
        (
            "--sampling-time",
            "model.sampling_time",
            "sampling period T in seconds",
            {"metavar": "T"},
        ),
        (
            "--tau",
            "model.tau",
            "actuator time constant tau (s) of the lag model (implies --model lag)",
            {"metavar": "TAU"},
        ),
    ],
    "topology": [
        (
            "--topology",
            "topology.kind",
            "topology kind (pf, plf, tpf, tplf: directed predecessor(-leader) following)",
            {},
        ),
        ("--n", "topology.n", "number of followers", {"metavar": "N"}),
        (
            "--r",
            "topology.r",
            "pf, plf: number of predecessors each follower listens to",
            {"metavar": "R"},
        ),
        (
            "--directed",
            "topology.directed",
            "edges, laplacian: read the pairs as arcs i -> j / the in-degree Laplacian",
            {},
        ),
        (
            "--edges",
            "topology.edges",
            "links, 0 = leader, e.g. 0-1,0-2,0-3,1-4,2-5,3-6 (implies --topology edges)",
            {"type": _edges, "metavar": "I-J,..."},
        ),
    ],
    "design": [
        (
            "--method",
            "design.method",
            "gain synthesis: the paper's MARE route or direct LMI synthesis",
            {},
        ),
        (
            "--xi",
            "design.xi",
            "Riccati parameter xi (default: the best in the admissible window)",
            {},
        ),
        ("--W", "design.W", "right-hand side W = w*I of the MARE", {}),
        ("--spectrum", "design.spectrum", "eigenvalues used in (13), (15), (16)", {}),
        (
            "--attack-margin",
            "design.attack_margin",
            "lmi only: certificate must also hold with kv + margin",
            {},
        ),
        ("--solver", "design.solver", "cvxpy solver", {}),
        (
            "--gains",
            "gains.file",
            "use the gain design in FILE (JSON from 'design --output') instead of designing",
            {"metavar": "FILE"},
        ),
    ],
    "bare_gain": [
        (
            "--K",
            "gains.K",
            "simulate with this bare gain [kp, kv] instead of a design",
            {"metavar": ("KP", "KV")},
        )
    ],
    "trigger_design": [
        ("--scheme", "trigger.scheme", "broadcast rule", {}),
        ("--sigma", "trigger.sigma", "trigger threshold sigma >= 0", {}),
        ("--objective", "trigger.objective", "co-design objective of design_triggering", {}),
        (
            "--certificate",
            "trigger.certificate",
            "rigorous S-procedure LMI or the paper's formulas (flagged)",
            {},
        ),
    ],
    "trigger_options": [
        (
            "--multipliers",
            "trigger.multipliers",
            "lmi: S-procedure multipliers per vehicle or one aggregated (scalable, more conservative)",
            {},
        ),
        ("--partial", "trigger.partial", "paper: the constant of (21)", {}),
        ("--W1", "trigger.W1", "paper: split W = W1 + W2 (default: searched)", {}),
        ("--beta", "trigger.beta", "paper: Young's beta (default: searched)", {}),
    ],
    "trigger_dynamic": [
        ("--rho", "trigger.rho", "dynamic rule: rho in (0, 1)", {}),
        ("--vartheta", "trigger.vartheta", "dynamic rule: vartheta in (0, 1)", {}),
        ("--theta", "trigger.theta", "dynamic rule: theta > 0", {}),
        ("--mu0", "trigger.mu0", "dynamic rule: mu_i(0) > 0", {}),
    ],
    "trigger_sim": [
        (
            "--design-trigger",
            "trigger.design",
            "design the rule with design_triggering, then simulate it",
            {},
        )
    ],
    "attack_kv": [
        ("--attacked-kv", "attack.attacked_kv", "kv while attacked", {}),
        (
            "--gain-offset",
            "attack.gain_offset",
            "added to kv while attacked (instead of --attacked-kv)",
            {},
        ),
    ],
    "attack_gain": [
        (
            "--targets",
            "attack.targets",
            "attacked followers (default every follower)",
            {"type": _ints, "metavar": "I,J,..."},
        )
    ],
    "attack_sequence": [
        (
            "--sequence",
            "attack.sequence",
            "when the attack is active (reference: 12 steps every 100; random draws from the budget)",
            {},
        ),
        (
            "--attack-start",
            "attack.start_step",
            "persistent attack from this step (implies --sequence persistent)",
            {"metavar": "STEP"},
        ),
    ],
    "budget": [
        (
            "--budget",
            "budget.preset",
            "budget preset (zeta0, tau0, F0, f0) of the paper's Example 1",
            {},
        ),
        ("--zeta0", "budget.zeta0", "duration slack zeta0 (s)", {}),
        ("--tau0", "budget.tau0", "attacked-time fraction tau0 in (0, 1)", {}),
        ("--F0", "budget.F0", "frequency slack F0", {}),
        ("--f0", "budget.f0", "attack frequency f0 (1/s)", {}),
        ("--delta-star", "budget.delta_star", "Delta* (s) for the secure-consensus verdict", {}),
    ],
    "simulation": [
        ("--steps", "simulation.steps", "number of steps", {}),
        ("--seed", "simulation.seed", "seed of the random draws", {}),
        ("--spacing", "simulation.spacing", "desired spacing d (m)", {}),
        ("--hold", "simulation.hold", "estimate held between broadcasts", {}),
        (
            "--control",
            "simulation.control",
            "recompute u every step, or hold it between own broadcasts",
            {},
        ),
        (
            "--initial-state",
            "simulation.initial_state",
            "initial states (auto: the paper's for N = 6, else random)",
            {},
        ),
        (
            "--scenarios",
            "simulation.scenarios",
            "run a Monte Carlo batch of this many scenarios (simulate_batch)",
            {},
        ),
        (
            "--envelope",
            "simulation.envelope",
            "batch: check V(t) against the certified envelope",
            {},
        ),
    ],
    "limits": [
        (
            "--comm-range",
            "limits.comm_range",
            "largest |i - j| of a link (leader at 0)",
            {"metavar": "R"},
        ),
        ("--max-degree", "limits.max_degree", "links per follower, pin included", {}),
        ("--leader-fanout", "limits.leader_fanout", "followers the leader pins", {}),
        ("--max-links", "limits.max_links", "total links, pins included", {}),
    ],
    "search": [
        (
            "--lambda-min-floor",
            "search.lambda_min_floor",
            "only topologies with lambda_min(H) >= this",
            {},
        ),
        ("--top", "search.top", "candidates to return", {}),
        *_SEARCH_ALGORITHM,
    ],
    "search_mitigate": list(_SEARCH_ALGORITHM),
    "mitigate": [
        (
            "--ignore-consensus-window",
            "mitigate.keep_consensus_window",
            "do not require the new topology to keep the consensus window (15)",
            {"action": "store_const", "const": False},
        )
    ],
    "codesign": [
        ("--objective", "codesign.objective", "what the co-design optimises", {}),
        (
            "--required-budget",
            "codesign.budget",
            "affected fraction r the certificate must exceed (needs an [attack])",
            {"metavar": "R"},
        ),
        ("--required-decay", "codesign.required_decay", "certified decay per step at sigma", {}),
        ("--min-sigma", "codesign.min_sigma", "smallest admissible sigma", {}),
        (
            "--max-consensus-time",
            "codesign.max_consensus_time",
            "min_broadcasts: drop designs whose simulated consensus is later (s)",
            {},
        ),
        (
            "--kp-range",
            "codesign.kp_range",
            "kp range of the gain grid (log-spaced)",
            {"metavar": ("LOW", "HIGH")},
        ),
        ("--kp-grid", "codesign.grid", "grid points per gain axis", {"metavar": "G"}),
        ("--candidates", "codesign.candidates", "certified designs ranked", {}),
        ("--rule", "codesign.scheme", "static rule, or also try the dynamic one", {}),
        ("--codesign-steps", "codesign.steps", "horizon of the ranking simulations", {}),
    ],
    "sweep": [
        ("--task", "sweep.task", "what each point runs", {}),
        ("--mode", "sweep.mode", "grid (Cartesian product) or random sample", {}),
        ("--samples", "sweep.samples", "random mode: number of points", {"metavar": "N"}),
        (
            "--sweep-seed",
            "sweep.seed",
            "seed from which every task's seed is derived",
            {"metavar": "SEED"},
        ),
        ("--repeats", "sweep.repeats", "runs per point, each with its own seed", {"metavar": "R"}),
    ],
}

_HELP["sumo"] = [
    (
        "--model-lag",
        "sumo.model_lag",
        "CC engine lag tau (s): fidelity (b); absent: the exact ZOH double integrator (a)",
        {"metavar": "TAU"},
    ),
    ("--max-accel", "sumo.max_accel", "engine acceleration limit (m/s^2), with --model-lag", {}),
    ("--max-decel", "sumo.max_decel", "engine deceleration limit (m/s^2), with --model-lag", {}),
    ("--vehicle-length", "sumo.vehicle_length", "vehicle length (m), gaps bumper to bumper", {}),
    ("--emergency-decel", "sumo.emergency_decel", "deceleration counted as emergency braking", {}),
    ("--stop-at-collision", "sumo.stop_at_collision", "end the run at the first collision", {}),
    (
        "--sumo-dir",
        "sumo.output_dir",
        "keep the SUMO scenario (network, routes, sumo-gui config) in DIR",
        {"metavar": "DIR"},
    ),
    ("--fcd", "sumo.fcd", "write the SUMO trace platoon.fcd.xml into --sumo-dir", {}),
]

#: Config keys whose default belongs to an API: key → (module, callable, parameter).
_API_DEFAULTS: dict[str, tuple[str, str, str]] = {
    "model.sampling_time": ("platoon_design.model", "PlatoonModel", "sampling_time"),
    **{
        f"design.{p}": ("platoon_design.gains.synthesis", "design_gains", p)
        for p in ("method", "W", "spectrum", "attack_margin", "solver")
    },
    **{
        f"trigger.{p}": ("platoon_design.triggering", "design_triggering", p)
        for p in ("objective", "certificate", "multipliers", "partial")
    },
    **{
        f"simulation.{p}": ("platoon_design.simulation", "simulate", p)
        for p in ("steps", "spacing", "hold", "control")
    },
    "search.top": ("platoon_design.mitigation", "search_topologies", "top"),
    "search.method": ("platoon_design.mitigation", "search_topologies", "method"),
    "attack.attacked_kv": ("platoon_design.attacks", "GainAttack", "attacked_kv"),
}

_API_DEFAULTS.update(
    {
        f"sumo.{p}": ("platoon_design.sumo", "simulate_sumo", p)
        for p in ("vehicle_length", "emergency_decel")
    }
)
_API_DEFAULTS.update(
    {
        f"codesign.{p}": ("platoon_design.codesign", "co_design", p)
        for p in (
            "objective",
            "required_decay",
            "min_sigma",
            "kp_range",
            "grid",
            "candidates",
            "scheme",
            "steps",
        )
    }
)

_TITLES = {
    "model": "model",
    "topology": "topology",
    "design": "gain design",
    "bare_gain": "gain",
    "trigger_design": "trigger",
    "trigger_dynamic": "trigger",
    "trigger_sim": "trigger",
    "trigger_options": "trigger design options",
    "attack_kv": "attack",
    "attack_gain": "attack",
    "attack_sequence": "attack sequence",
    "budget": "attack budget",
    "simulation": "simulation",
    "limits": "bandwidth limits",
    "search": "topology search",
    "search_mitigate": "topology search",
    "mitigate": "mitigation",
    "sweep": "sweep",
}

COMMANDS: dict[str, dict] = {
    "design": {
        "groups": ("model", "topology", "design"),
        "help": "design a consensus gain K with a Lyapunov certificate (design_gains)",
        "sections": "[model], [topology], [design]",
        "example": "platoon-design design --n 6 --xi 0.98995 --output design.json",
    },
    "trigger": {
        "groups": (
            "model",
            "topology",
            "design",
            "trigger_design",
            "trigger_options",
            "trigger_dynamic",
            "attack_kv",
            "attack_gain",
            "budget",
        ),
        "help": "design an event-triggering rule and certify it under attack "
        "(design_triggering; secure_consensus with a budget)",
        "sections": "[model], [topology], [design] or [gains], [trigger], [attack], [budget]",
        "example": "platoon-design trigger --gains design.json --sigma 0 --budget paper_example1",
    },
    "simulate": {
        "groups": (
            "model",
            "topology",
            "design",
            "bare_gain",
            "trigger_design",
            "trigger_dynamic",
            "trigger_sim",
            "trigger_options",
            "attack_kv",
            "attack_gain",
            "attack_sequence",
            "budget",
            "simulation",
        ),
        "help": "simulate the platoon under a broadcast rule and an attack (simulate; "
        "simulate_batch with --scenarios)",
        "sections": "[model], [topology], [design] or [gains], [trigger], [attack], [budget], "
        "[simulation]",
        "example": "platoon-design simulate --sigma 1e-3 --sequence reference --steps 500",
    },
    "search": {
        "groups": ("topology", "limits", "search"),
        "help": "find the topologies with the smallest lambda_max(H) under bandwidth limits "
        "(search_topologies)",
        "sections": "[topology] (n), [limits], [search]",
        "example": "platoon-design search --n 6 --comm-range 3",
    },
    "mitigate": {
        "groups": (
            "model",
            "topology",
            "design",
            "attack_kv",
            "limits",
            "search_mitigate",
            "mitigate",
        ),
        "help": "find a topology on which the attacked gain satisfies Lemma 1 (mitigate)",
        "sections": "[model], [topology], [design] or [gains], [attack], [limits], "
        "[search] (method, time_limit), [mitigate]",
        "example": "platoon-design mitigate --attacked-kv 3.25 --comm-range 3",
    },
}

_TITLES["sumo"] = "SUMO"
_TITLES["codesign"] = "co-design"
COMMANDS["codesign"] = {
    "groups": ("model", "topology", "codesign", "attack_kv", "attack_gain", "budget", "limits"),
    "help": "co-design topology, gain and trigger with every certificate (co_design); "
    "--output writes the CoDesign, read back (and re-checked) by CoDesign.from_dict",
    "sections": "[model], [topology] or [limits], [codesign], [attack] (absent: decay "
    "only), [budget]",
    "example": "platoon-design codesign --topology plf --n 8 --tau 0.5 --objective max_sigma "
    "--output codesign.json",
}
COMMANDS["sumo"] = {
    "groups": (*COMMANDS["simulate"]["groups"], "sumo"),
    "help": "run the platoon in SUMO through libsumo: the toolbox's broadcast rule, hold and "
    "attack drive SUMO's vehicles (platoon_design.sumo.simulate_sumo; needs the sumo extra)",
    "sections": COMMANDS["simulate"]["sections"] + ", [sumo]",
    "example": "platoon-design sumo --sigma 1e-7 --sequence persistent --attack-start 200 "
    "--model-lag 0.5 --steps 500",
}

SWEEP_HELP = "run or resume a parameter sweep (platoon_design.sweep.run)"
REPRODUCE_HELP = (
    "reproduce the paper's tables and figures (examples/reproduce_paper.py's code path)"
)

#: A flag that also sets another key (unless that key is given too).
IMPLIES = {
    "model.tau": ("model.kind", "lag"),
    "topology.edges": ("topology.kind", "edges"),
    "attack.start_step": ("attack.sequence", "persistent"),
}
