"""attack_tolerance front end (tolerance.api): input parsing and named errors."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import Topology, design_gains
from platoon_design.attacks import AttackBudget, AttackSequence, GainAttack
from platoon_design.tolerance import (
    DwellTime,
    attack_tolerance,
    tolerance_sweep,
)


def test_bad_input_is_named(bd3):
    _, gd = bd3
    ref = AttackSequence.reference()
    with pytest.raises(TypeError, match="gain_design"):
        attack_tolerance(gd.K, attack=ref)
    with pytest.raises(ValueError, match="family"):
        attack_tolerance(gd, attack=ref, family="dwel")
    with pytest.raises(TypeError, match="AttackBudget"):
        attack_tolerance(gd, attack=ref, family="average")
    with pytest.raises(TypeError, match="DwellTime or an AttackSequence"):
        attack_tolerance(gd, attack=AttackBudget.paper_example1())
    with pytest.raises(ValueError, match="triggering"):
        attack_tolerance(gd, -1e-3, attack=ref)
    with pytest.raises(ValueError, match="method"):
        attack_tolerance(gd, attack=ref, method="dense")
    with pytest.raises(ValueError, match="initial_state"):
        attack_tolerance(gd, attack=ref, initial_state=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="targets name unknown"):
        attack_tolerance(gd, attack=(ref, GainAttack(targets=(7,))))
    with pytest.raises(TypeError):
        attack_tolerance(gd, attack=ref, beem=3)  # misspelt option

    class Dynamic:
        scheme = "dynamic"
        sigma = 1e-3

    with pytest.raises(ValueError, match="dynamic triggering"):
        attack_tolerance(gd, Dynamic(), attack=ref)
    with pytest.raises(ValueError, match="over"):
        tolerance_sweep(gd, attack=ref, over="kv", values=[3.0])


def test_trigger_objects_are_read_by_their_scheme(bd3):
    _, gd = bd3

    class Static:  # what StaticTrigger / TriggeringDesign expose
        scheme = "static"
        sigma = 1e-6
        gain_design = gd

    a = attack_tolerance(gd, Static(), attack=DwellTime(12, 88), one_step=False)
    assert a.sigma == 1e-6

    class Periodic:
        scheme = "periodic"

    b = attack_tolerance(gd, Periodic(), attack=DwellTime(12, 88), one_step=False)
    assert b.sigma == 0.0

    other = design_gains(Topology.bidirectional(3), xi=0.99)
    Static.gain_design = other
    with pytest.raises(ValueError, match="designed for the gain"):
        attack_tolerance(gd, Static(), attack=DwellTime(12, 88))


def test_module_does_not_import_the_simulator_at_import_time():
    import ast
    import pathlib

    import platoon_design.tolerance as tol

    for path in pathlib.Path(tol.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in tree.body:  # module level only; lazy imports inside functions are fine
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [getattr(node, "module", "") or ""] + [a.name for a in node.names]
                assert not any("simulation" in x for x in names), (path.name, names)
