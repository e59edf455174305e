r"""``platoon-design``: the command line, a thin layer over :mod:`platoon_design.config`,
:func:`platoon_design.sweep.evaluate` and :func:`platoon_design.sweep.run`.

Every subcommand reads an optional configuration file (``--config FILE``, TOML or JSON, see
:mod:`platoon_design.config`), applies its flags and any ``--set section.key=value`` on top
(flags win over the file), runs the API, prints a readable table and, with ``--output``,
writes the results as JSON (``{"command", "version", "config", "task", "seed", "metrics",
"result", "extra"}``; ``result`` is the API result's ``to_dict()``, readable back with its
``from_dict``). ``sweep`` writes JSON lines instead.

Exit status: 0 success; 2 bad usage or configuration (the message names the key and the
file); 1 the computation failed (infeasible design, solver failure, missing optional
module), with the reason on stderr. ``--traceback`` shows the Python traceback instead.

Run ``platoon-design COMMAND --help`` (or ``python -m platoon_design.cli COMMAND --help``)
for each command's flags.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import textwrap
from collections.abc import Sequence

from .config import Config, load_config, parse_value
from .errors import ConfigError

__all__ = ["main"]

_PROG = "platoon-design"


# ---------------------------------------------------------------------------- flag tables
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


# (flag, config key, argparse keywords)
_F = float
_GROUPS: dict[str, list[tuple[str, str, dict]]] = {
    "model": [
        (
            "--sampling-time",
            "model.sampling_time",
            {"type": _F, "metavar": "T", "help": "sampling period T in seconds [0.2]"},
        ),
    ],
    "topology": [
        (
            "--topology",
            "topology.kind",
            {
                "choices": ("bidirectional", "bidirectional_leader", "edges", "laplacian"),
                "help": "topology kind [bidirectional]",
            },
        ),
        ("--n", "topology.n", {"type": int, "metavar": "N", "help": "number of followers [6]"}),
        (
            "--edges",
            "topology.edges",
            {
                "type": _edges,
                "metavar": "I-J,...",
                "help": "links, 0 = leader, e.g. 0-1,0-2,0-3,1-4,2-5,3-6 (implies --topology edges)",
            },
        ),
    ],
    "design": [
        (
            "--method",
            "design.method",
            {
                "choices": ("riccati", "lmi"),
                "help": "gain synthesis: the paper's MARE route or direct LMI synthesis [riccati]",
            },
        ),
        (
            "--xi",
            "design.xi",
            {
                "type": _F,
                "help": "Riccati parameter xi (default: the best in the admissible window)",
            },
        ),
        ("--W", "design.W", {"type": _F, "help": "right-hand side W = w*I of the MARE [1]"}),
        (
            "--spectrum",
            "design.spectrum",
            {
                "choices": ("laplacian", "pinned"),
                "help": "eigenvalues used in (13), (15), (16) [laplacian]",
            },
        ),
        (
            "--attack-margin",
            "design.attack_margin",
            {"type": _F, "help": "lmi only: certificate must also hold with kv + margin [0]"},
        ),
        ("--solver", "design.solver", {"help": "cvxpy solver [CLARABEL]"}),
        (
            "--gains",
            "gains.file",
            {
                "metavar": "FILE",
                "help": "use the gain design in FILE (JSON from 'design --output') instead of designing",
            },
        ),
    ],
    "bare_gain": [
        (
            "--K",
            "gains.K",
            {
                "type": _F,
                "nargs": 2,
                "metavar": ("KP", "KV"),
                "help": "simulate with this bare gain [kp, kv] instead of a design",
            },
        ),
    ],
    "trigger_design": [
        (
            "--scheme",
            "trigger.scheme",
            {"choices": ("static", "dynamic", "periodic"), "help": "broadcast rule [static]"},
        ),
        ("--sigma", "trigger.sigma", {"type": _F, "help": "trigger threshold sigma >= 0"}),
        (
            "--objective",
            "trigger.objective",
            {
                "choices": ("max_decay", "max_budget", "max_sigma"),
                "help": "co-design objective of design_triggering",
            },
        ),
        (
            "--certificate",
            "trigger.certificate",
            {
                "choices": ("lmi", "paper"),
                "help": "rigorous S-procedure LMI or the paper's formulas (flagged) [lmi]",
            },
        ),
    ],
    "trigger_options": [
        (
            "--multipliers",
            "trigger.multipliers",
            {
                "choices": ("auto", "per_vehicle", "aggregated"),
                "help": "lmi: S-procedure multipliers per vehicle or one aggregated "
                "(scalable, more conservative) [auto]",
            },
        ),
        (
            "--partial",
            "trigger.partial",
            {"type": _F, "help": "paper: the constant of (21) [0.01]"},
        ),
        ("--W1", "trigger.W1", {"type": _F, "help": "paper: split W = W1 + W2 [searched]"}),
        ("--beta", "trigger.beta", {"type": _F, "help": "paper: Young's beta [searched]"}),
    ],
    "trigger_dynamic": [
        ("--rho", "trigger.rho", {"type": _F, "help": "dynamic rule: rho in (0, 1)"}),
        (
            "--vartheta",
            "trigger.vartheta",
            {"type": _F, "help": "dynamic rule: vartheta in (0, 1)"},
        ),
        ("--theta", "trigger.theta", {"type": _F, "help": "dynamic rule: theta > 0"}),
        ("--mu0", "trigger.mu0", {"type": _F, "help": "dynamic rule: mu_i(0) > 0"}),
    ],
    "trigger_sim": [
        (
            "--design-trigger",
            "trigger.design",
            {
                "action": "store_const",
                "const": True,
                "help": "design the rule with design_triggering, then simulate it",
            },
        ),
    ],
    "attack_kv": [
        (
            "--attacked-kv",
            "attack.attacked_kv",
            {"type": _F, "help": "kv while attacked (default 3.25)"},
        ),
        (
            "--gain-offset",
            "attack.gain_offset",
            {"type": _F, "help": "added to kv while attacked (instead of --attacked-kv)"},
        ),
    ],
    "attack_gain": [
        (
            "--targets",
            "attack.targets",
            {
                "type": _ints,
                "metavar": "I,J,...",
                "help": "attacked followers (default every follower)",
            },
        ),
    ],
    "attack_sequence": [
        (
            "--sequence",
            "attack.sequence",
            {
                "choices": ("none", "reference", "periodic", "intervals", "persistent", "random"),
                "help": "when the attack is active [reference: 12 steps every 100]; random draws "
                "from the budget",
            },
        ),
        (
            "--attack-start",
            "attack.start_step",
            {
                "type": int,
                "metavar": "STEP",
                "help": "persistent attack from this step (implies --sequence persistent)",
            },
        ),
    ],
    "budget": [
        (
            "--budget",
            "budget.preset",
            {
                "choices": ("paper_example1",),
                "help": "budget preset (zeta0, tau0, F0, f0) = (3, 0.12, 4, 0.05)",
            },
        ),
        ("--zeta0", "budget.zeta0", {"type": _F, "help": "duration slack zeta0 (s)"}),
        ("--tau0", "budget.tau0", {"type": _F, "help": "attacked-time fraction tau0 in (0, 1)"}),
        ("--F0", "budget.F0", {"type": _F, "help": "frequency slack F0"}),
        ("--f0", "budget.f0", {"type": _F, "help": "attack frequency f0 (1/s)"}),
        (
            "--delta-star",
            "budget.delta_star",
            {"type": _F, "help": "Delta* (s) for the secure-consensus verdict [0]"},
        ),
    ],
    "simulation": [
        ("--steps", "simulation.steps", {"type": int, "help": "number of steps [500]"}),
        ("--seed", "simulation.seed", {"type": int, "help": "seed of the random draws [0]"}),
        ("--spacing", "simulation.spacing", {"type": _F, "help": "desired spacing d (m) [20]"}),
        (
            "--hold",
            "simulation.hold",
            {
                "choices": ("predictor", "zoh"),
                "help": "estimate held between broadcasts [predictor]",
            },
        ),
        (
            "--control",
            "simulation.control",
            {
                "choices": ("every_step", "held"),
                "help": "recompute u every step, or hold it between own broadcasts [every_step]",
            },
        ),
        (
            "--initial-state",
            "simulation.initial_state",
            {
                "choices": ("auto", "paper", "random"),
                "help": "initial states [auto: the paper's for N = 6, else random]",
            },
        ),
        (
            "--scenarios",
            "simulation.scenarios",
            {
                "type": int,
                "help": "run a Monte Carlo batch of this many scenarios (simulate_batch)",
            },
        ),
        (
            "--envelope",
            "simulation.envelope",
            {
                "action": "store_const",
                "const": True,
                "help": "batch: check V(t) against the certified envelope",
            },
        ),
    ],
    "limits": [
        (
            "--comm-range",
            "limits.comm_range",
            {"type": int, "metavar": "R", "help": "largest |i - j| of a link (leader at 0)"},
        ),
        (
            "--max-degree",
            "limits.max_degree",
            {"type": int, "help": "links per follower, pin included"},
        ),
        (
            "--leader-fanout",
            "limits.leader_fanout",
            {"type": int, "help": "followers the leader pins"},
        ),
        ("--max-links", "limits.max_links", {"type": int, "help": "total links, pins included"}),
    ],
    "search": [
        (
            "--lambda-min-floor",
            "search.lambda_min_floor",
            {"type": _F, "help": "only topologies with lambda_min(H) >= this"},
        ),
        ("--top", "search.top", {"type": int, "help": "candidates to return [10]"}),
        (
            "--search-method",
            "search.method",
            {
                "choices": ("auto", "exact", "heuristic"),
                "help": "exact branch and bound or heuristic [auto]",
            },
        ),
        ("--time-limit", "search.time_limit", {"type": _F, "help": "seconds"}),
    ],
    "search_mitigate": [
        (
            "--search-method",
            "search.method",
            {
                "choices": ("auto", "exact", "heuristic"),
                "help": "exact branch and bound or heuristic [auto]",
            },
        ),
        ("--time-limit", "search.time_limit", {"type": _F, "help": "seconds"}),
    ],
    "mitigate": [
        (
            "--ignore-consensus-window",
            "mitigate.keep_consensus_window",
            {
                "action": "store_const",
                "const": False,
                "help": "do not require the new topology to keep the consensus window (15)",
            },
        ),
    ],
}

_COMMANDS: dict[str, dict] = {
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

_IMPLIES = {
    "topology.edges": ("topology.kind", "edges"),
    "attack.start_step": ("attack.sequence", "persistent"),
}


def _add_common(p: argparse.ArgumentParser, *, output_help: str) -> None:
    g = p.add_argument_group("configuration and output")
    g.add_argument(
        "--config",
        metavar="FILE",
        help="TOML or JSON configuration (the sections read are listed at the end); flags override it",
    )
    g.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="set any config key, e.g. --set design.W=2.0 --set "
        "'topology.edges=[[0,1],[1,2]]' (value parsed as JSON/TOML, else text); "
        "repeatable, applied last",
    )
    g.add_argument("--output", metavar="FILE", help=output_help)
    g.add_argument(
        "--traceback",
        action="store_true",
        help="show the Python traceback of an error instead of a one-line message",
    )


def _add_groups(p: argparse.ArgumentParser, groups: Sequence[str]) -> None:
    titles = {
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
    }
    seen: dict[str, argparse._ArgumentGroup] = {}
    for name in groups:
        title = titles[name]
        g = seen.get(title) or p.add_argument_group(title)
        seen[title] = g
        for flag, key, kw in _GROUPS[name]:
            kw = dict(kw)
            kw["help"] = f"{kw.get('help', '')} ({key})".strip()
            if "choices" not in kw and kw.get("action") is None:
                kw.setdefault("metavar", flag.lstrip("-").upper().replace("-", "_"))
            g.add_argument(flag, dest=f"cfg:{key}", default=None, **kw)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``platoon-design`` (all subcommands)."""
    from . import __version__

    parser = argparse.ArgumentParser(
        prog=_PROG,
        description="Certified design of secure event-triggered platoon controllers: gains, "
        "triggering rules, simulations, topology search and mitigation, parameter sweeps.",
        epilog="Run 'platoon-design COMMAND --help' for the flags of a command. Configuration "
        "files: see the module docstring of platoon_design.config.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    fmt = argparse.RawDescriptionHelpFormatter
    for name, spec in _COMMANDS.items():
        p = sub.add_parser(
            name,
            help=spec["help"],
            description=spec["help"],
            formatter_class=fmt,
            epilog=f"config sections read: {spec['sections']}\nexample: {spec['example']}",
        )
        _add_common(p, output_help="write the results as JSON to FILE")
        _add_groups(p, spec["groups"])

    p = sub.add_parser(
        "sweep",
        help="run or resume a parameter sweep (platoon_design.sweep.run)",
        description=textwrap.dedent("""\
            Run a grid or a random sample over any config keys, one task per point (and
            repeat), each with a deterministic seed. Rows are appended to a JSON-lines file as
            tasks finish (pandas.read_json(path, lines=True)); re-running the same command
            resumes a killed run without recomputing or duplicating anything."""),
        formatter_class=fmt,
        epilog=textwrap.dedent("""\
            config sections read: every section, plus [sweep]:
              task, mode, samples, seed, repeats, workers, chunksize, output, and
              [sweep.parameters] (dotted key = list of values, or {low, high, log, integer}
              / {choices} with mode = "random")
            example:
              platoon-design sweep --config sweep.toml --output rows.jsonl --workers 2
              platoon-design sweep --config base.toml --grid trigger.sigma=1e-4,1e-3 \\
                  --grid topology.n=6,10 --output rows.jsonl --scheduler tcp://host:8786"""),
    )
    _add_common(p, output_help="the JSON-lines file of rows (default sweep.output)")
    g = p.add_argument_group("sweep")
    g.add_argument(
        "--task",
        dest="cfg:sweep.task",
        choices=("design", "trigger", "simulate", "search", "mitigate"),
        help="what each point runs [simulate] (sweep.task)",
    )
    g.add_argument(
        "--mode",
        dest="cfg:sweep.mode",
        choices=("grid", "random"),
        help="grid (Cartesian product) or random sample [grid] (sweep.mode)",
    )
    g.add_argument(
        "--samples",
        dest="cfg:sweep.samples",
        type=int,
        help="random mode: number of points (sweep.samples)",
    )
    g.add_argument(
        "--sweep-seed",
        dest="cfg:sweep.seed",
        type=int,
        help="seed from which every task's seed is derived [0] (sweep.seed)",
    )
    g.add_argument(
        "--repeats",
        dest="cfg:sweep.repeats",
        type=int,
        help="runs per point, each with its own seed [1] (sweep.repeats)",
    )
    g.add_argument(
        "--grid",
        metavar="KEY=V1,V2,...",
        action="append",
        default=[],
        help="add a swept key with these values (repeatable), e.g. --grid trigger.sigma=1e-4,1e-3",
    )
    g.add_argument(
        "--workers",
        type=int,
        help="local worker processes [sweep.workers, else the number of CPUs]; "
        "1 runs in this process",
    )
    g.add_argument("--chunksize", type=int, help="tasks per submitted chunk [auto]")
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster at ADDRESS (e.g. tcp://host:8786)",
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument(
        "--restart",
        action="store_true",
        help="delete the output (and its .meta.json) and start over",
    )

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's tables and figures (examples/reproduce_paper.py's code path)",
        description=textwrap.dedent("""\
            Runs the code path of examples/reproduce_paper.py: reproduction.design_rows()
            (--part design: gain design, Section II and the appendix),
            reproduction_triggering.triggering_rows() (--part triggering: triggering design
            and Theorems 1-2, Section III) and reproduction_simulation.simulation_rows()
            (--part simulation: Section V, Table I; figures saved to --figures); --part all
            runs the three. Prints paper | toolbox | status | why. Needs the source checkout
            (the examples/ directory next to the package)."""),
        formatter_class=fmt,
        epilog="example: platoon-design reproduce --part all --figures out/ --output repro.json",
    )
    p.add_argument(
        "--part",
        choices=("design", "triggering", "simulation", "all"),
        default="all",
        help="which tables [all]",
    )
    p.add_argument("--figures", metavar="DIR", help="save the simulation figures (PNG) in DIR")
    p.add_argument("--output", metavar="FILE", help="write the rows as JSON to FILE")
    p.add_argument("--traceback", action="store_true", help="show tracebacks of errors")
    return parser


# ---------------------------------------------------------------------------- configuration
def _config_from_args(args: argparse.Namespace) -> Config:
    values: dict[str, object] = {}
    for dest, v in vars(args).items():
        if dest.startswith("cfg:") and v is not None:
            key = dest[4:]
            values[key] = list(v) if isinstance(v, tuple) else v
            if key in _IMPLIES and _IMPLIES[key][0] not in values:
                values.setdefault(*_IMPLIES[key])
    for item in args.set:
        key, sep, text = item.partition("=")
        if not sep:
            raise ConfigError(
                f"command line: --set takes KEY=VALUE, got {item!r}", source="command line"
            )
        values[key.strip()] = parse_value(text)
    for item in getattr(args, "grid", []):
        key, sep, text = item.partition("=")
        if not sep:
            raise ConfigError(
                f"command line: --grid takes KEY=V1,V2,..., got {item!r}", source="command line"
            )
        values.setdefault("sweep.parameters", {})
        values["sweep.parameters"] = {
            **values["sweep.parameters"],
            key.strip(): [parse_value(v) for v in text.split(",") if v != ""],
        }
    cfg = load_config(args.config) if args.config else Config.from_dict({}, source="command line")
    if "sweep.parameters" in values:  # --grid adds to the file's parameters
        merged = dict(cfg.get("sweep.parameters", {}))
        merged.update(values.pop("sweep.parameters"))
        values["sweep.parameters"] = merged
    if values:
        cfg = cfg.with_values(values, source="command line")
    return cfg


# ---------------------------------------------------------------------------- printing
def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    text = str(v)
    return text if len(text) <= 100 else text[:97] + "..."


def format_table(metrics: dict, *, title: str = "") -> str:
    """Two-column ``key | value`` table of a metrics dict.

    Examples
    --------
    >>> print(format_table({"kp": 0.5, "proven": True}, title="t"))
    t
    kp     | 0.5
    proven | True
    """
    if not metrics:
        return title
    w = max(len(k) for k in metrics)
    lines = [title] if title else []
    lines += [f"{k:<{w}} | {_fmt(v)}" for k, v in metrics.items()]
    return "\n".join(lines)


def _write_json(path: str, data: dict) -> None:
    p = pathlib.Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, p)


def _details(ev) -> str:
    """Extra text printed below the metrics table."""
    res = ev.result
    if ev.task == "simulate" and hasattr(res, "summary"):
        return res.summary()
    if ev.task == "search":
        rows = [f"{'rank':>4}  {'lambda_max':>10}  {'lambda_min':>10}  links"]
        for k, c in enumerate(res.candidates, 1):
            links = " ".join(f"{i}-{j}" for i, j in c.links)
            rows.append(f"{k:>4}  {c.lambda_max:>10.6g}  {c.lambda_min:>10.6g}  {links}")
        return "\n".join(rows)
    return repr(res)


# ---------------------------------------------------------------------------- commands
def _run_task(command: str, args: argparse.Namespace) -> int:
    from . import __version__
    from .sweep import evaluate

    cfg = _config_from_args(args)
    ev = evaluate(cfg, task=command)
    print(format_table(ev.metrics, title=f"{_PROG} {command}"))
    print()
    print(_details(ev))
    for name, obj in ev.extra.items():
        if name != "gain_design":
            print(f"\n{name}: {obj!r}")
    if args.output:
        _write_json(
            args.output,
            {"command": command, "version": __version__, "config": cfg.to_dict(), **ev.to_dict()},
        )
        print(f"\nresults written to {args.output}")
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    from .sweep import run

    cfg = _config_from_args(args)
    res = run(
        cfg,
        output=args.output,
        scheduler=args.scheduler,
        workers=args.workers,
        chunksize=args.chunksize,
        progress=not args.no_progress,
        restart=args.restart,
    )
    print(res.summary())
    if res.errors:
        bad = [r for r in res.rows() if r.get("status") == "error"][:3]
        for r in bad:
            print(f"  error at point {r['index']}: {r['error']}")
    return 0


def _examples_dir() -> pathlib.Path:
    d = pathlib.Path(__file__).resolve().parents[1] / "examples"
    if not (d / "reproduction.py").is_file():
        raise FileNotFoundError(
            f"'reproduce' needs the source checkout's examples/ directory (looked in {d}); "
            "run examples/reproduce_paper.py from a clone of the repository"
        )
    return d


def _run_reproduce(args: argparse.Namespace) -> int:
    import importlib

    from . import __version__

    d = _examples_dir()
    if str(d) not in sys.path:
        sys.path.insert(0, str(d))
    repro = importlib.import_module("reproduction")
    tables = {}
    if args.part in ("design", "all"):
        tables["design"] = repro.design_rows()
        print(repro.format_table(tables["design"], title="Gain design (Section II, appendix)"))
    if args.part in ("triggering", "all"):
        trig = importlib.import_module("reproduction_triggering")
        tables["triggering"] = trig.triggering_rows()
        title = "Triggering design and Theorems 1-2 (Section III)"
        print()
        print(repro.format_table(tables["triggering"], title=title))
    if args.part in ("simulation", "all"):
        sim = importlib.import_module("reproduction_simulation")
        if args.figures:
            pathlib.Path(args.figures).mkdir(parents=True, exist_ok=True)
        tables["simulation"] = sim.simulation_rows(output_dir=args.figures)
        print()
        print(repro.format_table(tables["simulation"], title="Simulations (Section V, Table I)"))
        if args.figures:
            print(f"\nfigures saved in {args.figures}")
    if args.output:
        _write_json(
            args.output,
            {"command": "reproduce", "version": __version__, "examples": str(d), "tables": tables},
        )
        print(f"\nresults written to {args.output}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``platoon-design``; returns the exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 for a bad configuration or usage, 1 when the computation failed.

    Examples
    --------
    >>> main(["design", "--n", "4", "--xi", "0.99"])  # doctest: +ELLIPSIS
    platoon-design design
    kp              | ...
    GainDesign(method='riccati', ...)
    0
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "sweep":
            return _run_sweep(args)
        if args.command == "reproduce":
            return _run_reproduce(args)
        return _run_task(args.command, args)
    except ConfigError as exc:
        if args.traceback:
            raise
        print(f"{_PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError, RuntimeError, ArithmeticError, ImportError, OSError) as exc:
        if args.traceback:
            raise
        print(f"{_PROG} {args.command}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess in the tests
    sys.exit(main())
