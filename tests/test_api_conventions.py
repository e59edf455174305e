"""API conventions (issue 23, ``docs/api_conventions.md``): the object analysed first, options
keyword-only, ``attack=`` a :class:`GainAttack` (or ``None``); former spellings keep working
with exactly one ``FutureWarning`` naming the new spelling, and give the same result."""

from __future__ import annotations

import importlib
import inspect
import math
import pathlib
import warnings

import numpy as np
import pytest

from platoon_design import (
    BandwidthLimits,
    GainAttack,
    Topology,
    design_gains,
    mitigate,
)
from platoon_design._deprecation import accepts_legacy, warn_deprecated

XI = math.sqrt(0.98)


def _call(fn, *args, **kwargs):
    """``(result, [warnings])`` of one call, every warning recorded."""
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = fn(*args, **kwargs)
    return out, w


def _one_future_warning(w, new: str):
    assert len(w) == 1, [str(x.message) for x in w]
    assert w[0].category is FutureWarning
    assert new in str(w[0].message)
    assert w[0].filename == __file__  # points at the caller's line


# --- the helper ----------------------------------------------------------------------------


def test_helper_rewrites_once_and_keeps_signature():
    def rewrite(args, kwargs):
        if len(args) == 2:
            return (args[0],), {**kwargs, "s": args[1]}, "f(x, s)", "f(x, s=...)"
        return args, kwargs, None, None

    @accepts_legacy(rewrite)
    def f(x, *, s=1.0):
        """doc"""
        return x * s

    old, w_old = _call(f, 2.0, 3.0)
    new, w_new = _call(f, 2.0, s=3.0)
    assert old == new == 6.0
    _one_future_warning(w_old, "f(x, s=...)")
    assert "f(x, s) is deprecated" in str(w_old[0].message)
    assert w_new == []
    assert str(inspect.signature(f)) == "(x, *, s=1.0)" and f.__doc__ == "doc"


def test_warn_deprecated_is_a_future_warning():
    _, w = _call(lambda: warn_deprecated("a()", "b()", stacklevel=2))
    _one_future_warning(w, "use b()")


# --- mitigate: attack=GainAttack(...), limits second --------------------------------------


@pytest.fixture(scope="module")
def small_design():
    return design_gains(Topology.bidirectional(4), xi=XI)


def test_mitigate_old_float_equals_new_attack(small_design):
    new, w_new = _call(
        mitigate, small_design, BandwidthLimits(2), attack=GainAttack(attacked_kv=3.5)
    )
    old, w_old = _call(mitigate, small_design, 3.5, BandwidthLimits(2))
    kw, w_kw = _call(mitigate, small_design, 3.5, limits=BandwidthLimits(2))
    by_kw, w_by_kw = _call(mitigate, small_design, attacked_kv=3.5, limits=BandwidthLimits(2))
    assert w_new == []
    _one_future_warning(w_old, "attack=GainAttack(attacked_kv=attacked_kv)")
    _one_future_warning(w_kw, "attack=GainAttack(attacked_kv=attacked_kv)")
    _one_future_warning(w_by_kw, "attack=GainAttack(attacked_kv=attacked_kv)")
    runs = (old, new, kw, by_kw)
    strip = [{k: v for k, v in r.to_dict().items() if k != "search"} for r in runs]
    assert strip[0] == strip[1] == strip[2] == strip[3]  # the search record holds timings
    assert old.search.best.topology == new.search.best.topology == kw.search.best.topology
    assert new.kv_attacked == 3.5


def test_mitigate_offset_and_default(small_design):
    kv = small_design.kv
    off = mitigate(small_design, BandwidthLimits(2), attack=GainAttack(gain_offset=3.5 - kv))
    assert off.kv_attacked == pytest.approx(3.5, abs=1e-12)
    dflt, w = _call(mitigate, small_design, BandwidthLimits(3))
    assert w == [] and dflt.kv_attacked == GainAttack().attacked_kv == 3.25


def test_mitigate_attack_errors(small_design):
    from platoon_design.errors import NotSupportedError

    with pytest.raises(TypeError, match="attack=None"):
        mitigate(small_design, BandwidthLimits(2), attack=None)
    with pytest.raises(TypeError, match="attack"):
        mitigate(small_design, BandwidthLimits(2), attack=3.5)
    with pytest.raises(NotSupportedError, match=r"attack\.targets"):
        mitigate(small_design, BandwidthLimits(2), attack=GainAttack(targets=(1,)))
    with pytest.raises(TypeError, match="twice"):
        mitigate(small_design, 3.5, BandwidthLimits(2), attack=GainAttack())
    with pytest.raises(ValueError, match="attacked_kv"):
        mitigate(small_design, math.nan, BandwidthLimits(2))
    assert np.isfinite(small_design.kv)


# --- co_design: the topology (or limits) first, model= keyword ----------------------------


def _untimed(x):
    """A JSON record without its wall-clock entries (``*_time``, ``timings``)."""
    if isinstance(x, dict):
        return {k: _untimed(v) for k, v in x.items() if not (k.endswith("_time") or k == "timings")}
    if isinstance(x, list):
        return [_untimed(v) for v in x]
    return x


def _design_fields(d) -> dict:
    """A co-design's record without its wall-clock timings."""
    return _untimed(d.to_dict())


CO_OPTS = dict(objective="max_sigma", gain=[[0.267, 1.369]], steps=20)


@pytest.fixture(scope="module")
def co3():
    """``(co-design, warnings)`` of a fixed gain on BD(3), in the current spelling."""
    from platoon_design import co_design

    return _call(co_design, Topology.bidirectional(3), attack=GainAttack(), **CO_OPTS)


def test_co_design_old_order_equals_new(co3):
    from platoon_design import PlatoonModel, co_design

    top = Topology.bidirectional(3)
    opts = CO_OPTS
    new, w_new = co3
    old, w_old = _call(co_design, None, top, attack=GainAttack(), **opts)
    dflt, w_dflt = _call(co_design, top, **opts)  # attack omitted: the paper's GainAttack()
    assert w_new == w_dflt == []
    _one_future_warning(w_old, "co_design(topology_or_limits, model=model, ...)")
    assert _design_fields(old) == _design_fields(new) == _design_fields(dflt)
    assert new.model == PlatoonModel() and new.attacked_kv == 3.25
    # a model given positionally (the target by keyword) moves to model=
    zoh = PlatoonModel.zoh_double_integrator(0.2)
    old_m, w_old_m = _call(co_design, zoh, topology_or_limits=top, attack=None, **opts)
    _one_future_warning(w_old_m, "model=model")
    assert old_m.model == zoh and old_m.attacked_kv is None
    with pytest.raises(TypeError, match="model twice"):
        co_design(zoh, top, model=zoh, **opts)


# --- simulate / simulate_batch: the design first (as simulate_sumo), or (topology, gains) ---


def test_simulate_takes_the_design_first():
    from platoon_design import design_triggering, simulate, simulate_batch
    from platoon_design.simulation import StaticTrigger

    top = Topology.bidirectional(4)
    gd = design_gains(top, xi=XI)
    trig = StaticTrigger(1e-3)
    a, w_a = _call(simulate, gd, trigger=trig, steps=30)
    b, w_b = _call(simulate, top, gd, trigger=trig, steps=30)
    c = simulate(top, gd.K, trigger=trig, steps=30, model=gd.model)  # a plain gain array
    assert w_a == w_b == []
    assert np.array_equal(a.states, b.states) and np.array_equal(a.states, c.states)
    gd2 = design_gains(top)  # ξ searched: a decay the static rule can certify
    td = design_triggering(gd2, attack=None)
    d = simulate(td, steps=30)  # the triggering design: topology, gain and rule
    e = simulate(top, gd2, trigger=td, steps=30)
    assert np.array_equal(d.states, e.states) and np.array_equal(d.triggers, e.triggers)
    ba = simulate_batch(gd, trigger=trig, scenarios=2, steps=20, rng=1)
    bb = simulate_batch(top, gd, trigger=trig, scenarios=2, steps=20, rng=1)
    assert np.array_equal(ba.final_error, bb.final_error) and np.array_equal(ba.counts, bb.counts)
    with pytest.raises(TypeError, match=r"gains: simulate\(design"):
        simulate(gd, gd, trigger=trig, steps=5)
    with pytest.raises(TypeError, match=r"gains: simulate\(topology, gains"):
        simulate(top, trigger=trig, steps=5)
    with pytest.raises(TypeError, match="trigger: simulate needs"):
        simulate(gd, steps=5)
    with pytest.raises(TypeError, match="design: simulate_batch's first argument"):
        simulate_batch("BD", trigger=trig, scenarios=1, steps=5)
    with pytest.raises(TypeError, match="topology must be Topology"):
        simulate("BD", gd, trigger=trig, steps=5)


def test_simulate_former_topology_keyword_warns_once_and_agrees():
    """``simulate(topology=..., gains=...)`` (the first argument's former keyword) still
    works, with one FutureWarning, and runs the same platoon; ``design=`` gives none."""
    from platoon_design import simulate, simulate_batch
    from platoon_design.simulation import StaticTrigger

    top = Topology.bidirectional(4)
    gd = design_gains(top, xi=XI)
    trig = StaticTrigger(1e-3)
    a, w_a = _call(simulate, topology=top, gains=gd, trigger=trig, steps=30)
    _one_future_warning(w_a, "simulate(topology, gains, ...)")
    b, w_b = _call(simulate, design=top, gains=gd, trigger=trig, steps=30)
    assert w_b == [] and np.array_equal(a.states, b.states)
    c, w_c = _call(
        simulate_batch, topology=top, gains=gd, trigger=trig, scenarios=2, steps=20, rng=1
    )
    _one_future_warning(w_c, "simulate_batch(topology, gains, ...)")
    d = simulate_batch(top, gd, trigger=trig, scenarios=2, steps=20, rng=1)
    assert np.array_equal(c.final_error, d.final_error)


def test_simulate_takes_a_co_design(co3):
    from platoon_design import PlatoonModel, simulate

    top = Topology.bidirectional(3)
    cd = co3[0]
    a = simulate(cd, steps=25)  # its topology, K, model and static rule at its sigma
    from platoon_design.simulation import StaticTrigger

    b = simulate(top, np.asarray(cd.K), trigger=StaticTrigger(cd.sigma), steps=25)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.triggers, b.triggers)
    with pytest.raises(ValueError, match="differs from the model the design"):
        simulate(cd, steps=5, model=PlatoonModel.zoh_double_integrator(0.2))


# --- docs/api_conventions.md: its signature table is generated from inspect.signature ------

PAGE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "api_conventions.md"
START, END = "<!-- signatures: start (generated) -->", "<!-- signatures: end -->"

#: (module, name) of the public entry points the page lists, in pipeline order
ENTRY_POINTS = (
    ("platoon_design", "design_gains"),
    ("platoon_design", "co_design"),
    ("platoon_design", "search_topologies"),
    ("platoon_design", "pareto_topologies"),
    ("platoon_design", "mitigate"),
    ("platoon_design", "design_triggering"),
    ("platoon_design", "secure_consensus"),
    ("platoon_design", "static_trigger_bound"),
    ("platoon_design", "attack_tolerance"),
    ("platoon_design", "simulate"),
    ("platoon_design", "simulate_batch"),
    ("platoon_design.sumo", "simulate_sumo"),
    ("platoon_design", "string_stability"),
    ("platoon_design", "string_growth"),
    ("platoon_design", "design_string_stable"),
    ("platoon_design", "braking_test"),
    ("platoon_design", "certified_gaps"),
    ("platoon_design", "stability_region"),
    ("platoon_design", "spectral_radius"),
    ("platoon_design", "is_stable"),
    ("platoon_design", "certified_decay"),
    ("platoon_design", "rank_topologies"),
)

#: the design entry points whose ``attack=`` is a GainAttack (or None) with the paper's default
GAIN_ATTACK_DESIGNS = ("co_design", "mitigate", "design_triggering")


def _signature(module: str, name: str) -> inspect.Signature:
    return inspect.signature(getattr(importlib.import_module(module), name))


def _attack_cell(sig: inspect.Signature) -> str:
    p = sig.parameters.get("attack")
    if p is None:
        return "—"
    kind = "keyword" if p.kind is p.KEYWORD_ONLY else "positional"
    if p.default is p.empty:
        return f"{kind}, required"
    return f"{kind}, default `{p.default!r}`"


def render_table() -> str:
    """The page's signature table, from ``inspect.signature`` of each entry point."""
    rows = [
        "| function | first argument (the object) | further positional | `attack=` | `model=` |",
        "|---|---|---|---|---|",
    ]
    for module, name in ENTRY_POINTS:
        sig = _signature(module, name)
        pos = [
            p.name
            for p in sig.parameters.values()
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]
        model = sig.parameters.get("model")
        model_cell = (
            "—"
            if model is None
            else ("keyword" if model.kind is model.KEYWORD_ONLY else "positional")
        )
        rest = ", ".join(f"`{p}`" for p in pos[1:]) or "—"
        rows.append(f"| `{name}` | `{pos[0]}` | {rest} | {_attack_cell(sig)} | {model_cell} |")
    return "\n".join(rows)


def write_page() -> None:
    """Regenerate the table of ``docs/api_conventions.md`` (``python tests/test_api_conventions.py``)."""
    text = PAGE.read_text()
    head, rest = text.split(START)
    _, tail = rest.split(END)
    PAGE.write_text(f"{head}{START}\n{render_table()}\n{END}{tail}")


def test_page_table_is_the_signatures():
    text = PAGE.read_text()
    assert text.count(START) == 1 and text.count(END) == 1
    table = text.split(START)[1].split(END)[0].strip()
    assert table == render_table(), "regenerate: python tests/test_api_conventions.py"


def test_page_is_in_the_docs_toctree():
    index = (PAGE.parent / "index.md").read_text()
    assert any(line.strip() == "api_conventions" for line in index.splitlines())


def test_the_convention_holds():
    """The object first; options keyword-only; ``attack=`` keyword-only everywhere; the design
    entry points take a GainAttack with the same documented default (the paper's)."""
    from platoon_design import GainAttack as GA

    for module, name in ENTRY_POINTS:
        sig = _signature(module, name)
        attack = sig.parameters.get("attack")
        assert attack is None or attack.kind is attack.KEYWORD_ONLY, name
    for name in GAIN_ATTACK_DESIGNS:
        sig = _signature("platoon_design", name)
        assert sig.parameters["attack"].default == GA(), name
        doc = getattr(importlib.import_module("platoon_design"), name).__doc__
        assert "attack : GainAttack" in doc and (
            "default ``GainAttack()`` (attacked ``k_v = 3.25``, all followers)" in doc
        ), name
    for name in ("co_design", "design_gains", "design_string_stable"):
        first = next(iter(_signature("platoon_design", name).parameters))
        assert first in ("topology", "topology_or_limits"), name
    for name in ("simulate", "simulate_batch", "string_stability", "braking_test"):
        first = next(iter(_signature("platoon_design", name).parameters))
        assert first == "design", name
    assert next(iter(_signature("platoon_design.sumo", "simulate_sumo").parameters)) == "design"


if __name__ == "__main__":  # regenerate the page's table
    write_page()
