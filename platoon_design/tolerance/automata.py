r"""Finite automata whose paths contain every admissible attack schedule.

See :mod:`platoon_design.tolerance.certificates` for the two constructions (dwell-time
class ``D(a, g)`` and the bucket automaton of Assumption 2) and what a certificate on them
concludes.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

__all__: list[str] = []


@dataclass(frozen=True)
class Automaton:
    """Nodes, edges ``(src, dst, kind, length, launch)`` and the start node."""

    family: str
    nodes: tuple[str, ...]
    edges: tuple[tuple[int, int, str, int, bool], ...]
    start: int
    info: dict


def dwell_automaton(a: int, g: int, lift: int, *, segment: int | None) -> Automaton:
    """Automaton of ``D(a, g)``.

    ``segment=None`` (``σ = 0``): the chain from the end of an attack to ``r0`` is one edge
    ``S^g``. ``segment=ℓ`` (``σ > 0``): the chain is cut into edges of at most ``ℓ`` safe
    steps (nodes ``c1, c2, …`` every ``ℓ`` steps), each a lifted S-procedure LMI.
    """
    nodes = [f"a{k}" for k in range(1, a + 1)]
    cuts: list[int] = []
    if segment is not None:
        cuts = list(range(segment, g, segment))  # chain nodes at these safe-step counts
    nodes += [f"c{k}" for k in cuts]
    nodes += [f"r{k}" for k in range(lift)]
    idx = {name: i for i, name in enumerate(nodes)}
    edges: list[tuple[int, int, str, int, bool]] = []
    stops = [*cuts, g]
    first = f"c{stops[0]}" if cuts else "r0"
    for k in range(1, a + 1):
        if k < a:
            edges.append((idx[f"a{k}"], idx[f"a{k + 1}"], "G", 1, False))
        edges.append((idx[f"a{k}"], idx[first], "S", stops[0], False))
    for x, y in itertools.pairwise(stops):
        dst = f"c{y}" if y != g else "r0"
        edges.append((idx[f"c{x}"], idx[dst], "S", y - x, False))
    for k in range(lift):
        edges.append((idx[f"r{k}"], idx[f"r{(k + 1) % lift}"], "S", 1, False))
        edges.append((idx[f"r{k}"], idx["a1"], "G", 1, True))
    return Automaton(
        "dwell",
        tuple(nodes),
        tuple(edges),
        idx["r0"],
        {"max_attack": a, "min_gap": g, "lift": lift, "segment": segment},
    )


def bucket_lattice(tau0: float, Z: float, max_levels: int) -> dict:
    """Lattice ``(a, u, h)`` of the attacked-time bucket (see the module docstring).

    Any integers ``a, u ≥ 1`` with ``a/(a + u) ≥ τ₀`` give a valid abstraction with spacing
    ``h = (1 − τ₀)/u`` (then ``a h ≥ τ₀``) and ``⌊Z/h⌋ + 1`` levels. Among those with at
    most ``max_levels`` levels take the smallest effective fraction ``a/(a + u)`` (ties:
    fewest levels); ``τ₀`` itself when it is rational with a small enough denominator.
    """
    u_cap = math.floor((max_levels - 1) * (1.0 - tau0) / Z + 1e-9) if Z > 0 else 10**9
    best = None
    for a in range(1, 1000):
        u = min(math.floor(a * (1.0 - tau0) / tau0 + 1e-9), u_cap)
        if u < 1:
            continue
        h = (1.0 - tau0) / u
        levels = math.floor(Z / h + 1e-9) + 1
        eff = a / (a + u)
        if best is None or eff < best["tau_eff"] - 1e-12:
            best = {"a": a, "u": u, "h": h, "levels": levels, "tau_eff": eff}
        if abs(eff - tau0) < 1e-12 or u == u_cap:
            break  # exact, or capped (a larger a only raises a/(a + u_cap))
    if best is None:
        raise ValueError(f"tau0 = {tau0} admits no bucket lattice with {max_levels} levels")
    return best


def budget_automaton(zeta0: float, tau0: float, T: float, *, max_levels: int) -> Automaton:
    """Automaton ``(level, A|S)`` of Assumption 2, reachable part from ``(0, S)``."""
    Z = zeta0 / T
    lat = bucket_lattice(tau0, Z, max_levels)
    a, u = lat["a"], lat["u"]
    top = lat["levels"] - 1
    start = (0, "S")
    idx = {start: 0}
    order = [start]
    edges: list[tuple[int, int, str, int, bool]] = []
    i = 0
    while i < len(order):
        b, mode = order[i]
        i += 1
        succ = [((max(0, b - a), "S"), "S", False)]
        if b + u <= top:
            succ.append(((b + u, "A"), "G", mode == "S"))
        for q, kind, launch in succ:
            if q not in idx:
                idx[q] = len(order)
                order.append(q)
            edges.append((idx[(b, mode)], idx[q], kind, 1, launch))
    nodes = tuple(f"b{b}{mode}" for b, mode in order)
    info = dict(lat, zeta0=zeta0, tau0=tau0, sampling_time=T, top=top)
    return Automaton("average", nodes, tuple(edges), 0, info)
