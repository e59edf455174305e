"""The support matrix: which analysis runs on which topology class, vehicle model and attack.

One table, :data:`_RULES`, says for every cell (function × topology class × model × attack
shape) whether the analysis is supported, refused (with the reason and what to use
instead) or not applicable (the function takes no such input). The entry points' guards
read it (:func:`require_supported`), :func:`support_matrix` lists its cells and
:func:`support_markdown` renders it into ``README.md`` and ``docs/support.md`` between the
markers ``<!-- support-matrix:start -->`` and ``<!-- support-matrix:end -->``
(:func:`update_markdown`). ``tests/test_support_matrix.py`` checks that the rendered files
agree with this table, that every refusal listed is raised by the entry point and that
every supported cell runs on a tiny case: the table is what the code does, measured.

Topology classes: ``"undirected"``; ``"acyclic directed"`` (PF, PLF, TPF, TPLF and any
digraph whose follower graph has no cycle: ``H`` is lower triangular in a topological
order); ``"directed with cycles"``. Models: ``"euler"`` (the paper's double integrator),
``"zoh"``, ``"lag"`` and ``"general"`` (``from_matrices`` / ``from_continuous``). Attack
shapes: ``"none"``, ``"full"`` (every follower's gain), ``"partial"`` (some followers).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

from . import _serial
from .errors import NotSupportedError

__all__ = [
    "ATTACK_SHAPES",
    "FUNCTIONS",
    "MARKERS",
    "MODEL_CLASSES",
    "TOPOLOGY_CLASSES",
    "SizeLimit",
    "SupportCell",
    "attack_shape",
    "cell",
    "model_class",
    "require_supported",
    "require_within_limits",
    "size_limit",
    "support_markdown",
    "support_matrix",
    "topology_class",
    "update_markdown",
]

#: The analyses the matrix covers (their entry points' names).
FUNCTIONS = ("design_triggering", "attack_tolerance", "co_design", "mitigate", "simulate_batch")
TOPOLOGY_CLASSES = ("undirected", "acyclic directed", "directed with cycles")
MODEL_CLASSES = ("euler", "zoh", "lag", "general")
ATTACK_SHAPES = ("none", "full", "partial")
#: The lines between which :func:`update_markdown` writes the rendered matrix.
MARKERS = ("<!-- support-matrix:start -->", "<!-- support-matrix:end -->")

_DIRECTED = ("acyclic directed", "directed with cycles")
_NOT_EULER = ("zoh", "lag", "general")


@dataclass(frozen=True)
class _Rule:
    """Cells of one function refused (or not applicable) for one reason.

    ``topologies``/``models``/``attacks``: the classes the rule covers (``None``: all).
    ``subject`` names what is refused in the message (``"a directed topology"``, ...).
    """

    function: str
    status: str  # "not supported" or "n/a"
    reason: str
    instead: str = ""
    topologies: tuple[str, ...] | None = None
    models: tuple[str, ...] | None = None
    attacks: tuple[str, ...] | None = None
    subject: str = ""


_TRIGGER_INSTEAD = (
    "platoon_design.trigger_bound.static_trigger_bound (a small-gain static threshold for any "
    "topology and model)"
)
_MITIGATE_INSTEAD = "platoon_design.gains.stability.rank_topologies for a given list of candidates"

#: The matrix, as rules: the first rule that covers a cell decides it; a cell no rule covers
#: is supported. Order within a function: not-applicable inputs, then topology, model, attack.
_RULES: tuple[_Rule, ...] = (
    # -- design_triggering: every cell supported (a directed H: the graph-weighted per-vehicle
    # S-procedure, V = δᵀ(Π ⊗ P)δ; issue 20.2)
    # -- attack_tolerance
    _Rule(
        "attack_tolerance",
        "n/a",
        "it brackets the tolerance of a gain attack: the attack is its input",
        attacks=("none",),
        subject="no attack",
    ),
    # a directed H takes the full form (node matrices on the whole nN-state error system);
    # every model runs: n-state blocks, the attack on the velocity gain K[0, 1] (issue 20.2)
    # -- co_design: every cell supported. A directed H or a partial attack takes the route of
    # platoon_design.codesign.directed (candidate gains of design_gains certified by the
    # graph-weighted per-vehicle S-procedure of design_triggering; its size limit: _LIMITS)
    # -- mitigate
    _Rule(
        "mitigate",
        "n/a",
        "it takes the attacked k_v of every follower (Lemma 1's target): a full attack is its "
        "input",
        attacks=("none", "partial"),
        subject="this attack",
    ),
    _Rule(
        "mitigate",
        "not supported",
        "its bounds and topology search are for undirected topologies",
        _MITIGATE_INSTEAD,
        topologies=_DIRECTED,
        subject="a directed topology",
    ),
    _Rule(
        "mitigate",
        "not supported",
        "its bounds are Lemma 1's closed form of the paper's Euler double integrator",
        _MITIGATE_INSTEAD,
        models=_NOT_EULER,
        subject="the vehicle model",
    ),
    # -- simulate_batch: every cell supported (a model other than the Euler one: each
    # scenario through simulate_general, platoon_design.simulation._batch_general)
)


@dataclass(frozen=True)
class SizeLimit(_serial.Record):
    """A size limit of supported cells: beyond ``limit`` the entry point raises
    :class:`~platoon_design.errors.ResourceLimitError` before anything is solved.

    Attributes
    ----------
    function : str
        One of :data:`FUNCTIONS`.
    scope : str
        The inputs it applies to, in words (rendered).
    quantity : {"n·N", "N"}
        What is limited: states per vehicle times followers, or followers.
    limit : int
        The largest admitted value of ``quantity``.
    reason : str
        Why (rendered).
    topologies, attacks : tuple of str or None
        The classes it covers (``None``: every class of that axis).
    exempt : str
        Inputs of the scope that take another route without the limit (rendered; empty:
        none).
    """

    function: str
    scope: str
    quantity: str
    limit: int
    reason: str
    topologies: tuple[str, ...] | None = None
    attacks: tuple[str, ...] | None = None
    exempt: str = ""

    def covers(self, topology: str | None, attack: str | None) -> bool:
        """Whether the limit applies to these classes (``None``: unknown, not covered)."""
        return all(
            classes is None or (value is not None and value in classes)
            for classes, value in ((self.topologies, topology), (self.attacks, attack))
        )

    def size(self, topology, model) -> int:
        """``quantity`` of these inputs."""
        n = int(topology.n)
        return n * int(model.n_states) if self.quantity == "n·N" else n


_DENSE_PV = (
    "the certificate is one dense 2nN×2nN S-procedure block (graph-weighted V = δᵀ(Π ⊗ P)δ, "
    "one multiplier per follower) per rate and bisection step, so each interior-point solve "
    "grows polynomially in n·N"
)
#: The size axis of the matrix (rendered under the table; :func:`require_within_limits`).
_LIMITS: tuple[SizeLimit, ...] = (
    SizeLimit("co_design", "a directed topology", "n·N", 96, _DENSE_PV, topologies=_DIRECTED),
    SizeLimit("co_design", "a partial attack", "n·N", 96, _DENSE_PV, attacks=("partial",)),
    SizeLimit(
        "design_triggering",
        "a directed topology",
        "n·N",
        96,
        _DENSE_PV,
        topologies=_DIRECTED,
        exempt="a string (PF, PLF: H lower bidiagonal in topological order) with one gain and "
        "no partial attack takes the N-independent chain certificate, at any N",
    ),
    SizeLimit(
        "attack_tolerance",
        "a directed topology or a partial attack (method='full')",
        "N",
        12,
        "the full form builds nN×nN node matrices of the whole error system (raise it with "
        "ToleranceOptions(full_max=...))",
        topologies=_DIRECTED,
    ),
    SizeLimit(
        "attack_tolerance",
        "a directed topology or a partial attack (method='full')",
        "N",
        12,
        "the full form builds nN×nN node matrices of the whole error system (raise it with "
        "ToleranceOptions(full_max=...))",
        attacks=("partial",),
    ),
)


def size_limit(function: str, topology: str, attack: str) -> SizeLimit | None:
    """The size limit of a (supported) cell, or ``None``.

    Examples
    --------
    >>> size_limit("co_design", "acyclic directed", "none").limit
    96
    >>> size_limit("co_design", "undirected", "full") is None
    True
    """
    _check("function", function, FUNCTIONS)
    _check("topology", topology, TOPOLOGY_CLASSES)
    _check("attack", attack, ATTACK_SHAPES)
    return next((r for r in _LIMITS if r.function == function and r.covers(topology, attack)), None)


def require_within_limits(what: str, topology, model, *, attack=None) -> None:
    """Raise :class:`~platoon_design.errors.ResourceLimitError` when the inputs exceed the
    size limit of their cell (:data:`_LIMITS`); the message names the limit and the cell.

    Examples
    --------
    >>> from platoon_design import PlatoonModel, Topology
    >>> require_within_limits("co_design", Topology.predecessor_following(32), PlatoonModel())
    >>> require_within_limits("co_design", Topology.predecessor_following(49), PlatoonModel())
    Traceback (most recent call last):
    ...
    platoon_design.errors.ResourceLimitError: co_design: N = 49 followers of a 2-state model, n·N = 98 > 96 for a directed topology: the certificate is one dense 2nN×2nN S-procedure block (graph-weighted V = δᵀ(Π ⊗ P)δ, one multiplier per follower) per rate and bisection step, so each interior-point solve grows polynomially in n·N (support matrix size limit: co_design × acyclic directed × no attack)
    """
    from .errors import ResourceLimitError

    _check("what", what, FUNCTIONS)
    t = topology_class(topology)
    a = attack_shape(attack, getattr(topology, "n", None))
    lim = size_limit(what, t, a)
    if lim is None:
        return
    size = lim.size(topology, model)
    if size > lim.limit:
        raise ResourceLimitError(
            f"{what}: N = {topology.n} followers of a {model.n_states}-state model, "
            f"{lim.quantity} = {size} > {lim.limit} for {lim.scope}: {lim.reason} "
            f"(support matrix size limit: {what} × {t} × {_attack(a)})"
        )


@dataclass(frozen=True)
class SupportCell(_serial.Record):
    """One cell of the support matrix.

    Attributes
    ----------
    function : str
        One of :data:`FUNCTIONS`.
    topology : str
        One of :data:`TOPOLOGY_CLASSES`.
    model : str
        One of :data:`MODEL_CLASSES`.
    attack : str
        One of :data:`ATTACK_SHAPES`.
    status : {"supported", "not supported", "n/a"}
        ``"n/a"``: the function takes no such input.
    reason : str
        Why not (empty when supported).
    instead : str
        What to use instead (may be empty).
    """

    function: str
    topology: str
    model: str
    attack: str
    status: str
    reason: str = ""
    instead: str = ""

    @property
    def supported(self) -> bool:
        """``True`` for a supported cell."""
        return self.status == "supported"


def _check(name: str, value: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a str, got {type(value).__name__}")
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def _covers(rule: _Rule, topology: str | None, model: str | None, attack: str | None) -> bool:
    """``rule`` covers the cell; a class given as ``None`` is unknown: only a rule that
    covers every class of that axis covers it."""
    return all(
        classes is None or (value is not None and value in classes)
        for classes, value in (
            (rule.topologies, topology),
            (rule.models, model),
            (rule.attacks, attack),
        )
    )


def _rule(function: str, topology, model, attack) -> _Rule | None:
    return next(
        (r for r in _RULES if r.function == function and _covers(r, topology, model, attack)),
        None,
    )


def cell(function: str, topology: str, model: str, attack: str) -> SupportCell:
    """The cell of the support matrix for these classes.

    Parameters
    ----------
    function, topology, model, attack : str
        One of :data:`FUNCTIONS`, :data:`TOPOLOGY_CLASSES`, :data:`MODEL_CLASSES`,
        :data:`ATTACK_SHAPES`.

    Returns
    -------
    SupportCell

    Raises
    ------
    ValueError, TypeError
        An unknown name (the message names the argument).

    Examples
    --------
    >>> cell("design_triggering", "undirected", "euler", "full").status
    'supported'
    >>> cell("mitigate", "acyclic directed", "lag", "full").status
    'not supported'
    """
    _check("function", function, FUNCTIONS)
    _check("topology", topology, TOPOLOGY_CLASSES)
    _check("model", model, MODEL_CLASSES)
    _check("attack", attack, ATTACK_SHAPES)
    r = _rule(function, topology, model, attack)
    if r is None:
        return SupportCell(function, topology, model, attack, "supported")
    return SupportCell(function, topology, model, attack, r.status, r.reason, r.instead)


def support_matrix() -> tuple[SupportCell, ...]:
    """Every cell, function by function (topology, then model, then attack varies fastest).

    Examples
    --------
    >>> cells = support_matrix()
    >>> len(cells) == len(FUNCTIONS) * len(TOPOLOGY_CLASSES) * len(MODEL_CLASSES) * 3
    True
    """
    return tuple(
        cell(f, t, m, a)
        for f in FUNCTIONS
        for t in TOPOLOGY_CLASSES
        for m in MODEL_CLASSES
        for a in ATTACK_SHAPES
    )


# ---------------------------------------------------------------------------- classes of inputs
def topology_class(topology) -> str:
    """``"undirected"``, ``"acyclic directed"`` or ``"directed with cycles"``."""
    if not getattr(topology, "directed", False):
        return "undirected"
    return "acyclic directed" if topology.topological_order is not None else "directed with cycles"


def model_class(model) -> str:
    """``"euler"``, ``"zoh"``, ``"lag"`` or ``"general"`` (a ``PlatoonModel``'s family)."""
    kind = getattr(model, "kind", "euler")
    return kind if kind in ("euler", "zoh", "lag") else "general"


def attack_shape(attack, n: int | None = None) -> str:
    """``"none"``, ``"full"`` or ``"partial"`` of a ``GainAttack`` (or ``None``) on ``n``."""
    if attack is None:
        return "none"
    targets = getattr(attack, "targets", None)
    if targets is None:
        return "full"
    if n is not None and attack.target_mask(n).all():
        return "full"
    return "partial"


_UNSET = object()


def require_supported(what: str, topology=None, model=None, *, attack=_UNSET) -> None:
    """Raise :class:`NotSupportedError` when the support matrix refuses the inputs.

    Parameters
    ----------
    what : str
        The function (one of :data:`FUNCTIONS`).
    topology : Topology, optional
        ``None``: not checked (only rules that hold for every topology class apply).
    model : PlatoonModel, optional
        ``None``: not checked.
    attack : GainAttack or None, optional
        Not given: not checked; ``None`` is no attack.

    Raises
    ------
    NotSupportedError
        The cell is ``"not supported"``; the message names the function, the refused input,
        the reason, what to use instead and the cell of the matrix.

    Examples
    --------
    >>> from platoon_design import GainAttack, PlatoonModel, Topology
    >>> require_supported("co_design", Topology.bidirectional(3), PlatoonModel())
    >>> require_supported("mitigate", Topology.predecessor_leader_following(8),
    ...                   PlatoonModel.actuator_lag(tau=0.5), attack=GainAttack())
    Traceback (most recent call last):
    ...
    platoon_design.errors.NotSupportedError: mitigate is not supported yet for a directed topology, because its bounds and topology search are for undirected topologies; use platoon_design.gains.stability.rank_topologies for a given list of candidates (support matrix: mitigate × acyclic directed × lag × full attack)
    """
    _check("what", what, FUNCTIONS)
    rules = [r for r in _RULES if r.function == what and r.status == "not supported"]
    if not rules:
        return
    t = None if topology is None else topology_class(topology)
    m = None if model is None else model_class(model)
    n = getattr(topology, "n", None)
    a = None if attack is _UNSET else attack_shape(attack, n)
    r = next((r for r in rules if _covers(r, t, m, a)), None)
    if r is None:
        return
    subject = r.subject
    if subject == "the vehicle model":
        subject = f"the vehicle model {model!r}"
    hint = f"; use {r.instead}" if r.instead else ""
    where = " × ".join(
        [what, t or "any topology", m or "any model", "any attack" if a is None else _attack(a)]
    )
    raise NotSupportedError(
        f"{what} is not supported yet for {subject}, because {r.reason}{hint} "
        f"(support matrix: {where})"
    )


def _attack(shape: str) -> str:
    return {"none": "no attack", "full": "full attack", "partial": "partial attack"}[shape]


# ---------------------------------------------------------------------------- rendering
_MODEL_HEAD = {"euler": "Euler", "zoh": "ZOH", "lag": "lag", "general": "general (A, B)"}


def support_markdown() -> str:
    """The support matrix as Markdown: one table (function × topology class rows, model
    columns; a cell lists the attack shapes supported) and the numbered reasons.

    A cell reads ``none, full, partial`` (the attack shapes supported), ``—`` with the
    numbers of the reasons when none is, and ``n/a`` marks shapes the function takes no
    such input for.
    """
    notes: list[tuple[str, str, str]] = []  # (function, reason, instead) in first-use order

    def note(c: SupportCell) -> int:
        key = (c.function, c.reason, c.instead)
        if key not in notes:
            notes.append(key)
        return notes.index(key) + 1

    head = "| function | topology | " + " | ".join(_MODEL_HEAD[m] for m in MODEL_CLASSES) + " |"
    lines = [
        "Each cell lists the attack shapes (none, full: every follower's gain, partial: some "
        "followers') for which the function returns a certificate or result; a number is a "
        "reason below. Generated from `platoon_design._support` "
        "(`python -m platoon_design._support`); do not edit by hand.",
        "",
        head,
        "|" + "---|" * (2 + len(MODEL_CLASSES)),
    ]
    for f in FUNCTIONS:
        for t in TOPOLOGY_CLASSES:
            row = [f"`{f}`", t]
            for m in MODEL_CLASSES:
                cells = [cell(f, t, m, a) for a in ATTACK_SHAPES]
                ok = [c.attack for c in cells if c.supported]
                refs = sorted({note(c) for c in cells if c.status == "not supported"})
                text = ", ".join(ok) if ok else "—"
                if refs:
                    text += " " + " ".join(f"[{k}]" for k in refs)
                row.append(text)
            lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append("Not supported:")
    lines.append("")
    for k, (f, reason, instead) in enumerate(notes, 1):
        use = f" Instead: {instead}." if instead else ""
        lines.append(f"{k}. `{f}`: {reason}.{use}")
    if _LIMITS:
        lines.append("")
        lines.append("Size limits (beyond them `ResourceLimitError`, before anything is solved):")
        lines.append("")
        seen = set()
        for lim in _LIMITS:
            key = (lim.function, lim.scope, lim.quantity, lim.limit, lim.reason, lim.exempt)
            if key in seen:  # one limit over several classes: one line
                continue
            seen.add(key)
            q = {"n·N": "n·N (n states per vehicle, N followers)", "N": "N followers"}
            ex = f" Exempt: {lim.exempt}." if lim.exempt else ""
            lines.append(
                f"- `{lim.function}` for {lim.scope}: {q[lim.quantity]} ≤ {lim.limit}; "
                f"{lim.reason}.{ex}"
            )
    na = sorted({(c.function, c.attack, c.reason) for c in support_matrix() if c.status == "n/a"})
    if na:
        lines.append("")
        lines.append("Not applicable (the function takes no such input):")
        lines.append("")
        for f, a, reason in na:
            lines.append(f"- `{f}` with {_attack(a)}: {reason}.")
    return "\n".join(lines) + "\n"


def _replace_between_markers(text: str, block: str, path: str) -> str:
    start, end = MARKERS
    i, j = text.find(start), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"path: {path} has no {start} ... {end} section")
    return text[: i + len(start)] + "\n" + block + text[j:]


def update_markdown(path, *, check: bool = False) -> bool:
    """Write :func:`support_markdown` between the :data:`MARKERS` of the file at ``path``.

    Parameters
    ----------
    path : str or Path
        A Markdown file holding both markers.
    check : bool, default False
        Only compare: return whether the file is up to date, write nothing.

    Returns
    -------
    bool
        ``True`` when the file already held the current matrix.

    Raises
    ------
    ValueError
        The file has no marked section (the message names the path).
    """
    p = pathlib.Path(path)
    text = p.read_text(encoding="utf-8")
    new = _replace_between_markers(text, support_markdown(), str(p))
    if new == text:
        return True
    if not check:
        p.write_text(new, encoding="utf-8")
    return False


def _main(argv=None) -> int:  # pragma: no cover - a maintenance command
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in args
    root = pathlib.Path(__file__).resolve().parents[1]
    stale = [
        str(f)
        for f in (root / "README.md", root / "docs" / "support.md")
        if not update_markdown(f, check=check)
    ]
    if stale:
        print(("out of date: " if check else "updated: ") + ", ".join(stale))
    return 1 if (check and stale) else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
