"""Issue 20.3 (item 3): on a long undirected platoon the general-model MARE SDP fails near
ξ = 1; that is a solver limit (the single-input MARE has a solution for every ξ below the
critical value 1/∏|λᵘ(A)| = 1), reported as ``SolverError`` with the ``method='lmi'`` hint,
never as ``InfeasibleDesignError`` ("no design exists"). The LMI route then designs the gain.
"""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.errors import InfeasibleDesignError, SolverError
from platoon_design.gains._xi import disc_window, xi_high
from platoon_design.gains.mare import mare_residual, solve_mare

MODELS = {
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
}


@pytest.mark.parametrize("name", list(MODELS))
def test_mare_solver_limit_is_a_solver_error_with_the_lmi_hint(name):
    model, bd = MODELS[name](), Topology.bidirectional(100)
    with pytest.raises(SolverError) as exc:
        design_gains(bd, model)
    assert not isinstance(exc.value, InfeasibleDesignError)
    msg = str(exc.value)
    assert "method='lmi'" in msg and "admissible ξ window" in msg
    # the window it names is (15)'s, recomputed here from dense eigenvalues: c from the
    # extreme nonzero eigenvalues of L̄, the bound from those of H
    lbar = np.sort(np.linalg.eigvalsh(np.asarray(bd.Lbar, dtype=float)))
    lam = np.linalg.eigvalsh(np.asarray(bd.H, dtype=float))
    c = 0.5 * (lbar[1] + lbar[-1])
    low = max(1 - lam[0] / c, lam[-1] / c - 1)
    assert f"({low:.8g}, 1)" in msg and 1 - low < 2e-4  # a window of width 1.2e-4
    assert xi_high(model) == 1.0  # one input, ∏|λᵘ(A)| = 1: the MARE exists for ξ < 1


def test_the_mare_does_have_a_solution_there():
    """A second method (numpy fixed-point iteration) solves the MARE at a ξ of that window
    where the SDP failed: the refusal was the solver's, not the problem's. ZOH on BD(3)
    stands in for the numerics' shape (the same model, 1 − ξ² = 0.02) at a test's cost."""
    model = MODELS["zoh"]()
    P = solve_mare(model, 0.99, method="iteration", tol=1e-13)
    assert mare_residual(model, 0.99, None, P) < 1e-10 and np.linalg.eigvalsh(P)[0] > 0
    assert disc_window(Topology.predecessor_following(3), model)["high"] == 1.0
