"""Sections → the toolbox's objects: the builder methods of :class:`~platoon_design.config.Config`.

The methods read the validated sections with ``self.section``/``self.get`` (defined on
``Config``) and build the API objects; constructor errors become
:class:`~platoon_design.errors.ConfigError` naming the section.
"""

from __future__ import annotations

import functools
import hashlib
import json
import pathlib
import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError
from .parsing import _read_bounded
from .schema import DEFAULTS, KIND_KEYS, MODEL_KIND_KEYS, RULE_KEYS, SEQUENCE_KEYS, _building

if TYPE_CHECKING:
    from ..attacks import AttackBudget, GainAttack
    from ..gains.synthesis import GainDesign
    from ..model import PlatoonModel
    from ..topology import Topology


class _Builders:
    """Mixin of :class:`~platoon_design.config.Config`: one method per object built."""

    # ---------------------------------------------------------------- builders
    def model(self) -> PlatoonModel:
        """:class:`~platoon_design.PlatoonModel` of ``[model]``.

        ``kind`` ["euler"]: ``"euler"``, ``"zoh"``, ``"lag"`` (with ``tau``), ``"matrices"``
        (discrete ``A``, ``B`` at ``sampling_time``) or ``"continuous"`` (ZOH of ``A``,
        ``B``). With ``gains.file`` and no ``[model]`` section, the design's model; a
        ``[model]`` that builds another model is refused, naming both.
        """
        gd = self._file_design()
        if gd is not None and not self.has("model"):
            return gd.model
        m = _build_model(self.section("model"), self.source)
        if gd is not None and m != gd.model:
            raise ConfigError(
                f"{self.source}: gains.file holds a design for the model {gd.model!r}, the "
                f"configuration's [model] is {m!r}; drop [model] to use the design's, or "
                "design the gain for this model ([design])",
                key="model",
                source=self.source,
            )
        return m

    def topology(self) -> Topology:
        """:class:`~platoon_design.Topology` of ``[topology]`` (default: BD with N = 6).

        With ``gains.file``, a ``[topology]`` that gives no more than ``n`` means the design's
        topology (``n`` must be its size). A topology given explicitly (a ``kind``, edges,
        a Laplacian) that differs from the design's is run as asked — running a gain on a
        new topology is what mitigation does — with a warning naming both, since the
        design's certificates are for its own topology.
        """
        gd = self._file_design()
        spec = self.section("topology")
        if gd is not None and set(spec) <= {"n"}:
            if spec.get("n", gd.topology.n) != gd.topology.n:
                self._design_size_mismatch(gd, spec["n"])
            return gd.topology
        topo = _topology(spec, "topology", self.source)
        if gd is not None and topo != gd.topology:
            if topo.n != gd.topology.n:
                self._design_size_mismatch(gd, topo.n)
            warnings.warn(
                f"{self.source}: gains.file holds a design for the topology "
                f"{_topology_name(gd.topology)}; it runs on the configuration's [topology] "
                f"{_topology_name(topo)}, for which its certificates do not speak (drop "
                "[topology] to use the design's)",
                UserWarning,
                stacklevel=1,  # one location: shown once however often it is built
            )
        return topo

    def _file_design(self) -> GainDesign | None:
        """The design of ``gains.file`` (read and re-checked once per file version), or None."""
        file = self.get("gains.file")
        if file is None:
            return None
        return _read_gain_design(self._path(file), self.source)

    def switches(self) -> tuple:
        """``simulation.switch`` as ``TopologySwitch`` objects."""
        from ..simulation import TopologySwitch

        out = []
        for k, spec in enumerate(self.get("simulation.switch", [])):
            where = f"simulation.switch[{k}]"
            spec = dict(spec)
            if "at_step" not in spec:
                raise ConfigError(
                    f"{self.source}: {where} needs at_step", key=where, source=self.source
                )
            at = spec.pop("at_step")
            topo = _topology(spec, where, self.source)
            with _building(where, self.source):
                out.append(TopologySwitch(at, topo))
        return tuple(out)

    def design_options(self) -> dict:
        """Keyword arguments of :func:`~platoon_design.design_gains` from ``[design]``."""
        opts = self.section("design")
        if isinstance(opts.get("W"), list):
            opts["W"] = np.asarray(opts["W"], dtype=float)
        return opts

    def gain_design(self) -> GainDesign:
        """The certified gain: ``gains.file`` if given, else :func:`design_gains` on ``[design]``.

        Designs are cached per process on the canonical ``[model]``, ``[topology]`` and
        ``[design]`` sections (the solve is deterministic), so a sweep that varies only, say,
        ``trigger.sigma`` designs once per worker.

        Raises
        ------
        ConfigError
            ``gains.K`` is given (a bare gain has no certificate), or both ``[gains]`` and
            ``[design]`` are given, or ``gains.file`` cannot be read.
        InfeasibleDesignError, SolverError
            From :func:`design_gains`.
        """
        gains = self.section("gains")
        if gains and self.has("design"):
            raise ConfigError(
                f"{self.source}: give [gains] or [design], not both",
                key="gains",
                source=self.source,
            )
        if "K" in gains and "file" in gains:
            raise ConfigError(
                f"{self.source}: give gains.file or gains.K, not both",
                key="gains.K",
                source=self.source,
            )
        if "K" in gains:
            raise ConfigError(
                f"{self.source}: gains.K is a bare gain without a Lyapunov certificate; this "
                "needs a designed gain ([design] or gains.file)",
                key="gains.K",
                source=self.source,
            )
        if "file" in gains:
            gd = self._file_design()
            self.topology()  # the design's, or refused when [topology] builds another
            self.model()
            return gd
        self.topology()  # validate the topology section with its own messages first
        self.model()
        with _building("design", self.source, api=True):
            return _design_cached(type(self), self.canonical("model", "topology", "design"))

    def _design_size_mismatch(self, gd: GainDesign, n: int) -> None:
        """Refuse a ``[topology]`` of another platoon size than the file's design."""
        given = "" if "n" in self.section("topology") else ", the default"
        raise ConfigError(
            f"{self.source}: gains.file holds a design for N = {gd.topology.n} followers "
            f"({_topology_name(gd.topology)}), the configuration's topology has N = {n} "
            f"(topology.n{given}); drop [topology] to use the design's, or design the gain "
            "for this topology ([design])",
            key="gains.file",
            source=self.source,
        )

    def gains(self):
        """What the simulator needs: the :class:`GainDesign` or, with ``gains.K``, the bare gain."""
        K = self.get("gains.K")
        if K is not None and "file" not in self.section("gains") and not self.has("design"):
            return np.asarray([K], dtype=float)
        return self.gain_design()

    def trigger_rule(self):
        """The simulator's broadcast rule from ``[trigger]`` (``PeriodicTrigger`` when absent).

        With ``trigger.design = true`` use :meth:`triggering_options` and
        ``design_triggering`` instead; this method then raises.
        """
        from ..simulation import DynamicTrigger, PeriodicTrigger, StaticTrigger

        t = self.section("trigger")
        if not self.has("trigger"):
            return PeriodicTrigger()
        if t.get("design"):
            raise ConfigError(
                f"{self.source}: trigger.design = true: the rule comes from design_triggering",
                key="trigger.design",
                source=self.source,
            )
        scheme = t.get("scheme", DEFAULTS["trigger.scheme"])
        names = RULE_KEYS[scheme]
        self._only(
            "trigger",
            t,
            (*names, "scheme", "design"),
            f"a given {scheme} rule (trigger.design = false)",
        )
        missing = [k for k in names if k not in t]
        if missing:
            raise ConfigError(
                f"{self.source}: trigger scheme {scheme!r} needs "
                + ", ".join(f"trigger.{k}" for k in missing),
                key=f"trigger.{missing[0]}",
                source=self.source,
            )
        with _building("trigger", self.source):
            if scheme == "static":
                return StaticTrigger(t["sigma"])
            if scheme == "dynamic":
                return DynamicTrigger(*(t[k] for k in names))
            return PeriodicTrigger()

    def triggering_options(self) -> dict:
        """Keyword arguments of ``design_triggering`` from ``[trigger]``, ``[attack]``, ``[budget]``.

        Every ``[trigger]`` key but ``design`` is passed on (``design_triggering`` checks
        which ones apply to the chosen scheme and certificate); the attack is ``[attack]``'s
        gain attack; with ``objective = "max_sigma"`` the required budget is ``[budget]``
        with ``budget.delta_star``.
        """
        t = self.section("trigger")
        t.pop("design", None)
        t.setdefault("scheme", DEFAULTS["trigger.scheme"])
        if t["scheme"] == "periodic":
            raise ConfigError(
                f"{self.source}: trigger.scheme 'periodic' has nothing to design; "
                "use 'static' or 'dynamic'",
                key="trigger.scheme",
                source=self.source,
            )
        t["attack"] = self.gain_attack()
        if t.get("objective") == "max_sigma":
            t["budget"] = self.budget()
            t["delta_star"] = self.delta_star()
        return t

    def gain_attack(self) -> GainAttack:
        """:class:`~platoon_design.GainAttack` of ``[attack]`` (``k_v = 3.25`` by default)."""
        from ..attacks import GainAttack

        a = self.section("attack")
        with _building("attack", self.source):
            return GainAttack(
                attacked_kv=a.get("attacked_kv"),
                gain_offset=a.get("gain_offset"),
                targets=None if a.get("targets") is None else tuple(a["targets"]),
            )

    def budget(self) -> AttackBudget | None:
        """:class:`~platoon_design.AttackBudget` of ``[budget]`` (``None`` when absent)."""
        from ..attacks import AttackBudget

        if not self.has("budget"):
            return None
        b = self.section("budget")
        b.pop("delta_star", None)
        values = {}
        if b.pop("preset", None) == "paper_example1":
            values = AttackBudget.paper_example1().to_dict()
        values.update(b)
        missing = [k for k in ("zeta0", "tau0", "F0", "f0") if k not in values]
        if missing:
            raise ConfigError(
                f"{self.source}: [budget] needs "
                + ", ".join(f"budget.{k}" for k in missing)
                + " (or preset = 'paper_example1')",
                key=f"budget.{missing[0]}",
                source=self.source,
            )
        with _building("budget", self.source):
            return AttackBudget(**values)

    def attack(self, steps: int | None = None):
        """The simulator's ``attack`` argument: ``None``, or ``(sequence or budget, GainAttack)``.

        ``sequence = "random"`` returns the budget: the simulator draws the sequence with its
        ``rng`` (so it follows the run's seed).
        """
        from ..attacks import AttackSequence

        if not self.has("attack"):
            return None
        a = self.section("attack")
        steps = self.get("simulation.steps", 500) if steps is None else steps
        T = self.model().sampling_time
        kind = a.get("sequence", DEFAULTS["attack.sequence"])
        used = SEQUENCE_KEYS[kind]
        self._only(
            "attack",
            a,
            (*used, "sequence", "attacked_kv", "gain_offset", "targets"),
            f"sequence = {kind!r}",
        )
        gain = self.gain_attack()
        with _building("attack", self.source):
            if kind == "none":
                return None
            if kind == "reference":
                return AttackSequence.reference(steps, sampling_time=T), gain
            if kind == "random":
                budget = self.budget()
                if budget is None:
                    raise ConfigError(
                        f"{self.source}: attack.sequence = 'random' needs a [budget] section",
                        key="attack.sequence",
                        source=self.source,
                    )
                return budget, gain
            if kind == "periodic":
                for k in ("period", "length"):
                    if k not in a:
                        raise ConfigError(
                            f"{self.source}: attack.sequence = 'periodic' needs attack.{k}",
                            key=f"attack.{k}",
                            source=self.source,
                        )
                seq = AttackSequence.periodic(
                    a["period"],
                    a["length"],
                    steps,
                    offset=a.get("offset", 0),
                    count=a.get("count"),
                    sampling_time=T,
                )
                return seq, gain
            if kind == "intervals":
                ivs = tuple(tuple(iv) for iv in a.get("intervals", []))
                return AttackSequence(ivs, steps, T), gain
            start = a.get("start_step", 0)
            return AttackSequence(((start, steps),) if start < steps else (), steps, T), gain

    def delta_star(self) -> float:
        """``budget.delta_star`` (s), default 0."""
        return float(self.get("budget.delta_star", DEFAULTS["budget.delta_star"]))

    def initial_state(self, n: int, rng) -> np.ndarray:
        """``simulation.initial_state`` for ``n`` followers (random draws use ``rng``)."""
        from ..simulation import paper_initial_state, random_initial_state

        x = self.get("simulation.initial_state", DEFAULTS["simulation.initial_state"])
        if x == "auto":
            x = "paper" if n == 6 else "random"
        if x == "paper":  # the paper's six rows; for N != 6 its pattern repeated, as the API
            return paper_initial_state(n)
        if x == "random":
            spacing = self.get("simulation.spacing", 20.0)
            return random_initial_state(n, rng, spacing=spacing)
        return np.asarray(x, dtype=float)

    def simulation_options(self) -> dict:
        """``steps``, ``spacing``, ``hold``, ``control`` and ``switch`` for the simulator."""
        s = self.section("simulation")
        opts = {k: s[k] for k in ("steps", "spacing", "hold", "control") if k in s}
        sw = self.switches()
        if sw:
            opts["switch"] = sw
        return opts

    def limits(self):
        """``BandwidthLimits`` of ``[limits]``."""
        from ..mitigation import BandwidthLimits

        lim = self.section("limits")
        if "comm_range" not in lim:
            raise ConfigError(
                f"{self.source}: [limits] needs limits.comm_range",
                key="limits.comm_range",
                source=self.source,
            )
        with _building("limits", self.source):
            return BandwidthLimits(
                lim.pop("comm_range"),
                **{
                    k: (tuple(tuple(p) for p in v) if k.endswith("_links") else v)
                    for k, v in lim.items()
                },
            )

    def search_options(self) -> dict:
        """Keyword arguments of ``search_topologies`` from ``[search]``."""
        return self.section("search")

    def mitigate_options(self) -> dict:
        """Keyword arguments of ``mitigate`` from ``[mitigate]`` (and ``search.method``,
        ``search.time_limit``, which ``mitigate`` passes to its search)."""
        search = self.section("search")
        extra = [k for k in search if k not in ("method", "time_limit")]
        if extra:
            raise ConfigError(
                f"{self.source}: search.{extra[0]} is not used by mitigate (it takes "
                "search.method and search.time_limit)",
                key=f"search.{extra[0]}",
                source=self.source,
            )
        return {**self.section("mitigate"), **search}

    def codesign_arguments(self) -> tuple:
        """``(model, topology or limits, keyword arguments)`` of ``co_design``.

        ``[codesign]`` gives the options (``budget`` is the required affected fraction; a
        ``[budget]`` section gives an :class:`~platoon_design.AttackBudget` instead); the
        topology is ``[topology]``'s, or with ``[limits]`` the search's (``n`` =
        ``topology.n``); the attack is ``[attack]``'s gain attack (absent, or ``sequence =
        "none"``: decay only) and a given ``attack.sequence`` is the ranking scenario's.
        """
        from ..attacks import AttackSequence

        opts = self.section("codesign")
        if "budget" in opts and self.has("budget"):
            raise ConfigError(
                f"{self.source}: give codesign.budget (a required fraction) or [budget], not both",
                key="codesign.budget",
                source=self.source,
            )
        if self.has("budget"):
            opts["budget"] = self.budget()
        if "kp_range" in opts:
            opts["kp_range"] = tuple(opts["kp_range"])
        if "gain" in opts:
            opts["gain"] = np.asarray(opts["gain"], dtype=float)
        attack = None
        if self.has("attack"):
            steps = opts.get("steps", 500)
            a = self.attack(steps) if "sequence" in self.section("attack") else ()
            if a is None:  # sequence = "none"
                attack = None
            else:
                attack = self.gain_attack()
                if a and not isinstance(a[0], AttackSequence):
                    raise ConfigError(
                        f"{self.source}: codesign ranks on one attack sequence; "
                        "attack.sequence = 'random' is not used",
                        key="attack.sequence",
                        source=self.source,
                    )
                if a:
                    opts["attack_sequence"] = a[0]
        opts["attack"] = attack
        if self.has("limits"):
            topo = self.limits()
            opts["n"] = self.get("topology.n", DEFAULTS["topology.n"])
        else:
            topo = self.topology()
        return self.model(), topo, opts

    def attacked_kv(self, gain_design: GainDesign) -> float:
        """The attacked ``k_v`` of ``[attack]`` for ``gain_design`` (``k_v + gain_offset``)."""
        return float(self.gain_attack().attacked_gain(gain_design.K)[0, 1])

    def _only(self, section: str, table: dict, allowed, why: str) -> None:
        extra = [k for k in table if k not in allowed]
        if extra:
            raise ConfigError(
                f"{self.source}: {section}.{extra[0]} is not used with {why}",
                key=f"{section}.{extra[0]}",
                source=self.source,
            )


# ---------------------------------------------------------------------------- helpers
def _build_model(spec: dict, source: str) -> PlatoonModel:
    """The :class:`PlatoonModel` of a ``[model]`` section (its ``kind`` and the keys it reads)."""
    from ..model import PlatoonModel

    kind = spec.pop("kind", DEFAULTS["model.kind"])
    extra = [k for k in spec if k not in MODEL_KIND_KEYS[kind]]
    if extra:
        raise ConfigError(
            f"{source}: model.{extra[0]} is not used with kind = {kind!r}",
            key=f"model.{extra[0]}",
            source=source,
        )
    if kind in ("matrices", "continuous"):
        missing = [k for k in ("A", "B", "sampling_time") if k not in spec]
        if missing:
            raise ConfigError(
                f"{source}: model.kind = {kind!r} needs model.A, model.B and "
                f"model.sampling_time (missing model.{missing[0]})",
                key=f"model.{missing[0]}",
                source=source,
            )
    with _building("model", source):
        if kind == "zoh":
            return PlatoonModel.zoh_double_integrator(**spec)
        if kind == "lag":
            return PlatoonModel.actuator_lag(**spec)
        if kind == "matrices":
            return PlatoonModel.from_matrices(spec["A"], spec["B"], spec["sampling_time"])
        if kind == "continuous":
            return PlatoonModel.from_continuous(spec["A"], spec["B"], spec["sampling_time"])
        return PlatoonModel(**spec)


def _topology_name(topo: Topology) -> str:
    """``PF(N = 8)``, ``BD(N = 8)``, ... or the links of another topology (for messages)."""
    from ..topology import Topology

    names = {
        "BD": Topology.bidirectional,
        "BDL": Topology.bidirectional_leader,
        "PF": Topology.predecessor_following,
        "PLF": Topology.predecessor_leader_following,
        "TPF": Topology.two_predecessor_following,
        "TPLF": Topology.two_predecessor_leader_following,
    }
    for name, build in names.items():
        if build(topo.n) == topo:
            return f"{name}(N = {topo.n})"
    kind = "directed, arcs" if topo.directed else "links"
    links = " ".join(f"{i}-{j}" for i, j in topo.links[:12])
    more = " ..." if len(topo.links) > 12 else ""
    return f"the topology with N = {topo.n} ({kind} {links}{more})"


def _topology(spec: dict, where: str, source: str) -> Topology:
    """Build (and cache per process: topologies are immutable) the topology of ``spec``."""
    return _topology_cached(json.dumps(spec, sort_keys=True), where, source)


@functools.lru_cache(maxsize=256)
def _topology_cached(key: str, where: str, source: str) -> Topology:
    return _build_topology(json.loads(key), where, source)


def _build_topology(spec: dict, where: str, source: str) -> Topology:
    from ..topology import Topology

    kind = spec.get("kind", DEFAULTS["topology.kind"])
    used = KIND_KEYS[kind]
    extra = [k for k in spec if k not in (*used, "kind")]
    if extra:
        raise ConfigError(
            f"{source}: {where}.{extra[0]} is not used with kind = {kind!r}",
            key=f"{where}.{extra[0]}",
            source=source,
        )
    n = spec.get("n", DEFAULTS["topology.n"])
    with _building(where, source):
        if kind == "bidirectional":
            return Topology.bidirectional(n)
        if kind == "bidirectional_leader":
            return Topology.bidirectional_leader(n)
        if kind in ("pf", "plf"):
            r = spec.get("r", 1)
            if kind == "pf":
                return Topology.predecessor_following(n, r=r)
            return Topology.predecessor_leader_following(n, r=r)
        if kind == "tpf":
            return Topology.two_predecessor_following(n)
        if kind == "tplf":
            return Topology.two_predecessor_leader_following(n)
        directed = spec.get("directed", False)
        if kind == "edges":
            if "edges" not in spec or "n" not in spec:
                raise ConfigError(
                    f"{source}: {where} with kind = 'edges' needs {where}.n and {where}.edges",
                    key=f"{where}.edges",
                    source=source,
                )
            edges = [
                (int(e[0]), int(e[1])) if len(e) == 2 else (int(e[0]), int(e[1]), e[2])
                for e in spec["edges"]
            ]
            bad = [e for e in spec["edges"] if any(float(v) != int(v) for v in e[:2])]
            if bad:
                raise ConfigError(
                    f"{source}: {where}.edges must hold integer vehicle labels, got {bad[0]}",
                    key=f"{where}.edges",
                    source=source,
                )
            return Topology.from_edges(spec["n"], edges, directed=directed)
        if "laplacian" not in spec:
            raise ConfigError(
                f"{source}: {where} with kind = 'laplacian' needs {where}.laplacian",
                key=f"{where}.laplacian",
                source=source,
            )
        topo = Topology.from_laplacian(
            np.asarray(spec["laplacian"], dtype=float), directed=directed
        )
        if "n" in spec and spec["n"] != topo.n:
            raise ConfigError(
                f"{source}: {where}.n = {spec['n']} but the Laplacian has N = {topo.n}",
                key=f"{where}.n",
                source=source,
            )
        return topo


@functools.lru_cache(maxsize=64)
def _design_cached(config_class, key: str) -> GainDesign:
    """The design of the canonical sections ``key``, rebuilt as a ``config_class`` (the
    :class:`~platoon_design.config.Config` of the caller: passed in, so that this module
    does not import the one above it)."""
    from ..gains.synthesis import design_gains

    cfg = config_class.from_dict(json.loads(key))
    return design_gains(cfg.topology(), cfg.model(), **cfg.design_options())


def _read_gain_design(path: pathlib.Path, source: str) -> GainDesign:
    """The :class:`GainDesign` in ``path``; errors name the file, never echo its content.

    The file's bytes are read (bounded) every time; the parse and the numpy re-check of
    ``GainDesign.from_dict`` are cached on the bytes' digest.
    """
    shown = str(path) if len(str(path)) <= 200 else str(path)[:197] + "..."
    raw = _read_bounded(path, f"{source}: gains.file {shown}", key="gains.file")
    digest = hashlib.sha256(raw).hexdigest()
    if digest not in _FILE_DESIGNS:
        if len(_FILE_DESIGNS) >= 8:
            _FILE_DESIGNS.pop(next(iter(_FILE_DESIGNS)))
        _FILE_DESIGNS[digest] = _parse_gain_design(raw, shown, source)
    return _FILE_DESIGNS[digest]


#: Gain designs read from files, by the SHA-256 of the file's bytes (at most 8 kept).
_FILE_DESIGNS: dict[str, GainDesign] = {}


def _parse_gain_design(raw: bytes, shown: str, source: str) -> GainDesign:
    from ..gains.synthesis import GainDesign

    try:
        data = json.loads(raw.decode("utf-8"))
    except RecursionError:
        raise ConfigError(
            f"{source}: gains.file {shown} nests too deeply to be read",
            key="gains.file",
            source=source,
        ) from None
    except (ValueError, UnicodeDecodeError) as exc:
        where = f" (line {exc.lineno}, column {exc.colno})" if hasattr(exc, "lineno") else ""
        raise ConfigError(
            f"{source}: gains.file {shown} is not JSON{where}", key="gains.file", source=source
        ) from None
    if isinstance(data, Mapping) and "result" in data and "command" in data:
        data = data["result"]  # the JSON written by `platoon-design design --output`
    try:
        return GainDesign.from_dict(data)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        missing = f": no field {exc}" if isinstance(exc, KeyError) and len(str(exc)) < 40 else ""
        raise ConfigError(
            f"{source}: gains.file {shown} does not hold a GainDesign "
            f"({type(exc).__name__}{missing})",
            key="gains.file",
            source=source,
        ) from None
