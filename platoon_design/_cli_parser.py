"""The argument parser of ``platoon-design``, generated from the config schema.

Each flag is one config key: its type, choices and ``nargs`` come from
:data:`platoon_design.config.SCHEMA`, its help text from :mod:`platoon_design._cli_help`, and the
default shown in brackets from the API the key feeds (``inspect.signature``) or, for the
keys the configuration itself defaults, from :data:`platoon_design.config.schema.DEFAULTS`.
No default is written twice.

The top-level parser (``platoon-design --help``, ``--version``) is built without
importing the toolbox; a subcommand's parser imports the schema (and, for the defaults
shown by ``--help``, the API modules it runs anyway).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import pathlib
import textwrap
from collections.abc import Sequence

from ._cli_help import (
    _API_DEFAULTS,
    _HELP,
    _TITLES,
    COMMANDS,
    IMPLIES,
    PROG,
    REPRODUCE_HELP,
    SWEEP_HELP,
)

__all__ = ["COMMANDS", "IMPLIES", "PROG", "REPRODUCE_HELP", "build_parser", "top_parser"]


# ---------------------------------------------------------------------------- generation
def _schema_kwargs(key: str) -> dict:
    """argparse ``type``/``choices``/``nargs``/``action`` of a config key, from its schema type."""
    from .config import schema as s

    section, name = key.split(".")
    t = s.SCHEMA[section][name]
    if isinstance(t, s._Either):  # a number or one per follower / a matrix: the flag takes one
        t = t.types[0]
    if isinstance(t, s._Bool):
        return {"action": "store_const", "const": True}
    if isinstance(t, s._Real):
        return {"type": float}
    if isinstance(t, s._Int):
        return {"type": int}
    if isinstance(t, s._Str):
        return {} if t.choices is None else {"choices": t.choices}
    if isinstance(t, s._List) and t.lengths is not None and len(t.lengths) == 1:
        return {"type": float, "nargs": t.lengths[0]}
    return {}


_MISSING = object()


def _api_default(module: str, name: str, param: str):
    """The default of ``param`` of ``module.name`` (a function, or a dataclass field).

    Read from the source with :mod:`ast` when it is a literal, following the module's own
    ``from .x import name`` re-exports, so that ``--help`` loads no solver; anything else
    (a computed default, a name not found) is read from the imported object's signature.
    """
    value = _literal_default(module, name, param, depth=0)
    if value is not _MISSING:
        return value
    fn = getattr(importlib.import_module(module), name)
    return inspect.signature(fn).parameters[param].default


def _literal_default(module: str, name: str, param: str, *, depth: int):
    if depth > 4 or not module.startswith(__package__ + "."):
        return _MISSING
    parts = module.split(".")[1:]
    root = pathlib.Path(__file__).parent
    for path in (root.joinpath(*parts).with_suffix(".py"), root.joinpath(*parts, "__init__.py")):
        if path.is_file():
            break
    else:
        return _MISSING
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.FunctionDef) and node.name == name:
            return _arg_default(node.args, param)
        if isinstance(node, ast.ClassDef) and node.name == name:
            return _field_default(node, param)
        if (
            isinstance(node, ast.ImportFrom)
            and node.level
            and any((a.asname or a.name) == name and a.name == name for a in node.names)
        ):
            base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
            return _literal_default(target, name, param, depth=depth + 1)
    return _MISSING


def _arg_default(args: ast.arguments, param: str):
    pos = args.posonlyargs + args.args
    pairs = list(zip(pos[len(pos) - len(args.defaults) :], args.defaults, strict=True))
    kw = zip(args.kwonlyargs, args.kw_defaults, strict=True)
    pairs += [(a, d) for a, d in kw if d is not None]
    for arg, default in pairs:
        if arg.arg == param:
            return _literal(default)
    return _MISSING


def _field_default(cls: ast.ClassDef, param: str):
    for node in cls.body:
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and node.target.id == param
            and node.value is not None
        ):
            return _literal(node.value)
    return _MISSING


def _literal(node: ast.expr):
    try:
        return ast.literal_eval(node)
    except ValueError:
        return _MISSING


def _default_text(key: str) -> str:
    """`` [value]`` of the default a key takes when not given, or ``""`` when it has none."""
    from .config.schema import DEFAULTS

    if key in DEFAULTS:
        value = DEFAULTS[key]
    elif key in _API_DEFAULTS:
        value = _api_default(*_API_DEFAULTS[key])
    else:
        return ""
    if value is None or value is inspect.Parameter.empty:
        return ""
    return f" [{value:g}]" if isinstance(value, float) else f" [{value}]"


def _groups(
    names: Sequence[str] | None = None, *, defaults: bool = True
) -> dict[str, list[tuple[str, str, dict]]]:
    """group → ``(flag, key, argparse keywords)``, help text with its default and key.

    ``names``: only these groups (default all). A command's parser builds its own groups
    only, so that the defaults it shows import the API modules it runs and no others
    (``design`` does not import :mod:`platoon_design.sumo` for the ``[sumo]`` defaults).
    ``defaults=False``: the help text without the defaults, for a parser that will not
    print its help (reading them parses API sources: a fifth of ``design --n 6``).
    """
    out: dict[str, list[tuple[str, str, dict]]] = {}
    for group, flags in _HELP.items():
        if names is not None and group not in names:
            continue
        rows = []
        for flag, key, help_text, extra in flags:
            kw = {**_schema_kwargs(key), **extra}
            shown = _default_text(key) if defaults else ""
            kw["help"] = f"{help_text}{shown} ({key})"
            if "choices" not in kw and kw.get("action") is None:
                kw.setdefault("metavar", flag.lstrip("-").upper().replace("-", "_"))
            rows.append((flag, key, kw))
        out[group] = rows
    return out


def _add_groups(p: argparse.ArgumentParser, groups: Sequence[str], table: dict) -> None:
    seen: dict[str, argparse._ArgumentGroup] = {}
    for name in groups:
        title = _TITLES[name]
        g = seen.get(title) or p.add_argument_group(title)
        seen[title] = g
        for flag, key, kw in table[name]:
            g.add_argument(flag, dest=f"cfg:{key}", default=None, **kw)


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


def _top_parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Certified design of secure event-triggered platoon controllers: gains, "
        "triggering rules, simulations, topology search and mitigation, parameter sweeps.",
        epilog="Run 'platoon-design COMMAND --help' for the flags of a command. Configuration "
        "files: see the module docstring of platoon_design.config.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    return parser, sub


def top_parser() -> argparse.ArgumentParser:
    """The parser of ``platoon-design`` listing the commands only (no toolbox import)."""
    parser, sub = _top_parser()
    for name, spec in COMMANDS.items():
        sub.add_parser(name, help=spec["help"], add_help=False)
    sub.add_parser("sweep", help=SWEEP_HELP, add_help=False)
    sub.add_parser("reproduce", help=REPRODUCE_HELP, add_help=False)
    return parser


def build_parser(
    command: str | None, *, add_reproduce, help_defaults: bool = True
) -> argparse.ArgumentParser:
    """The parser of ``platoon-design``: every subcommand (``command=None``) or ``command``'s.

    ``add_reproduce(subparsers)`` adds the ``reproduce`` subcommand (defined in the CLI).
    ``help_defaults=False``: the flags' help leaves out their defaults (a parser that parses
    and does not print its help; the parsed values are the same).
    """
    parser, sub = _top_parser()
    d = help_defaults
    if command is None:
        table = _groups(defaults=d)
    elif command == "sweep":
        table = _groups(("sweep",), defaults=d)
    else:
        table = _groups(COMMANDS[command]["groups"] if command in COMMANDS else (), defaults=d)
    fmt = argparse.RawDescriptionHelpFormatter
    for name, spec in COMMANDS.items():
        if command not in (None, name):
            sub.add_parser(name, help=spec["help"], add_help=False)
            continue
        p = sub.add_parser(
            name,
            help=spec["help"],
            description=spec["help"],
            formatter_class=fmt,
            epilog=f"config sections read: {spec['sections']}\nexample: {spec['example']}",
        )
        _add_common(p, output_help="write the results as JSON to FILE")
        _add_groups(p, spec["groups"], table)
    if command in (None, "sweep"):
        _add_sweep(sub, table)
    else:
        sub.add_parser("sweep", help=SWEEP_HELP, add_help=False)
    if command in (None, "reproduce"):
        add_reproduce(sub)
    else:
        sub.add_parser("reproduce", help=REPRODUCE_HELP, add_help=False)
    return parser


def _add_sweep(sub, table) -> None:
    p = sub.add_parser(
        "sweep",
        help=SWEEP_HELP,
        description=textwrap.dedent("""\
            Run a grid or a random sample over any config keys, one task per point (and
            repeat), each with a deterministic seed. Rows are appended to a JSON-lines file as
            tasks finish (pandas.read_json(path, lines=True)); re-running the same command
            resumes a killed run without recomputing or duplicating anything."""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
    for flag, key, kw in table["sweep"]:
        g.add_argument(flag, dest=f"cfg:{key}", default=None, **kw)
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
        metavar="W",
        help="local worker processes [sweep.workers, else the number of CPUs]; "
        "1 runs in this process",
    )
    g.add_argument("--chunksize", type=int, metavar="C", help="tasks per submitted chunk [auto]")
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster at ADDRESS (e.g. tcp://host:8786)",
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument(
        "--restart",
        action="store_true",
        help="delete the output (and its .meta.json) and start over; only a sweep output of "
        "this toolbox is deleted",
    )
    g.add_argument(
        "--allow-output-outside",
        action="store_true",
        help="accept a sweep.output that leaves the configuration file's folder",
    )


def reject_unknown(parser: argparse.ArgumentParser, command: str, extra: list[str]) -> None:
    """Exit 2 with "unrecognized arguments", suggesting the closest flag of ``command``."""
    import difflib

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    p = sub.choices.get(command, parser)
    flags = [o for a in p._actions for o in a.option_strings if o.startswith("--")]
    hints = []
    for item in extra:
        name = item.split("=", 1)[0]
        if name.startswith("--") and len(name) <= 80:
            close = difflib.get_close_matches(name, flags, n=1, cutoff=0.6)
            if close:
                hints.append(f"did you mean {close[0]}?")
    shown = " ".join(extra)
    shown = shown if len(shown) <= 200 else shown[:197] + "..."
    p.error(f"unrecognized arguments: {shown}" + (f" ({'; '.join(hints)})" if hints else ""))


def wants_help(argv: Sequence[str]) -> bool:
    """Whether ``argv`` asks for a help text (``-h``, ``--help`` or a prefix of it)."""
    return any(a == "-h" or (len(a) >= 3 and "--help".startswith(a)) for a in argv)


def groups_table() -> dict[str, list[tuple[str, str, dict]]]:
    """The generated flag table (group → ``(flag, key, argparse keywords)``)."""
    return _groups()
