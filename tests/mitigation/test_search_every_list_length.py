"""Ranked topology lists agree with brute force at every rank, for every list length.

``tests/mitigation/test_search.py`` checks the top 20. The exact search prunes against the
``top``-th ``λ_max`` of its list (the structural test of ``_structure_ok`` switches on while
that threshold is below 4), so the list length changes which branches are cut: an
off-by-one in a pruning comparison (``>`` → ``>=``) can drop a topology at rank 8 of a
top-8 list and still report the list complete (found by ``tools/mutate.py``). Here the
lists of several lengths are compared with an independent enumeration of every link subset
(numpy eigenvalues; ties allowed, so values are compared, not the non-unique argmins).
"""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np
import pytest

from platoon_design.mitigation import BandwidthLimits, search_topologies


@cache
def brute_force(n: int, r: int, max_degree=None, leader_fanout=None) -> tuple:
    """Every admissible topology's ``(λ_max, λ_min, #links)``, in the search's ranking order."""
    links = [(i, j) for i in range(n + 1) for j in range(i + 1, n + 1) if j - i <= r]
    rows = []
    for k in range(n, len(links) + 1):
        for sub in itertools.combinations(links, k):
            deg = np.zeros(n + 1, dtype=int)
            H = np.zeros((n, n))
            for i, j in sub:
                deg[i] += 1
                deg[j] += 1
                H[j - 1, j - 1] += 1
                if i > 0:
                    H[i - 1, i - 1] += 1
                    H[i - 1, j - 1] -= 1
                    H[j - 1, i - 1] -= 1
            if max_degree is not None and deg[1:].max() > max_degree:
                continue
            if leader_fanout is not None and deg[0] > leader_fanout:
                continue
            ev = np.linalg.eigvalsh(H)
            if ev[0] > 1e-9:  # H ≻ 0: the leader reaches every follower
                rows.append((float(ev[-1]), float(ev[0]), k))
    rows.sort(key=lambda t: (round(t[0], 9), -round(t[1], 9), t[2]))
    return tuple(rows)


CASES = [
    (4, 2, {}),
    (4, 2, {"leader_fanout": 2}),
    (4, 2, {"max_degree": 3, "leader_fanout": 2}),
    (4, 3, {}),
    (4, 3, {"max_degree": 2}),
    (4, 3, {"leader_fanout": 1}),
    (5, 2, {}),
    (5, 3, {"max_degree": 2}),
    (5, 3, {"leader_fanout": 2}),
]
TOPS = (1, 3, 8, 12, 20, 40)


@pytest.mark.parametrize(("n", "r", "kw"), CASES, ids=[f"N{n}-r{r}-{kw}" for n, r, kw in CASES])
def test_every_list_length_is_the_brute_force_prefix(n, r, kw):
    ref = brute_force(n, r, kw.get("max_degree"), kw.get("leader_fanout"))
    lim = BandwidthLimits(r, **kw)
    for top in TOPS:
        res = search_topologies(n, lim, top=top, method="exact", list_time_limit=None)
        assert res.complete and res.proven_optimal
        got = [(c.lambda_max, c.lambda_min, c.num_links) for c in res.candidates]
        assert len(got) == min(top, len(ref)), top
        for rank, (g, b) in enumerate(zip(got, ref, strict=False), start=1):
            assert abs(g[0] - b[0]) < 1e-9 and abs(g[1] - b[1]) < 1e-9 and g[2] == b[2], (
                f"top={top}, rank {rank}: {g} != {b}"
            )
