"""Issue 20.6: the support matrix is what the code does, and README/docs show the code's.

* ``README.md`` and ``docs/support.md`` hold exactly :func:`support_markdown` between the
  markers (a tampered copy is told apart);
* every cell the matrix refuses is refused by the entry point itself, with a
  ``NotSupportedError`` whose message carries the matrix's reason;
* every cell the matrix calls supported runs on a three-follower platoon;
* the guards read the data (dropping a rule lifts the refusal).

The truth is measured by calling the functions, never read from comments.
"""

from __future__ import annotations

import json
import pathlib
import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, _support, design_gains
from platoon_design.attacks import AttackSequence
from platoon_design.codesign import co_design
from platoon_design.errors import NotSupportedError
from platoon_design.mitigation import BandwidthLimits, mitigate
from platoon_design.simulation import StaticTrigger, simulate_batch
from platoon_design.tolerance import attack_tolerance
from platoon_design.triggering import design_triggering

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "docs" / "support.md"]

N = 3
TOPOLOGIES = {
    "undirected": lambda: Topology.bidirectional(N),
    "acyclic directed": lambda: Topology.predecessor_following(N),
    "directed with cycles": lambda: Topology.from_edges(
        N, [(0, 1), (1, 2), (2, 3), (3, 2)], directed=True
    ),
}
MODELS = {
    "euler": lambda: PlatoonModel(0.2),
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
    "general": lambda: PlatoonModel.from_continuous([[0, 1], [0, -0.1]], [[0], [1]], 0.2),
}
ATTACKS = {"none": None, "full": GainAttack(), "partial": GainAttack(targets=(1,))}

#: Cells whose entry point does not guard with the matrix (each would be a strict xfail):
#: none — co_design calls require_supported("co_design", ...) at its entry.
UNGUARDED: set[tuple[str, str, str, str]] = set()


@pytest.fixture(scope="module")
def designs():
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for t, top in TOPOLOGIES.items():
            for m, model in MODELS.items():
                out[t, m] = design_gains(top(), model())
    return out


def _call(function, gd, attack):
    """The entry point on a tiny case (one call per cell)."""
    topo, model = gd.topology, gd.model
    if function == "design_triggering":
        return _sigma0(gd, attack)
    if function == "attack_tolerance":
        return attack_tolerance(gd, attack=(AttackSequence.reference(), attack), one_step=False)
    if function == "co_design":
        return co_design(
            topo, model=model, attack=attack, objective="max_sigma", gain=gd.K, steps=40
        )
    if function == "mitigate":  # an attacked k_v that a link more can absorb (Lemma 1)
        kv = float(gd.K[0, 1]) + 0.5
        return mitigate(gd, BandwidthLimits(3), attack=GainAttack(attacked_kv=kv))
    if function == "simulate_batch":
        seq = AttackSequence.reference(40, sampling_time=model.sampling_time)
        return simulate_batch(
            topo,
            gd,
            trigger=StaticTrigger(1e-3),
            attack=None if attack is None else ([seq, seq], attack),
            scenarios=2,
            steps=40,
            rng=np.random.default_rng(0),
            model=model,
        )
    raise AssertionError(function)


#: design_triggering(gd, attack=attack, sigma=0.0) of each cell, shared with co_design's cells.
_SIGMA0: dict = {}


def _sigma0(gd, attack, solver="CLARABEL"):
    key = (json.dumps(gd.topology.to_dict()), repr(gd.model), repr(attack), solver)
    if key not in _SIGMA0:
        _SIGMA0[key] = design_triggering(gd, attack=attack, sigma=0.0, solver=solver)
    return _SIGMA0[key]


def _sigma0_certificates(monkeypatch):
    """co_design's directed / partial-attack route with each candidate certified at σ = 0
    (design_triggering's own cell call, shared) instead of its largest-σ bisection, which
    costs 5-80 s a cell under load; the route, the result and its dense numpy re-check run
    as they are (tests/codesign/test_codesign_directed.py runs the σ search itself)."""
    from platoon_design.codesign import directed

    def certify(gd, attack, solver):
        return _sigma0(gd, attack, solver)

    monkeypatch.setattr(directed, "_certify", certify)


def _cells(status):
    return [
        pytest.param(
            c,
            id=f"{c.function}-{c.topology}-{c.model}-{c.attack}".replace(" ", "_"),
            marks=[pytest.mark.xfail(strict=True, reason="co_design: no matrix guard yet")]
            if (c.function, c.topology, c.model, c.attack) in UNGUARDED
            else [],
        )
        for c in _support.support_matrix()
        if c.status == status
    ]


# ---------------------------------------------------------------------------- pages
@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_pages_show_the_codes_matrix(page):
    assert _support.update_markdown(page, check=True), (
        f"{page.name} disagrees with platoon_design._support: run "
        "`python -m platoon_design._support`"
    )


def test_a_tampered_page_is_told_apart(tmp_path):
    page = tmp_path / "README.md"
    text = PAGES[0].read_text()
    row = "| `design_triggering` | undirected | none, full, partial |"
    assert row in text
    page.write_text(text.replace(row, "| `design_triggering` | undirected | none, full |"))
    assert not _support.update_markdown(page, check=True)
    assert _support.update_markdown(page) is False and _support.update_markdown(page, check=True)
    assert page.read_text() == text
    (tmp_path / "none.md").write_text("no markers")
    with pytest.raises(ValueError, match=r"none\.md has no"):
        _support.update_markdown(tmp_path / "none.md", check=True)


def test_rendered_rows_are_the_cells():
    """Each Markdown cell lists exactly the supported attack shapes of its cells."""
    text = _support.support_markdown()
    for f in _support.FUNCTIONS:
        for t in _support.TOPOLOGY_CLASSES:
            line = next(x for x in text.splitlines() if x.startswith(f"| `{f}` | {t} |"))
            shown = [c.strip() for c in line.strip("|").split("|")[2:]]
            for m, got in zip(_support.MODEL_CLASSES, shown, strict=True):
                ok = [a for a in _support.ATTACK_SHAPES if _support.cell(f, t, m, a).supported]
                assert got.split(" [")[0] == (", ".join(ok) or "—"), (f, t, m)


# ---------------------------------------------------------------------------- the truth
@pytest.mark.parametrize("c", _cells("not supported"))
def test_every_refusal_is_raised_by_the_entry_point(c, designs):
    gd = designs[c.topology, c.model]
    with pytest.raises(NotSupportedError) as exc:
        _call(c.function, gd, ATTACKS[c.attack])
    assert c.reason in str(exc.value), str(exc.value)


@pytest.mark.parametrize("c", _cells("supported"))
def test_every_supported_cell_runs(c, designs, monkeypatch):
    gd = designs[c.topology, c.model]
    _sigma0_certificates(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # solver accuracy notes are not the point here
        res = _call(c.function, gd, ATTACKS[c.attack])
    assert res is not None


def test_refusals_are_few_and_say_why():
    cells = _support.support_matrix()
    refused = [c for c in cells if c.status == "not supported"]
    assert all(c.reason and c.instead for c in refused)
    assert {c.status for c in cells} == {"supported", "not supported", "n/a"}


# ---------------------------------------------------------------------------- the guard
def test_guard_names_the_cell():
    top = Topology.predecessor_leader_following(8)
    lag = PlatoonModel.actuator_lag(0.2, tau=0.5)
    with pytest.raises(NotSupportedError) as exc:
        _support.require_supported("mitigate", top, lag, attack=GainAttack())
    c = _support.cell("mitigate", "acyclic directed", "lag", "full")
    msg = str(exc.value)
    assert c.reason in msg and c.instead in msg
    assert "(support matrix: mitigate × acyclic directed × lag × full attack)" in msg
    _support.require_supported("co_design", top, lag, attack=GainAttack())  # issue 20.3
    cyc = TOPOLOGIES["directed with cycles"]()
    with pytest.raises(NotSupportedError, match="× directed with cycles × any model"):
        _support.require_supported("mitigate", cyc)
    _support.require_supported("co_design", Topology.bidirectional(3), PlatoonModel())
    with pytest.raises(ValueError, match="what must be one of"):
        _support.require_supported("co_desing")


def test_guard_reads_the_data(monkeypatch, designs):
    gd = designs["undirected", "zoh"]
    with pytest.raises(NotSupportedError):
        _support.require_supported("mitigate", model=gd.model)
    kept = tuple(r for r in _support._RULES if r.function != "mitigate")
    monkeypatch.setattr(_support, "_RULES", kept)
    _support.require_supported("mitigate", model=gd.model)  # no rule: no refusal
    assert _support.cell("mitigate", "undirected", "zoh", "full").supported


def test_classes_of_inputs():
    assert _support.topology_class(Topology.bidirectional(4)) == "undirected"
    relabelled = Topology.from_edges(3, [(0, 2), (2, 3), (3, 1)], directed=True)
    assert _support.topology_class(relabelled) == "acyclic directed"
    assert _support.topology_class(TOPOLOGIES["directed with cycles"]()) == "directed with cycles"
    assert [_support.model_class(MODELS[m]()) for m in MODELS] == list(MODELS)
    assert _support.attack_shape(None) == "none"
    assert _support.attack_shape(GainAttack(targets=(1, 2, 3)), 3) == "full"
    assert _support.attack_shape(GainAttack(targets=(1,)), 3) == "partial"


def test_cells_round_trip_json():
    cells = _support.support_matrix()
    back = [_support.SupportCell.from_dict(json.loads(json.dumps(c.to_dict()))) for c in cells]
    assert back == list(cells)
    assert "SupportCell(function='co_design'" in repr(
        _support.cell("co_design", "undirected", "euler", "none")
    )
    with pytest.raises(ValueError, match="model must be one of"):
        _support.cell("co_design", "undirected", "ideal", "none")
