"""Fixtures of the tolerance tests: BD platoons and the paper's two brackets (computed once)."""

from __future__ import annotations

import pytest

from platoon_design import Topology, design_gains
from platoon_design.attacks import AttackBudget, AttackSequence
from platoon_design.tolerance import attack_tolerance


@pytest.fixture(scope="session")
def bd6():
    topo = Topology.bidirectional(6)
    return topo, design_gains(topo, xi=0.98**0.5)


@pytest.fixture(scope="session")
def bd3():
    topo = Topology.bidirectional(3)
    return topo, design_gains(topo, xi=0.98**0.5)


@pytest.fixture(scope="session")
def paper_dwell(bd6):
    _, gd = bd6
    return attack_tolerance(gd, attack=AttackSequence.reference())


@pytest.fixture(scope="session")
def paper_average(bd6):
    _, gd = bd6
    return attack_tolerance(gd, attack=AttackBudget.paper_example1(), family="average")
