"""Issue 20.4: ``[model]`` kinds (euler, zoh, lag, matrices, continuous), topology kinds (pf,
plf, tpf, tplf with ``r``; directed edges and Laplacians), and a ``gains.file`` that brings
its own topology and model (another one is refused by name).

Every expected matrix is written from its closed form or computed by a second method
(``scipy.linalg.expm`` of the augmented continuous system), never read from the builders.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import scipy.linalg

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.config import Config
from platoon_design.errors import ConfigError


def _expm_zoh(Ac, Bc, T):
    n, m = np.shape(Bc)
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = Ac, Bc
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n:]


# ---------------------------------------------------------------------------- [model]
def test_model_kinds_build_the_closed_forms():
    T = 0.1
    euler = Config.from_dict({"model": {"sampling_time": T}}).model()
    np.testing.assert_array_equal(euler.A, [[1, T], [0, 1]])
    np.testing.assert_array_equal(euler.B, [[0], [T]])
    zoh = Config.from_dict({"model": {"kind": "zoh", "sampling_time": T}}).model()
    np.testing.assert_allclose(zoh.B, [[T * T / 2], [T]], rtol=1e-15)
    assert zoh.kind == "zoh"
    lag = Config.from_dict({"model": {"kind": "lag", "sampling_time": T, "tau": 0.5}}).model()
    Ad, Bd = _expm_zoh([[0, 1, 0], [0, 0, 1], [0, 0, -2.0]], [[0], [0], [2.0]], T)
    np.testing.assert_allclose(lag.A, Ad, atol=1e-13)
    np.testing.assert_allclose(lag.B, Bd, atol=1e-13)
    assert (lag.kind, lag.tau) == ("lag", 0.5)


def test_model_matrices_and_continuous():
    A, B = [[1.0, 0.1], [0.0, 0.95]], [[0.0], [0.1]]
    m = Config.from_dict(
        {"model": {"kind": "matrices", "A": A, "B": B, "sampling_time": 0.1}}
    ).model()
    np.testing.assert_array_equal(m.A, A)
    np.testing.assert_array_equal(m.B, B)
    Ac, Bc = [[0.0, 1.0], [0.0, -0.2]], [[0.0], [1.0]]
    c = Config.from_dict(
        {"model": {"kind": "continuous", "A": Ac, "B": Bc, "sampling_time": 0.2}}
    ).model()
    Ad, Bd = _expm_zoh(Ac, Bc, 0.2)
    np.testing.assert_allclose(c.A, Ad, atol=1e-13)
    np.testing.assert_allclose(c.B, Bd, atol=1e-13)


@pytest.mark.parametrize(
    ("model", "key", "match"),
    [
        ({"kind": "zoh", "tau": 0.5}, "model.tau", "model.tau is not used with kind = 'zoh'"),
        ({"kind": "matrices", "A": [[1.0]]}, "model.B", "needs model.A, model.B"),
        ({"kind": "matrices", "A": [[1.0]], "B": [[1.0]]}, "model.sampling_time", "needs"),
        ({"kind": "lag", "tau": 0.0}, "model.tau", r"model.tau must be a real number > 0"),
        ({"kind": "matrices", "A": [[1, 2]], "B": [[1]], "sampling_time": 0.2}, "model", "A"),
    ],
)
def test_model_errors_name_the_key(model, key, match):
    with pytest.raises(ConfigError, match=match) as exc:
        Config.from_dict({"model": model}, source="run.toml").model()
    assert exc.value.key == key and "run.toml" in str(exc.value)


# ---------------------------------------------------------------------------- [topology]
def _arcs(n, r, leader):
    """The arcs of r-predecessor(-leader) following, written out by hand."""
    arcs = {(j - k, j) for j in range(1, n + 1) for k in range(1, r + 1) if j - k >= 0}
    if leader:
        arcs |= {(0, j) for j in range(1, n + 1)}
    return sorted(arcs)


@pytest.mark.parametrize(
    ("spec", "r", "leader"),
    [
        ({"kind": "pf", "n": 5}, 1, False),
        ({"kind": "plf", "n": 5}, 1, True),
        ({"kind": "tpf", "n": 5}, 2, False),
        ({"kind": "tplf", "n": 5}, 2, True),
        ({"kind": "pf", "n": 6, "r": 3}, 3, False),
        ({"kind": "plf", "n": 6, "r": 2}, 2, True),
    ],
)
def test_predecessor_kinds(spec, r, leader):
    t = Config.from_dict({"topology": spec}).topology()
    assert t.directed and t.n == spec["n"]
    assert list(t.links) == _arcs(spec["n"], r, leader)


def test_r_only_with_pf_plf():
    with pytest.raises(ConfigError, match=r"topology\.r is not used with kind = 'tpf'"):
        Config.from_dict({"topology": {"kind": "tpf", "r": 2}}).topology()


def test_directed_edges_and_laplacian():
    arcs = [[0, 1], [1, 2], [2, 3], [3, 2]]  # a cycle 2 <-> 3
    t = Config.from_dict(
        {"topology": {"kind": "edges", "n": 3, "edges": arcs, "directed": True}}
    ).topology()
    assert t.directed and not np.allclose(t.H, t.H.T)
    # the in-degree Laplacian of PF(3): row j has -1 at its predecessor, +1 on the diagonal
    L = np.zeros((4, 4))
    for i, j in ((0, 1), (1, 2), (2, 3)):
        L[j, i], L[j, j] = -1.0, L[j, j] + 1.0
    cfg = Config.from_dict({"topology": {"kind": "laplacian", "laplacian": L.tolist()}})
    with pytest.raises(ConfigError, match="symmetric"):  # undirected by default
        cfg.topology()
    d = cfg.with_values({"topology.directed": True}).topology()
    assert d == Topology.predecessor_following(3)


# ---------------------------------------------------------------------------- gains.file
@pytest.fixture(scope="module")
def pf_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("gd") / "pf4.json"
    gd = design_gains(Topology.predecessor_following(4))
    path.write_text(json.dumps(gd.to_dict()))
    return path, gd


def test_gains_file_brings_its_topology_and_model(pf_file):
    path, gd = pf_file
    cfg = Config.from_dict({"gains": {"file": str(path)}})
    assert cfg.topology() == Topology.predecessor_following(4)
    assert cfg.model() == gd.model and cfg.gain_design().kp == gd.kp


def test_gains_file_with_n_only_is_the_designs_topology(pf_file):
    """The issue's case: ``simulate --gains pf.json --n 4`` ran the PF gain on BD(4)."""
    path, _ = pf_file
    cfg = Config.from_dict({"gains": {"file": str(path)}, "topology": {"n": 4}}, source="r.toml")
    assert cfg.topology() == Topology.predecessor_following(4)
    bad = cfg.with_values({"topology.n": 8})
    with pytest.raises(ConfigError, match=r"N = 4 followers \(PF\(N = 4\)\).*N = 8") as exc:
        bad.topology()
    assert exc.value.key == "gains.file"


def test_gains_file_on_an_explicit_other_topology_warns_by_name(pf_file):
    path, _ = pf_file
    cfg = Config.from_dict(
        {"gains": {"file": str(path)}, "topology": {"kind": "bidirectional", "n": 4}}
    )
    with pytest.warns(UserWarning, match=r"PF\(N = 4\).*\[topology\] BD\(N = 4\)"):
        assert cfg.topology() == Topology.bidirectional(4)
    same = cfg.with_values({"topology.kind": "pf"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert same.topology() == Topology.predecessor_following(4)


def test_gains_file_refuses_another_model_by_name(tmp_path):
    gd = design_gains(Topology.bidirectional(3), PlatoonModel.zoh_double_integrator(0.2))
    (tmp_path / "zoh.json").write_text(json.dumps(gd.to_dict()))
    cfg = Config.from_dict({"gains": {"file": "zoh.json"}}, base_dir=str(tmp_path))
    assert cfg.model() == gd.model and cfg.model().kind == "zoh"
    bad = cfg.with_values({"model.sampling_time": 0.2})  # the Euler model at the same T
    with pytest.raises(
        ConfigError, match=r"kind='zoh'.*\[model\] is PlatoonModel\(sampling"
    ) as exc:
        bad.gain_design()
    assert exc.value.key == "model"
    ok = cfg.with_values({"model.kind": "zoh", "model.sampling_time": 0.2})
    assert ok.gain_design().kp == gd.kp


# ---------------------------------------------------------------------------- [codesign]
def test_codesign_arguments():
    from platoon_design import AttackBudget, GainAttack
    from platoon_design.attacks import AttackSequence
    from platoon_design.mitigation import BandwidthLimits

    cfg = Config.from_dict(
        {
            "model": {"kind": "lag", "tau": 0.5},
            "topology": {"kind": "plf", "n": 8},
            "attack": {"attacked_kv": 3.25},
            "codesign": {"objective": "max_sigma", "kp_range": [0.1, 2.0], "gain": [[1, 2, 3]]},
        }
    )
    model, topo, opts = cfg.codesign_arguments()
    assert model == PlatoonModel.actuator_lag(0.2, tau=0.5)
    assert topo == Topology.predecessor_leader_following(8)
    assert opts["attack"] == GainAttack(attacked_kv=3.25) and opts["kp_range"] == (0.1, 2.0)
    np.testing.assert_array_equal(opts["gain"], [[1.0, 2.0, 3.0]])
    assert "attack_sequence" not in opts  # co_design's default ranking scenario
    # a given sequence is the ranking scenario's; "none" means decay only
    seq = cfg.with_values({"attack.sequence": "persistent", "attack.start_step": 5})
    _, _, opts = seq.codesign_arguments()
    assert opts["attack_sequence"] == AttackSequence(((5, 500),), 500, 0.2)
    _, _, opts = cfg.with_values({"attack.sequence": "none"}).codesign_arguments()
    assert opts["attack"] is None
    # no [attack]: decay only; [limits]: the search's topologies for topology.n followers
    lim = Config.from_dict({"topology": {"n": 5}, "limits": {"comm_range": 2}})
    _, topo, opts = lim.codesign_arguments()
    assert topo == BandwidthLimits(2) and opts == {"attack": None, "n": 5}
    # [budget] is the attack budget the certificate must cover
    b = cfg.with_values({"budget.preset": "paper_example1"})
    assert b.codesign_arguments()[2]["budget"] == AttackBudget.paper_example1()
    # co_design's time limit and progress bar reach it from the configuration
    tl = cfg.with_values({"codesign.time_limit": 30.0, "codesign.progress": True})
    opts = tl.codesign_arguments()[2]
    assert opts["time_limit"] == 30.0 and opts["progress"] is True
    # ... and the hold of the ranking simulations (issue 22.3), validated by name
    assert cfg.with_values({"codesign.hold": "zoh"}).codesign_arguments()[2]["hold"] == "zoh"
    with pytest.raises(ConfigError, match=r"codesign\.hold"):
        cfg.with_values({"codesign.hold": "first_order"}).codesign_arguments()
    with pytest.raises(ConfigError, match=r"codesign\.time_limit"):
        cfg.with_values({"codesign.time_limit": -1.0}).codesign_arguments()
    with pytest.raises(ConfigError, match=r"codesign\.budget.*\[budget\], not both") as exc:
        b.with_values({"codesign.budget": 0.1}).codesign_arguments()
    assert exc.value.key == "codesign.budget"
    with pytest.raises(ConfigError, match=r"attack\.sequence = 'random' is not used"):
        b.with_values({"attack.sequence": "random"}).codesign_arguments()
