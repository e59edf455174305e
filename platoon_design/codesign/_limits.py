r"""Resources of :func:`~platoon_design.codesign.co_design`: up-front estimates, the clock, progress.

Estimates (before anything is allocated or solved)
---------------------------------------------------
* **Memory**: the gain pool (``topologies · grid²`` pairs, or the ``M`` candidate gains, about
  :data:`_BYTES_PER_PAIR` each) and one simulation of ``steps`` steps
  (:func:`~platoon_design.simulation._plan.simulate_bytes`) against
  :func:`platoon_design._memory.memory_budget` (half of what this process may still allocate,
  its own ``RLIMIT_AS`` and cgroup included). Too much is a
  :class:`~platoon_design.errors.ResourceLimitError` naming the argument.
* **Work** (seconds, rough; measured on a 2-core machine under load, so an over-estimate on a
  fast idle one): screening ``≈ 10 ms + 1.5 ms · N`` per (topology, gain) pair (the closed
  form ``σ*(K)`` costs a frequency sweep per mode), a ranking simulation
  ``≈ 5 ms + 20 ns · steps · (N + 1)``, a certification (bisection on the mode-dependent
  certificate) ``≈ 2 s + 0.4 s · N`` (measured for multi-path topologies: 3.3 s at N = 6,
  14 s at 30, 24 s at 100, 134 s at 300) and the winner's ``σ = 0`` certificate and re-check
  ``≈ 1 s + 0.1 s · N``. Without a ``time_limit`` a call whose estimate exceeds
  :data:`UNLIMITED_WORK` seconds is refused up front (``ResourceLimitError`` naming the
  argument that dominates, with the estimate); with a ``time_limit`` that cannot pay for a
  single design (one screen, one simulation, one certification and the re-check) the call is
  refused naming ``time_limit``.

The clock
---------
``time_limit`` (seconds) counts from the call, set-up and the topology search included. The
stages look at the clock in their loops: screening may use up to 35 % of the limit, the proxy
simulations up to 55 % (both stop earlier when one certification and the final re-check
would not fit after them, estimates); the first certification is always attempted, a later one only when
the slowest certification so far (measured) plus the winner's final re-check (estimate) still
fits; the final re-check always runs (a design is never returned unchecked). When the clock
runs out the best design certified so far is returned, with ``CoDesign.time_limit_reached``
true (``search["time_limit_reached"]``; what was skipped is in ``search["time_limit"]``);
when nothing is certified by then a :class:`~platoon_design.errors.CertificateSearchError`
with ``condition="time_limit"`` is raised (not a proof that no design exists). Measured:
``N = 8`` with ``BandwidthLimits(3)``, ``time_limit=12`` → 11.8 s, ``20`` → 18.0 s.
"""

from __future__ import annotations

import math
import sys
import time

from .._memory import memory_budget
from ..errors import CertificateSearchError, ResourceLimitError

#: Without a ``time_limit``, calls estimated above this many seconds are refused up front.
UNLIMITED_WORK = 600.0
#: Memory of one screened (topology, gain) pair: the gain array, its tuple in the pool, bytes.
_BYTES_PER_PAIR = 400
#: Fractions of ``time_limit`` the screening and the proxy simulations may run until.
_SCREEN_SHARE, _PROXY_SHARE = 0.35, 0.55
#: ... and the topology search (a share of what is left when it starts).
_SEARCH_SHARE = 0.2


def screen_seconds(n: int) -> float:
    """Estimated seconds to screen one (topology, gain) pair at ``n`` followers."""
    return 0.01 + 1.5e-3 * n


def simulate_seconds(n: int, steps: int) -> float:
    """Estimated seconds of one ranking simulation."""
    return 5e-3 + 2e-8 * steps * (n + 1)


def certify_seconds(n: int) -> float:
    """Estimated seconds of one certification (bisection on the certificate)."""
    return 2.0 + 0.4 * n


def final_seconds(n: int) -> float:
    """Estimated seconds of the winner's ``σ = 0`` certificate and independent re-check."""
    return 1.0 + 0.1 * n


def _fmt_s(s: float) -> str:
    return f"{s:.3g} s" if s < 3600 else f"{s / 3600:.3g} h"


def check_resources(
    *,
    n: int,
    pairs_per_topology: int,
    pairs_arg: str,
    topologies: int,
    topologies_arg: str,
    candidates: int,
    steps: int,
    scenarios: int,
    attacked: bool,
    objective: str,
    time_limit: float | None,
) -> dict:
    """Refuse up front what cannot fit (memory) or cannot finish (work); the estimate (s).

    ``pairs_arg`` names the argument behind the pairs (``"grid=3000"``, ``"gain (M=10⁶)"``),
    ``topologies_arg`` the one behind the topologies (``"topologies=10"`` or ``"a fixed
    topology"``).
    """
    from ..simulation._plan import simulate_bytes

    budget = memory_budget()
    pairs = topologies * pairs_per_topology
    need = pairs * _BYTES_PER_PAIR
    if need > budget:
        who = pairs_arg if topologies == 1 else f"{pairs_arg} with {topologies_arg}"
        raise ResourceLimitError(
            f"co_design: {who} gives {pairs:,} (topology, gain) pairs to screen, about "
            f"{need / 2**30:.3g} GiB, more than half the available memory "
            f"({budget / 2**30:.3g} GiB)"
        )
    sim_need = simulate_bytes(n, steps)
    if sim_need > budget:
        raise ResourceLimitError(
            f"co_design: steps={steps} with n={n} followers needs about {sim_need / 2**30:.3g} GiB per "
            f"ranking simulation, more than half the available memory ({budget / 2**30:.3g} GiB)"
        )
    runs = scenarios * (2 if attacked else 1)
    t_pair, t_sim, t_cert = screen_seconds(n), simulate_seconds(n, steps) * runs, certify_seconds(n)
    certs = min(4 * candidates, pairs)
    parts = {
        "screen": pairs * t_pair,
        "simulate": (pairs if objective == "min_broadcasts" else 0) * t_sim
        + min(candidates, pairs) * t_sim,
        "certify": certs * t_cert,
        "recheck": final_seconds(n),
    }
    total = sum(parts.values())
    # one design: screen, simulate, certify, re-check
    single = t_pair + t_sim + t_cert + final_seconds(n)
    if time_limit is not None:
        if single > time_limit:
            raise ResourceLimitError(
                f"co_design: time_limit={time_limit:g} s is less than the estimated "
                f"{_fmt_s(single)} of a single design at N={n} (screen {_fmt_s(t_pair)}, "
                f"simulations {_fmt_s(t_sim)}, certificate {_fmt_s(t_cert)}, re-check "
                f"{_fmt_s(final_seconds(n))}); raise it or design a smaller platoon"
            )
        return {**parts, "total": total}
    if total > UNLIMITED_WORK:
        # the argument(s) behind the part that dominates the estimate
        top_part = max(parts, key=parts.get)
        if single > UNLIMITED_WORK:
            who = f"n={n}"
        elif top_part == "screen":
            names = [pairs_arg] + ([topologies_arg] if topologies > 1 else [])
            who = " with ".join(names) + (f" at n={n}" if t_pair > 0.1 else "")
        elif top_part == "certify":
            who = f"candidates={candidates}" + (f" at n={n}" if t_cert > 30 else "")
        else:
            who = f"steps={steps}" + (f" at n={n}" if n > 1000 else "")
        raise ResourceLimitError(
            f"co_design: {who} needs about {_fmt_s(total)} of work (estimate at N={n}: "
            + ", ".join(f"{k} {_fmt_s(v)}" for k, v in parts.items())
            + f"), more than the {UNLIMITED_WORK:g} s a call without time_limit may take; "
            "pass time_limit=SECONDS to get the best design found in that time, or reduce it"
        )
    return {**parts, "total": total}


class Clock:
    """The deadline of one :func:`co_design` call (``time_limit`` counted from ``t_start``)."""

    def __init__(self, t_start: float, time_limit: float | None, n: int, steps: int):
        self.t0 = t_start
        self.limit = time_limit
        self.deadline = math.inf if time_limit is None else t_start + time_limit
        self.t_cert = certify_seconds(n)
        self.t_final = final_seconds(n)
        self.cert_times: list[float] = []
        self.reached = False
        self.skipped: dict[str, int] = {}

    def left(self) -> float:
        return self.deadline - time.perf_counter()

    def until(self, share: float) -> float:
        """Absolute time at which a stage allowed ``share`` of the limit must stop: at that
        share, and early enough for one certification and the final re-check (estimates)."""
        if self.limit is None:
            return math.inf
        return min(self.t0 + share * self.limit, self.deadline - self.t_cert - self.t_final)

    def search_limit(self) -> float | None:
        """``time_limit`` handed to the topology search."""
        return None if self.limit is None else max(self.left() * _SEARCH_SHARE, 1e-3)

    def past(self, t_stop: float) -> bool:
        if time.perf_counter() > t_stop:
            self.reached = True
            return True
        return False

    def record_certification(self, seconds: float) -> None:
        """The measured cost of a certification: later decisions use it, not the estimate."""
        self.cert_times.append(float(seconds))

    def can_certify(self) -> bool:
        """A certification and the winner's re-check still fit: the first certification is
        always attempted (the up-front check made sure one design fits), later ones only
        while the slowest measured one and the re-check's estimate fit."""
        if self.limit is None or not self.cert_times:
            return True
        if self.left() < max(self.cert_times) + self.t_final:
            self.reached = True
            return False
        return True

    def can_finish(self) -> bool:
        """The winner's final re-check (estimate) still fits after one more cheap step (a
        ranking simulation, a dynamic rule)."""
        if self.limit is None:
            return True
        if self.left() < self.t_final:
            self.reached = True
            return False
        return True

    def skip(self, stage: str, count: int) -> None:
        if count > 0:
            self.reached = True
            self.skipped[stage] = self.skipped.get(stage, 0) + int(count)

    def nothing_certified(self, what: str, tried: int):
        """The error when the clock ran out before anything was certified."""
        return CertificateSearchError(
            f"co_design: time_limit={self.limit if self.limit is None else f'{self.limit:g} s'} "
            "ran out before a design certified the "
            f"{what} ({tried} certifications tried, {time.perf_counter() - self.t0:.3g} s "
            "used); this is not a proof that no design exists: raise time_limit",
            condition="time_limit",
            details={"time_limit": self.limit, "tried": tried, "skipped": dict(self.skipped)},
        )

    def report(self) -> dict:
        return {"time_limit": self.limit, "skipped": dict(self.skipped)}


class Bar:
    """A progress bar for one stage: tqdm when installed, else a line on stderr each second."""

    def __init__(self, enabled: bool, total: int, desc: str):
        self.enabled, self.total, self.desc, self.n = enabled, int(total), desc, 0
        self.bar = None
        self.last = time.perf_counter()
        if not enabled:
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:
            return

        class _Bar(tqdm):
            monitor_interval = 0  # no monitor thread (it would outlive the bar)

        self.bar = _Bar(total=self.total, desc=desc, file=sys.stderr, leave=False, smoothing=0.1)

    def update(self, k: int = 1) -> None:
        if not self.enabled:
            return
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
            return
        now = time.perf_counter()
        if now - self.last >= 1.0:
            self.last = now
            print(f"{self.desc}: {self.n}/{self.total}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
