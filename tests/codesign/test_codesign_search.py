"""Issue 22.2–22.3: the gain search is monotone in ``grid``; the hold is a design input.

* ``_certify_pool`` certifies, for every level of the nested lattice, what a coarser grid
  would certify (a fake certification counts the calls and shows the coarse winner kept);
* five small scenarios: a finer ``grid`` never returns a worse design (fewer mean broadcasts
  for ``"min_broadcasts"``, a larger certified ``σ`` for ``"max_sigma"``), recomputed here;
* ``hold``: the ranking simulations run the hold asked for (the stored broadcasts are those
  of ``simulate(..., hold=...)`` at the certified σ), the certificate is the same for both.
"""

from __future__ import annotations

import types
import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.codesign import co_design
from platoon_design.codesign import search as S
from platoon_design.codesign._inputs import _scenarios
from platoon_design.simulation import StaticTrigger, simulate


def test_certify_pool_keeps_what_every_coarser_grid_certifies(monkeypatch):
    """Level-3 points lead the proxy order and take the fine grid's 4 tries; the level-2
    point a grid of 2 would certify first is certified and kept too, each pair once."""
    calls = []

    def fake(top, K, s_star, setup, faults=None):
        calls.append(float(K[0, 0]))
        return ("cert", float(K[0, 0])), None

    monkeypatch.setattr(S, "_certify_one", fake)
    pool = S._Pool()
    for i, lev in enumerate([2, 2, 3, 3, 3, 3]):
        pool.append((1.0, 1.0, 0, np.array([[float(i), 1.0]])))
        pool.levels.append(lev)
    setup = types.SimpleNamespace(candidates=1, what="required decay")
    info: dict = {}
    got = S._certify_pool(pool, [2, 3, 4, 5, 0, 1], [None], setup, info)
    assert [c[0][1] for c in got] == [0.0, 2.0]  # the coarse winner (0) and the fine one (2)
    assert sorted(calls) == [0.0, 2.0] and info["certify_attempts"] == 2
    # one level: the former behaviour (first certified in the proxy order)
    pool.levels[:] = [3] * 6
    calls.clear()
    got = S._certify_pool(pool, [2, 3, 4, 5, 0, 1], [None], setup, {})
    assert [c[0][1] for c in got] == [2.0] and calls == [2.0]


STAR2 = Topology.from_edges(2, [(0, 1), (0, 2)])
PATH3 = Topology.from_edges(3, [(0, 1), (1, 2), (2, 3)])
SCENARIOS = {
    "bd2-max-sigma": (
        Topology.bidirectional(2),
        {"attack": None, "objective": "max_sigma"},
        (2, 3),
    ),
    "bd2-decay": (
        Topology.bidirectional(2),
        {"attack": None, "objective": "max_sigma", "required_decay": 0.01},
        (2, 3),
    ),
    "star2-broadcasts": (STAR2, {"attack": None, "steps": 80}, (3, 5)),
    "path3-broadcasts": (PATH3, {"attack": None, "steps": 80, "kp_range": (0.05, 3.0)}, (2, 5)),
    "star2-attacked": (STAR2, {"attack": GainAttack(), "budget": 0.05, "steps": 80}, (2, 3)),
}


def _score(d) -> float:
    """Smaller is better: mean simulated broadcasts, or −σ for "max_sigma"."""
    if d.objective == "max_sigma":
        return -d.sigma
    return float(np.mean(list(d.broadcasts.values())))


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_a_finer_grid_never_returns_a_worse_design(name):
    top, kw, grids = SCENARIOS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        coarse, fine = (co_design(top, grid=g, candidates=1, topologies=1, **kw) for g in grids)
    assert _score(fine) <= _score(coarse)
    if coarse.objective == "min_broadcasts":  # the score is what simulate says
        x0 = _scenarios(top.n, kw["steps"], None, 0, PlatoonModel())[0]  # co_design's
        run = simulate(
            top, fine.K, trigger=StaticTrigger(fine.sigma), steps=kw["steps"], initial_state=x0
        )
        assert fine.broadcasts["no_attack"] == pytest.approx(run.average_count, rel=1e-12)


def test_the_hold_is_a_design_input():
    K = [[0.4472136, 1.33385255]]
    d = {h: co_design(STAR2, attack=None, gain=K, steps=120, hold=h) for h in ("predictor", "zoh")}
    for h, dh in d.items():
        assert dh.search["hold"] == h
        x0 = _scenarios(2, 120, None, 0, PlatoonModel())[0]
        run = simulate(
            STAR2, dh.K, trigger=StaticTrigger(dh.sigma), steps=120, hold=h, initial_state=x0
        )
        assert dh.broadcasts["no_attack"] == pytest.approx(run.average_count, rel=1e-12)
    # one certificate for both holds: the S-procedure bounds every e in the trigger set
    assert d["zoh"].sigma == d["predictor"].sigma and d["zoh"].alpha == d["predictor"].alpha
    assert d["zoh"].broadcasts["no_attack"] > d["predictor"].broadcasts["no_attack"]
    with pytest.raises(ValueError, match="hold"):
        co_design(STAR2, attack=None, gain=K, hold="first_order")


def _co_design_call(source: str):
    """The co_design(...) call of a source text: positional args and keywords (ast dumps)."""
    import ast

    calls = [
        n
        for n in ast.walk(ast.parse(source))
        if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "co_design"
    ]
    assert len(calls) == 1
    c = calls[0]
    kws = {k.arg: ast.dump(k.value) for k in c.keywords if k.arg != "budget"}
    return [ast.dump(a) for a in c.args], kws, {k.arg for k in c.keywords}


def test_the_example_and_the_tutorial_make_the_same_design():
    """Same arguments (the budget is the reference attack's dwell class in both), so the
    tutorial prints the design the example prints (issue 22.2)."""
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parents[2]
    example = (root / "examples" / "secure_frugal_design.py").read_text()
    md = (root / "docs" / "tutorials" / "06_codesign.md").read_text()
    cells = "\n".join(re.findall(r"```\{code-cell\} ipython3\n(.*?)```", md, flags=re.S))
    tutorial = "\n".join(
        cell for cell in cells.split("\n\n") if "co_design(" in cell and "import" not in cell
    )
    assert _co_design_call(example) == _co_design_call(tutorial)
    for text in (example, md):
        assert "DwellTime.from_sequence(AttackSequence.reference())" in text
