r"""``platoon-design``: the command line, a thin layer over :mod:`platoon_design.config`,
:func:`platoon_design.sweep.evaluate` and :func:`platoon_design.sweep.run`.

Every subcommand reads an optional configuration file (``--config FILE``, TOML or JSON, see
:mod:`platoon_design.config`), applies its flags and any ``--set section.key=value`` on top
(a flag overrides its key in the file and clears the keys it excludes, e.g. ``--gains FILE``
clears the file's ``[design]``; see :meth:`platoon_design.config.Config.overridden`), runs
the API, prints a readable table and, with ``--output``, writes the results as JSON
(``{"command", "version", "config", "task", "seed", "metrics", "result", "extra"}``;
``result`` is the API result's ``to_dict()``, readable back with its ``from_dict``).
``sweep`` writes JSON lines instead.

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

from . import _cli_parser
from .errors import ConfigError

__all__ = ["main"]

_PROG = _cli_parser.PROG


# ---------------------------------------------------------------------------- parser
_COMMANDS = _cli_parser.COMMANDS
_IMPLIES = _cli_parser.IMPLIES


def __getattr__(name: str):
    # ``_GROUPS``, the generated flag table (group → ``(flag, config key, argparse keywords)``),
    # is built on first use: its help text shows defaults read from the API modules.
    if name == "_GROUPS":
        return _cli_parser.groups_table()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def build_parser(
    command: str | None = None, *, help_defaults: bool = True
) -> argparse.ArgumentParser:
    """The argument parser of ``platoon-design``: every subcommand, or only ``command``'s.

    ``help_defaults=False`` leaves the defaults out of the flags' help (they are read from
    the API sources, a fifth of the start-up of ``design --n 6``); parsing is the same.
    """
    return _cli_parser.build_parser(
        command, add_reproduce=_add_reproduce, help_defaults=help_defaults
    )


# ---------------------------------------------------------------------------- configuration
def _config_from_args(args: argparse.Namespace):
    from .config import Config, load_config, parse_value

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
    if values:  # a flag overrides its key and clears the keys it excludes
        cfg = cfg.overridden(values, source="command line")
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
    if ev.task in ("simulate", "sumo") and hasattr(res, "summary"):
        return res.summary()
    if ev.task == "search":
        rows = [f"{'rank':>4}  {'lambda_max':>10}  {'lambda_min':>10}  links"]
        for k, c in enumerate(res.candidates, 1):
            links = " ".join(f"{i}-{j}" for i, j in c.links)
            rows.append(f"{k:>4}  {c.lambda_max:>10.6g}  {c.lambda_min:>10.6g}  {links}")
        return "\n".join(rows)
    return repr(res)


# ---------------------------------------------------------------------------- commands
def _codesign(cfg):
    """The ``codesign`` command: :func:`~platoon_design.codesign.co_design` on the config."""
    import numpy as np

    from ._support import require_supported
    from .codesign import co_design
    from .config.schema import _building
    from .sweep import Evaluation

    model, topology, opts = cfg.codesign_arguments()
    if hasattr(topology, "directed"):  # a Topology (BandwidthLimits search undirected ones)
        require_supported("co_design", topology, model, attack=opts["attack"])
    else:
        require_supported("co_design", None, model, attack=opts["attack"])
    with _building("codesign", cfg.source, api=True):
        res = co_design(topology, model=model, **opts)
    K = np.asarray(res.K, dtype=float)
    metrics = {
        "n": res.topology.n,
        "directed": res.topology.directed,
        "K": " ".join(f"{v:.6g}" for v in K.ravel()),
        "sigma": res.sigma,
        "gain_decay": res.gain_decay,
        "alpha": res.alpha,
        "gamma": res.gamma,
        "budget": res.budget,
        "required_budget": res.required_budget,
        "covered": res.covered,
        "scheme": res.scheme,
        **{f"broadcasts_{k}": v for k, v in res.broadcasts.items()},
    }
    return Evaluation("codesign", metrics, res, opts.get("seed", 0))


def _run_task(command: str, args: argparse.Namespace) -> int:
    from . import __version__
    from .sweep import evaluate

    cfg = _config_from_args(args)
    ev = _codesign(cfg) if command == "codesign" else evaluate(cfg, task=command)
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
        allow_outside=args.allow_output_outside,
    )
    print(res.summary())
    if res.errors:
        bad = [r for r in res.rows() if r.get("status") == "error"][:3]
        for r in bad:
            print(f"  error at point {r['index']}: {r['error']}")
    return 0


def _add_reproduce(sub) -> None:
    """The ``reproduce`` subcommand's parser."""
    from . import paper

    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser(
        "reproduce",
        help=_cli_parser.REPRODUCE_HELP,
        description=textwrap.dedent("""\
            Prints the tables of platoon_design.paper (the code path of
            examples/reproduce_paper.py and of the docs page): design_rows() (--part design:
            gain design, Section II and the appendix), triggering_rows() (--part triggering:
            triggering design and Theorems 1-2, Section III), tolerance_rows() (--part
            tolerance: the Example 1 budget, bracketed) and simulation_rows() (--part
            simulation: Section V, Table I; figures saved to --figures); --part all runs the
            four. Prints paper | toolbox | status | why."""),
        formatter_class=fmt,
        epilog="example: platoon-design reproduce --part all --figures out/ --output repro.json",
    )
    p.add_argument(
        "--part",
        choices=(*paper.PARTS, "all"),
        default="all",
        help="which tables [all]",
    )
    p.add_argument("--figures", metavar="DIR", help="save the simulation figures (PNG) in DIR")
    p.add_argument("--output", metavar="FILE", help="write the rows as JSON to FILE")
    p.add_argument("--traceback", action="store_true", help="show tracebacks of errors")


def _run_reproduce(args: argparse.Namespace) -> int:
    from . import __version__, paper

    parts = paper.PARTS if args.part == "all" else (args.part,)
    tables = {}
    for i, part in enumerate(parts):
        if i:
            print()
        figures = args.figures if part == "simulation" else None
        if figures:
            pathlib.Path(figures).mkdir(parents=True, exist_ok=True)
        print(f"[{i + 1}/{len(parts)}] {paper.TITLES[part]} ...", file=sys.stderr, flush=True)
        tables[part] = paper.part_rows(part, output_dir=figures)
        print(paper.format_table(tables[part], title=paper.TITLES[part]))
    print()
    print(paper.summary(tables))
    if args.figures and "simulation" in parts:
        print(f"\nfigures saved in {args.figures}")
    if args.output:
        _write_json(args.output, {"command": "reproduce", "version": __version__, "tables": tables})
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
    argv = list(sys.argv[1:] if argv is None else argv)
    command = argv[0] if argv else None
    if command not in (*_COMMANDS, "sweep", "reproduce"):
        _cli_parser.top_parser().parse_args(argv)  # help, version or a usage error: exits
    parser = build_parser(command, help_defaults=_cli_parser.wants_help(argv))
    args, extra = parser.parse_known_args(argv)
    if extra:
        _cli_parser.reject_unknown(parser, command, extra)  # exits 2, suggesting a flag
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
    except RecursionError:  # a structure nested too deeply for Python (user input)
        if args.traceback:
            raise
        print(f"{_PROG} {args.command}: error: input nested too deeply", file=sys.stderr)
        return 2
    except (ValueError, TypeError, RuntimeError, ArithmeticError, ImportError, OSError) as exc:
        if args.traceback:
            raise
        print(f"{_PROG} {args.command}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess in the tests
    sys.exit(main())
