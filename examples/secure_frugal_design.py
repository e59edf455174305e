"""Secure and frugal: the paper's platoon designed from scratch under a communication range of 3.

Run:  MPLBACKEND=Agg .venv/bin/python examples/secure_frugal_design.py [--n 6 10 20] [--range 3]

For each platoon size the table compares
(a) the paper's design (BD, gain of (16), σ of (21) as published: not a certificate; N = 6),
(b) today's certified design with the paper's gain on BD (V = δᵀ(I⊗P)δ; N = 6),
(b′) the paper's gain on BD with the mode-dependent certificate (V = Σ_j δ̃_jᵀP_jδ̃_j),
(c) the co-design: topology (search under the range), gain (nested grid over Lemma 1's window:
    a finer grid never returns a worse design) and σ (bisection on the certificate), required
    to certify the reference attack's dwell class D(12, 88), ranked by simulated broadcasts
    under the predictor hold (``hold="zoh"`` ranks for the paper's zero-order hold). Tutorial 6
    makes the same call, so it prints the same design.
Then the co-design is checked by 1000 random admissible attacks (simulate_batch) against its
certified envelope, and the check is shown able to fail. Every number is computed here.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

from platoon_design import AttackBudget, BandwidthLimits, GainAttack
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import co_design, comparison, format_rows
from platoon_design.simulation import StaticTrigger, random_initial_state, simulate_batch
from platoon_design.simulation.batch import Envelope, random_attack_masks
from platoon_design.triggering.modal import worst_initial_state


def batch_check(d, runs: int = 1000, seed: int = 7, worst: int = 20) -> None:
    """Random admissible attacks of the certified class against the certified envelopes.

    ``worst`` of the scenarios start along the static certificate's least-contracted
    direction (:func:`~platoon_design.triggering.modal.worst_initial_state`), the others at
    random. Checked: the static rule with its certificate and, when the design has one, the
    dynamic rule with its own; then envelopes 1 % and 0.1 % more optimistic.
    """
    b = AttackBudget.paper_example1()  # tau0 = 0.12: covered when the certified budget exceeds it
    masks = random_attack_masks(b, 500, runs, seed)
    x0 = random_initial_state(d.topology.n, seed, scenarios=runs)
    x0[np.flatnonzero(~masks[:, 0])[:worst]] = worst_initial_state(d.certificate, d.topology)
    c = d.certificate
    cases = [("static", StaticTrigger(c.sigma), c.envelope(GainAttack()), c.budget)]
    if d.dynamic is not None:
        cases.append(("dynamic", d.trigger, d.envelope(), d.dynamic.budget))
    for name, trig, env0, budget in cases:
        kw = dict(trigger=trig, attack=(masks, GainAttack()), initial_state=x0)
        ok = simulate_batch(d.topology, d.K, envelope=env0, **kw)
        print(
            f"  {name} rule: {runs} random admissible attacks (tau0 = {b.tau0:g} < certified "
            f"budget {budget:.4g}; {worst} worst-direction initial states): "
            f"{ok.num_violating} envelope violations, worst V/envelope "
            f"{np.max(ok.max_ratio):.6f}, worst final error {np.max(ok.final_error):.3g}, "
            f"mean broadcasts/vehicle {ok.counts.mean():.1f}"
        )
        for f in (1.01, 1.001):
            env = Envelope(
                env0.P,
                1 - (1 - env0.alpha) / f,
                env0.gamma,
                mu_weight=env0.mu_weight,
                gain_attack=GainAttack(),
                trigger=trig,
            )
            bad = simulate_batch(d.topology, d.K, envelope=env, **kw).num_violating
            print(
                f"    the check can fail: safe-step factor (1 - alpha)/{f:g} "
                f"({100 * (f - 1):g} % more optimistic): {bad} runs violate it"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[6])
    ap.add_argument("--range", dest="comm_range", type=int, nargs="+", default=[3])
    args = ap.parse_args()
    ref = DwellTime.from_sequence(AttackSequence.reference())
    for n in args.n:
        for r in args.comm_range:
            t0 = time.perf_counter()
            print(f"\nN = {n}, communication range {r}, attacked k_v = 3.25 on every follower")
            d = None
            if n == 6 and r == 3:  # the acceptance case: also the dynamic rule, consensus by 86 s
                d = co_design(
                    BandwidthLimits(3),
                    n=6,
                    attack=GainAttack(),
                    budget=ref,
                    grid=6,
                    candidates=2,
                    scheme="dynamic",
                    max_consensus_time=86.0,
                )
            print(format_rows(comparison(n, r, design=d, decay_only=n != 6)))
            print(f"  ({time.perf_counter() - t0:.1f} s)")
            if d is not None:
                print(f"\n{d}")
                print(f"  search: {d.search['timings']}")
                batch_check(d)


if __name__ == "__main__":
    main()
