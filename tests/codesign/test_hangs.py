"""Issue 23 (hangs and resources): every oversized ``co_design`` returns or raises a typed
error naming the argument within 30 s under a 2 GiB address-space cap, and ``time_limit``
(counted from the call) returns the best certified design so far, flagged."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from platoon_design import GainAttack, Topology, co_design
from platoon_design.codesign import _limits
from platoon_design.errors import CertificateSearchError, ResourceLimitError

CAP = 2 << 30  # the address-space cap of the subprocesses (2 GiB)
TOP6 = "Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])"

_PROBE = """
import json, time
import numpy as np
from platoon_design import GainAttack, Topology, co_design
from platoon_design.mitigation import BandwidthLimits
top = %s
t0 = time.perf_counter()
try:
    co_design(%s, attack=GainAttack(), %s)
    out = {"status": "returned"}
except Exception as exc:
    out = {"status": "raised", "mro": [c.__name__ for c in type(exc).__mro__], "msg": str(exc)}
out["seconds"] = time.perf_counter() - t0
print(json.dumps(out))
"""


def _capped(code: str, *, timeout: float = 30.0):
    """Run ``code`` in a fresh interpreter under a 2 GiB RLIMIT_AS; the JSON it printed last."""

    def pre():
        resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))

    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        preexec_fn=pre,
        capture_output=True,
        text=True,
        timeout=timeout,  # a hang fails the test
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["wall"] = time.perf_counter() - t0
    return out


# (target, keyword arguments, what the message must name); the pair counts in the
# messages are computed here from the arguments, not copied from the code
CASES = {
    "grid=3000": ("top", "grid=3000", [r"grid=3000", f"{3000**2:,}"]),
    "grid=10**6": ("top", "grid=10**6", [r"grid=1000000", f"{10**12:,}", "GiB"]),
    "topologies=10**6": (
        "BandwidthLimits(3)",
        "n=6, topologies=10**6",
        ["topologies=1000000", f"{14**2 * 10**6:,}"],
    ),
    "candidates=10**9": ("top", "candidates=10**9", ["candidates=1000000000"]),
    "10**6 gains": (
        "top",
        "gain=np.column_stack([np.full(10**6, 0.267), np.linspace(0.5, 2.0, 10**6)])",
        ["gain (M=1000000 candidate gains)"],
    ),
    "steps=10**9": ("top", "steps=10**9", ["steps=1000000000", "GiB"]),
    "n=10**4": ("BandwidthLimits(3)", "n=10**4", ["n=10000"]),
    "n=10**6": ("BandwidthLimits(3)", "n=10**6", ["n=1000000"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_oversized_co_design_is_refused_up_front(case):
    """Old code: past 60–240 s, or a raw MemoryError after 14 s at 3.7 GB (grid=10**6)."""
    target, kwargs, names = CASES[case]
    out = _capped(_PROBE % (TOP6, target, kwargs))
    assert out["status"] == "raised", out
    assert "ResourceLimitError" in out["mro"] and "ValueError" in out["mro"], out
    for name in names:
        assert name in out["msg"], (name, out["msg"])
    assert out["seconds"] < 10.0 and out["wall"] < 30.0, out  # refused before any work


def test_the_refusal_names_the_work_estimate():
    """Without time_limit the estimate (screen, simulate, certify, recheck) is in the message
    and the limit it exceeded."""
    top = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
    with pytest.raises(ResourceLimitError, match="grid=3000") as info:
        co_design(top, attack=GainAttack(), grid=3000)
    msg = str(info.value)
    for part in ("screen", "simulate", "certify", "recheck", f"{_limits.UNLIMITED_WORK:g} s"):
        assert part in msg
    # the same call with a time limit is not refused for its size
    with pytest.raises(ResourceLimitError, match=r"time_limit=0\.5 s is less than"):
        co_design(top, attack=GainAttack(), grid=3000, time_limit=0.5)


@pytest.mark.filterwarnings("ignore::platoon_design.errors.SolverInaccurateWarning")
def test_time_limit_returns_the_best_certified_design_so_far(monkeypatch, capsys):
    """The screening of 2000 candidate gains stops when its share of the limit is spent
    (here: a clock that runs out after 40 pairs, so that the test does not wait for it), one
    design is certified and re-checked, and the result says the limit was reached. The
    progress bar shows on stderr."""
    top = Topology.from_edges(3, [(0, 1), (0, 2), (0, 3)])  # H = I: one mode, fast
    kv = np.linspace(0.6, 2.0, 2000)
    gains = np.column_stack([np.full(kv.size, 0.267), kv])
    calls = {"past": 0}

    def past(self, t_stop):
        calls["past"] += 1
        if calls["past"] > 40:
            self.reached = True
            return True
        return False

    monkeypatch.setattr(_limits.Clock, "past", past)
    d = co_design(
        top,
        attack=GainAttack(),
        gain=gains,
        objective="max_sigma",
        candidates=1,
        time_limit=60.0,
        progress=True,
    )
    assert d.time_limit_reached and "time limit reached" in repr(d)
    skipped = d.search["time_limit"]["skipped"]
    assert skipped["screen"] == 2000 - 41  # 41 pairs screened: the 41st look stopped it
    assert d.search["screened"] <= 41
    # certified and re-checked like any design: the gain is one of the first 41 candidates
    assert d.sigma > 0 and any(np.allclose(d.K, g) for g in gains[:41])
    assert "co_design: screen" in capsys.readouterr().err
    # the flag survives the JSON round trip
    assert type(d).from_dict(json.loads(json.dumps(d.to_dict()))).time_limit_reached


def test_time_limit_with_nothing_certified_is_a_typed_error(monkeypatch):
    """Nothing certified when the clock runs out: CertificateSearchError (condition
    "time_limit"), a SolverError, not a proof of infeasibility."""
    top = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
    monkeypatch.setattr(_limits, "certify_seconds", lambda n: 0.1)
    monkeypatch.setattr(_limits, "final_seconds", lambda n: 0.1)
    monkeypatch.setattr(_limits.Clock, "can_certify", lambda self: False)
    with pytest.raises(CertificateSearchError, match="time_limit=30 s ran out") as info:
        co_design(
            top,
            attack=GainAttack(),
            gain=[[0.267, 1.369]],
            objective="max_sigma",
            time_limit=30,
        )
    assert info.value.condition == "time_limit"


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"time_limit": 0}, "time_limit"),
        ({"time_limit": float("nan")}, "time_limit"),
        ({"time_limit": "5"}, "time_limit"),
        ({"progress": "yes"}, "progress"),
    ],
)
def test_bad_time_limit_and_progress_are_named(kwargs, name):
    top = Topology.bidirectional(3)
    with pytest.raises((TypeError, ValueError), match=name):
        co_design(top, attack=GainAttack(), **kwargs)


def _dyadic(g, closed):
    """First g of 0, 1 (closed), then the odd multiples of 1/2, 1/4, 1/8, ... in order."""
    from fractions import Fraction

    pts = [Fraction(0), Fraction(1)] if closed else []
    d = 2
    while len(pts) < g:
        pts += [Fraction(k, d) for k in range(1, d, 2)]
        d *= 2
    return [float(x) for x in pts[:g]]


@pytest.mark.parametrize("lam_max", [0.5, 2.618, 40.0, 400.0])
@pytest.mark.parametrize("grid", [2, 5, 14])
def test_vectorised_gain_grid_is_the_window_of_lemma_1(lam_max, grid):
    """The vectorised grid equals the definition, point by point: ``grid`` ``k_p`` at the
    nested dyadic positions of the log range; for each one whose window
    ``T·k_p < k_v < 2/(Tλ_max) + T·k_p/2`` is not empty, ``grid`` interior points of it at the
    nested dyadic fractions (issue 22.2: a finer grid holds every coarser grid's points)."""
    from platoon_design import PlatoonModel
    from platoon_design.codesign.search import _gain_grid

    model = PlatoonModel()
    T = model.sampling_time
    want = []
    for p in _dyadic(grid, True):
        kp = 0.02 * (10.0 / 0.02) ** p
        lo, hi = T * kp, 2.0 / (T * lam_max) + T * kp / 2.0
        if hi > lo:
            want += [(kp, lo + f * (hi - lo)) for f in _dyadic(grid, False)]
    got, lev = _gain_grid(model, lam_max, (0.02, 10.0), grid, levels=True)
    assert got.shape == (len(want), 2)
    assert np.allclose(got, np.array(want).reshape(-1, 2), rtol=1e-15, atol=0.0)
    # nested, bit for bit, and the level of a row is the smallest grid holding it
    finer = {tuple(r) for r in _gain_grid(model, lam_max, (0.02, 10.0), grid + 3)}
    assert {tuple(r) for r in got} <= finer
    for g in range(2, grid + 1):
        rows = {tuple(r) for r in _gain_grid(model, lam_max, (0.02, 10.0), g)}
        assert rows == {tuple(r) for r, lv in zip(got, lev, strict=True) if lv <= g}


def test_the_topology_search_gets_a_share_of_the_time_limit(monkeypatch):
    """With limits, the search runs under the call's clock (its time_limit is a share of what
    is left, at most 20 %), and progress reaches it; without a time_limit it gets none."""
    import platoon_design.mitigation as mit
    from platoon_design.mitigation import BandwidthLimits

    seen = []
    real = mit.search_topologies

    def spy(*args, **kwargs):
        seen.append((kwargs.get("time_limit"), kwargs.get("progress")))
        return real(*args, **kwargs)

    monkeypatch.setattr(mit, "search_topologies", spy)
    monkeypatch.setattr(_limits.Clock, "can_certify", lambda self: False)  # stop after it
    with pytest.raises(CertificateSearchError):
        co_design(
            BandwidthLimits(3),
            n=6,
            attack=GainAttack(),
            gain=[[0.267, 1.369]],
            time_limit=50.0,
            progress=False,
        )
    with pytest.raises(CertificateSearchError):
        co_design(
            BandwidthLimits(3),
            n=6,
            attack=GainAttack(),
            gain=[[0.267, 1.369]],
            time_limit=None,
            progress=True,
        )
    assert 0 < seen[0][0] <= 0.2 * 50.0 and seen[0][1] is None
    assert seen[1] == (None, True)
