"""Modal and full closed-loop maps (tolerance._loops) against kron-built references."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import Topology, design_gains
from platoon_design.tolerance._loops import full_maps, modal_loops

from ._reference import KV_ATTACK, full_loop


@pytest.mark.parametrize("n", [3, 6])
def test_modal_blocks_are_the_spectrum_of_the_full_loop(n):
    topo = Topology.bidirectional(n)
    gd = design_gains(topo, xi=0.98**0.5)
    Kg = gd.K.copy()
    Kg[0, 1] = KV_ATTACK
    lo = modal_loops(topo, gd.model, gd.K, Kg)
    S_ref, G_ref = full_loop(topo, gd.K, KV_ATTACK)
    M, _ = full_maps(topo, gd.model, gd.K, Kg, np.ones(n, dtype=bool))
    np.testing.assert_allclose(M, G_ref, atol=1e-13)
    for blk, ref in ((lo.S, S_ref), (lo.G, G_ref)):
        ev = np.sort_complex(np.concatenate([np.linalg.eigvals(b) for b in blk]))
        np.testing.assert_allclose(ev, np.sort_complex(np.linalg.eigvals(ref)), atol=1e-9)
