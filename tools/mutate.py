#!/usr/bin/env python
"""Mutation probe: can the tests fail? (issue 12, "The checks must be able to fail").

Each mutation is one plausible bug: an exact source snippet of ``platoon_design/`` (it must
occur exactly once in its file) replaced by a wrong variant, and the test files (or ids)
that should catch it. For every mutation the script

1. copies the repository's package, tests and examples into a temporary directory (the
   working-tree files as they are now, or ``--head`` for the last commit), so the files in
   the repository are never modified, whatever happens to this process;
2. runs the listed tests once on the unmutated copy (``baseline``; a mutant is only
   meaningful when its tests pass without it);
3. applies the mutation to the copy, runs
   ``python -m pytest -x -q -p no:cacheprovider <tests>`` there (``PYTHONPATH`` = the copy,
   checked to be the package that is imported) with a time limit, and records the mutant as
   ``killed`` (a test failed), ``survived`` (all passed), ``timeout`` or ``invalid`` (the
   mutant does not even import: no evidence about the tests);
4. restores the copy's file byte for byte (``try``/``finally``, checked by its SHA-256).

A replacement in a numba-compiled file (``njit(cache=True)``, ``simulation/_kernel_jit.py``)
changes the file's size: numba's on-disk cache is invalidated by the source file's size and
modification time.

It prints a table and exits with status 1 when a mutant survived or could not be run
(snippet not found exactly once, baseline failing, timeout, invalid). Run by hand, not by
``make test``::

    .venv/bin/python tools/mutate.py               # every mutation
    .venv/bin/python tools/mutate.py --list        # names, files, tests
    .venv/bin/python tools/mutate.py -k trigger    # mutations whose name contains "trigger"
    .venv/bin/python tools/mutate.py -k lifted -k polygon   # ... "lifted" or "polygon"
    .venv/bin/python tools/mutate.py --head        # mutate the last commit instead

``tests/test_mutate_tool.py`` checks the machinery (every snippet found exactly once in the
current package, apply/restore byte-identical) without running the mutants.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: What a copy holds (relative to the repository root).
COPIED = ("platoon_design", "tests", "examples", "pyproject.toml")


@dataclasses.dataclass(frozen=True)
class Mutation:
    """One plausible bug: replace ``find`` (exactly once in ``path``) by ``replace``."""

    name: str
    path: str  # relative to the repository root
    find: str
    replace: str
    tests: tuple[str, ...]  # pytest arguments: files or node ids, relative to the root
    why: str = ""


_TRIG = (
    "tests/triggering/test_triggering_forgery.py",
    "tests/triggering/test_triggering_certificates.py",
)
_MODAL = ("tests/codesign/test_modal_certify_recheck.py", "tests/codesign/test_modal.py")
_BB = (
    "tests/mitigation/test_search.py::test_exact_search_matches_brute_force",
    "tests/mitigation/test_search_every_list_length.py",
)
_ENGINE = ("tests/simulation/test_static_rule_boundary.py", "tests/simulation/test_engine.py")
_GAIN = ("tests/test_synthesis.py", "tests/synthesis/test_gain_certificate_forgery.py")
_TOL = (
    "tests/tolerance/test_episode_certificate_forgery.py",
    "tests/tolerance/test_dwell.py",
    "tests/tolerance/test_average.py",
    "tests/tolerance/test_words.py",
)
_SWEEP = ("tests/sweep/test_identity.py", "tests/sweep/test_resume_property.py")
_PLF = "tests/safety/test_plf_string.py"

MUTATIONS: tuple[Mutation, ...] = (
    Mutation(
        "episode-attack-to-safe-jump-dropped",
        "platoon_design/codesign/_episode.py",
        "edges += [(A(k), first, False) for k in range(1, a + 1)]",
        "edges += []",
        ("tests/codesign/test_episode_certificate.py",),
        "issue 22.1: the jump condition at the attack→safe switch (edges A_k → S_1 of the "
        "dwell automaton) dropped from the episode certificate and its re-check",
    ),
    Mutation(
        "episode-solve-skips-attacked-steps",
        "platoon_design/codesign/_episode.py",
        'cd = np.where(att[ee][:, None], coef_dst["G"][mm, bidx], coef_dst["S"][mm, bidx])',
        'cd = coef_dst["S"][mm, bidx]',
        ("tests/codesign/test_episode_certificate.py",),
        "issue 22.1: the episode LMIs written with the safe map on attacked edges too",
    ),
    # issue 22 (F1): the admissible-error falsifier bounds every episode certificate
    Mutation(
        "episode-attacked-maps-use-safe-gain",
        "platoon_design/codesign/_episode.py",
        "A[None] - lam * BKg[None], -lam * BKg[None]",
        "A[None] - lam * BK[None], -lam * BK[None]",
        ("tests/codesign/test_episode_obstruction.py",),
        "issue 22: the attacked steps' maps built with the safe gain (solve and re-check "
        "agree, so only a falsified sigma can catch it)",
    ),
    Mutation(
        "episode-trigger-rule-lambda-not-squared",
        "platoon_design/codesign/_episode.py",
        "[[lj**2 * I, lj**2 * s * I], [lj**2 * s * I, lj**2 * sigma * I - I]]",
        "[[lj * I, lj * s * I], [lj * s * I, lj * sigma * I - I]]",
        ("tests/codesign/test_episode_obstruction.py",),
        "issue 22: the aggregated rule ||e||^2 <= sigma*lambda^2*||delta+e||^2 written with "
        "lambda (a smaller error set for lambda > 1)",
    ),
    # issue 22: the single-mode screen of the episode σ search
    Mutation(
        "episode-screen-grid-path",
        "platoon_design/codesign/_episode_sigma.py",
        "        if i >= mid_i:\n            lo_i, lo_f = mid_i, mid_f",
        "        if i > mid_i:\n            lo_i, lo_f = mid_i, mid_f",
        ("tests/codesign/test_episode_certificate.py",),
        "issue 22: a grid index's σ replayed along another path than the plain bisection's",
    ),
    Mutation(
        "episode-screen-bound-drops-top",
        "platoon_design/codesign/_episode_sigma.py",
        "lo_i, hi_i = -1, ub  # largest index < ub",
        "lo_i, hi_i = -1, ub - 1  # largest index < ub",
        ("tests/codesign/test_episode_certificate.py",),
        "issue 22: the single-mode bound never reaches the grid's last point below sigma_max",
    ),
    Mutation(
        "episode-screen-no-zero-fallback",
        "platoon_design/codesign/_episode_sigma.py",
        "return at_zero() if found is None else found",
        "return found",
        ("tests/codesign/test_episode_certificate.py",),
        "issue 22: when the coupling binds below the grid's lower end, no σ = 0 certificate",
    ),
    Mutation(
        "episode-screen-fault-proves",
        "platoon_design/codesign/_episode_sigma.py",
        "    except SolverError:\n        return True\n    return out is not None",
        "    except SolverError:\n        return False\n    return out is not None",
        ("tests/codesign/test_episode_certificate.py",),
        "issue 22: a solver fault on a mode alone read as a proof that the joint fails",
    ),
    Mutation(
        "episode-cache-keeps-other-lambdas",
        "platoon_design/codesign/_episode_search.py",
        "ep = replace(ep_c, lambdas=lam_d, step_factor=math.nan, period_decay=math.nan)",
        "ep = ep_c",
        ("tests/codesign/test_episode_certificate.py",),
        "issue 22: an isospectral topology's cached certificate not rebuilt on its own λ",
    ),
    # issue 22: the episode route's lasting screen (finer lattice at σ*(K), lasting consensus)
    Mutation(
        "episode-lasting-credits-first-dip",
        "platoon_design/codesign/_episode_search.py",
        "b, ct = _attacked_run(tops[ti], K, max(setup.min_sigma, s_star), setup)",
        'b, ct = _attacked_run(tops[ti], K, max(setup.min_sigma, s_star), replace(setup, consensus_rule="first"))',
        ("tests/codesign/test_episode_lasting.py",),
        "issue 22: the lasting screen credits a first dip below 1e-2 as consensus",
    ),
    Mutation(
        "episode-lasting-filter-dropped",
        "platoon_design/codesign/_episode_search.py",
        'if _in_time({"attack": ct}, setup.max_ct):',
        "if True:",
        ("tests/codesign/test_episode_lasting.py",),
        "issue 22: the lasting screen orders every pair by broadcasts, in consensus or not",
    ),
    Mutation(
        "episode-lasting-levels-finest",
        "platoon_design/codesign/_episode_search.py",
        "fine.levels[:] = [max(2, -(-lev // LASTING_REFINE)) for lev in fine.levels]",
        "fine.levels[:] = [grid] * len(fine.levels)",
        ("tests/codesign/test_episode_lasting.py",),
        "issue 22: the finer lattice walked at its finest level only (a coarser grid's pick lost)",
    ),
    Mutation(
        "episode-lasting-walk-last-level-only",
        "platoon_design/codesign/_episode_search.py",
        "new = [j for j in f_keep if id(f_memo[j][0]) not in seen]",
        "new = [j for j in f_keep[-1:] if id(f_memo[j][0]) not in seen]",
        ("tests/codesign/test_episode_lasting.py",),
        "issue 22: only the finest level's lasting design joins the ranking",
    ),
    Mutation(
        "episode-one-step-despite-budget-limit",
        "platoon_design/codesign/_episode_search.py",
        "one_step_possible = budget_limit is None or setup.r_req is None or budget_limit > setup.r_req",
        "one_step_possible = True",
        ("tests/codesign/test_episode_lasting.py",),
        "issue 22: the one-step sigma search run for a pair whose spectral budget limit rules it out",
    ),
    Mutation(
        "episode-ranking-gate-every-run",
        "platoon_design/codesign/design.py",
        'runs = ("attack",) if consensus_runs == "attack" else None',
        "runs = None",
        ("tests/codesign/test_episode_lasting_design.py",),
        "issue 22: consensus_runs='attack' gates consensus on the run without attack too",
    ),
    Mutation(
        "episode-lasting-stage-by-default",
        "platoon_design/codesign/design.py",
        'if episode and objective == "min_broadcasts" and gains is None and consensus_runs == "attack":',
        'if episode and objective == "min_broadcasts" and gains is None:',
        ("tests/codesign/test_episode_lasting_design.py",),
        "issue 22: the default (consensus_runs='every') episode search runs the lasting screen",
    ),
    Mutation(
        "episode-lasting-stage-skipped",
        "platoon_design/codesign/design.py",
        'if episode and objective == "min_broadcasts" and gains is None and consensus_runs == "attack":',
        "if False:",
        ("tests/codesign/test_episode_lasting_design.py",),
        "issue 22: consensus_runs='attack' never reaches the finer lattice's lasting designs",
    ),
    # issue 21.4: certified gaps under attack — the window bound and the search from a state
    Mutation(
        "gap-window-tail-at-initial-level",
        "platoon_design/safety/_gap_windows.py",
        "best_tail = np.maximum(best_tail, math.sqrt(Vbar) * start[pmax] + val[pmax])",
        "best_tail = np.maximum(best_tail, math.sqrt(V0) * start[pmax] + val[pmax])",
        ("tests/safety/test_gap_windows.py",),
        "window bound: the last-K-steps windows start from V(0) instead of the level set V̄",
    ),
    Mutation(
        "gap-window-holds-two-attacks",
        "platoon_design/safety/_gap_windows.py",
        'min(_MAX_WINDOW, attack_class["min_gap"] + 1)',
        'min(_MAX_WINDOW, attack_class["min_gap"] + 30)',
        ("tests/safety/test_gap_windows.py",),
        "window bound: a window longer than g + 1 may hold two attacks it does not enumerate",
    ),
    Mutation(
        "gap-window-dwell-short-cap",
        "platoon_design/safety/_gap_windows.py",
        'min(_MAX_WINDOW, attack_class["min_gap"] + 1)',
        'min(_MAX_FREE_WINDOW, attack_class["min_gap"] + 1)',
        ("tests/safety/test_gaps_zoh.py",),
        "window bound: a dwell class capped at 32 steps (the ZOH co-design's gap is then 2.16×)",
    ),
    Mutation(
        "gap-window-loop-euler-input",
        "platoon_design/safety/gaps.py",
        "B = np.asarray(src.model.B, dtype=float)",
        "B = np.array([[0.0], [src.model.T]])",
        ("tests/safety/test_gaps_zoh.py",),
        "certified gaps: the window bound unrolls model (1)'s loop whatever the design's model",
    ),
    Mutation(
        "gap-window-early-attacks-dropped",
        "platoon_design/safety/_gap_windows.py",
        "early = p < pmax",
        "early = p < 0",
        ("tests/safety/test_gap_windows.py",),
        "window bound: the attacked prefixes shorter than K are left out",
    ),
    Mutation(
        "gap-window-no-trigger-error",
        "platoon_design/safety/_gap_windows.py",
        "out += kappa * R * np.sqrt",
        "out += 0.0 * kappa * R * np.sqrt",
        ("tests/safety/test_gap_windows.py",),
        "window bound: the trigger errors' term is dropped",
    ),
    Mutation(
        "gap-trigger-gain-linearised",
        "platoon_design/safety/_gap_windows.py",
        "else r / (1 - r)",
        "else r",
        ("tests/safety/test_gap_windows.py",),
        "window bound: ‖e‖ ≤ √σ‖H‖‖δ‖ (ignores that q̂ holds e too)",
    ),
    Mutation(
        "gap-bound-below-attained",
        "platoon_design/safety/gaps.py",
        "bounds = np.minimum(level_bounds, wb) * (1 + _ROUNDING)",
        "bounds = np.minimum(level_bounds, wb) * (1 - 1e-6)",
        ("tests/safety/test_gaps.py::test_paper_scenario_never_undercut_and_within_two",),
        "certified gaps: a bound 1e-6 below the attained worst (the search must undercut it)",
    ),
    Mutation(
        "gap-from-dict-trusts-trigger-gain",
        "platoon_design/safety/gaps.py",
        "and math.isclose(kappa, out.trigger_gain, rel_tol=1e-12)",
        "",
        ("tests/safety/test_gaps.py::test_json_round_trip_rechecks",),
        "certified gaps: from_dict accepts a stored κ the source design does not give",
    ),
    Mutation(
        "gap-search-uncovered-state",
        "platoon_design/safety/gap_search.py",
        "if v > V0 * (1 + 1e-9) + 1e-12:",
        "if False:",
        ("tests/safety/test_gaps_sumo.py::test_given_initial_state_must_be_covered",),
        "worst_case_gaps: an initial_state outside the certificate's level set is searched",
    ),
    Mutation(
        "gap-search-ignores-given-state",
        "platoon_design/safety/gap_search.py",
        "x0 = _given_initial_states(initial_state, masks.shape[0], P, V0, n, certificate.spacing)",
        "x0 = _worst_initial_states(masks, safe, att, P, V0, n, certificate.spacing)",
        (
            "tests/safety/test_gaps_sumo.py::test_a_design_the_bound_does_not_clear_collides_in_sumo",
        ),
        "worst_case_gaps: initial_state is ignored (the adversarial states are used)",
    ),
    Mutation(
        "gap-budget-windows-too-few",
        "platoon_design/safety/_gap_windows.py",
        "cap = math.floor(sb.zeta + sb.tau * m + 1e-9)",
        "cap = math.floor(sb.zeta + sb.tau * m + 1e-9) - 1",
        ("tests/safety/test_gap_windows.py",),
        "budget window bound: admissible windows left out of the enumeration",
    ),
    Mutation(
        "gap-budget-windows-attack-free",
        "platoon_design/safety/gaps.py",
        "masks = budget_masks(attack_class, T, K)",
        "masks = budget_masks(attack_class, T, K)[:1]",
        ("tests/safety/test_gaps.py::test_budget_windows_contain_the_single_attacks",),
        "budget window bound: only the attack-free window is taken",
    ),
    # 1. trigger certificate re-checks: decay factor 1 − α → 1 + α
    Mutation(
        "trigger-recheck-decay",
        "platoon_design/triggering/certificates.py",
        "sp, 1.0 - c.alpha, lams)",
        "sp, 1.0 + c.alpha, lams)",
        _TRIG,
        "recheck: decay factor 1 - alpha -> 1 + alpha (accepted a forged alpha = 0.5)",
    ),
    Mutation(
        "trigger-recheck-growth",
        "platoon_design/triggering/certificates.py",
        "sp, 1.0 + c.gamma, lams)",
        "sp, 1.0 + 1.5 * c.gamma, lams)",
        _TRIG,
        "recheck: growth factor 1 + gamma loosened to 1 + 1.5 gamma",
    ),
    Mutation(
        "modal-recheck-decay",
        "platoon_design/triggering/modal/recheck.py",
        'phases = [("decay", certificate.K, 1.0 - certificate.alpha, certificate.tau_decay)]',
        'phases = [("decay", certificate.K, 1.0 + certificate.alpha, certificate.tau_decay)]',
        _MODAL,
        "recheck_modal: decay factor 1 - alpha -> 1 + alpha",
    ),
    Mutation(
        "modal-finish-decay",
        "platoon_design/triggering/modal/certify.py",
        'blocks.numeric("nom", Pt, tau_d, s, 1.0 - a_rep)',
        'blocks.numeric("nom", Pt, tau_d, s, 1.0 + a_rep)',
        _MODAL,
        "certify_modal's numpy re-check of the solution: 1 - alpha -> 1 + alpha",
    ),
    Mutation(
        "modal-finish-growth",
        "platoon_design/triggering/modal/certify.py",
        'blocks.numeric("att", Pt, tau_g, s, 1.0 + g_rep)',
        'blocks.numeric("att", Pt, tau_g, s, 1.0 + 2 * g_rep)',
        _MODAL,
        "certify_modal's numpy re-check of the solution: 1 + gamma -> 1 + 2 gamma",
    ),
    # issue 20.2: n×n modal blocks (ZOH, lag, general models) in co_design and simulate_batch
    Mutation(
        "nstate-transfer-sign",
        "platoon_design/triggering/modal/_nstate.py",
        "G = lb * (eye - X)",
        "G = lb * (eye + X)",
        ("tests/codesign/test_codesign_models.py",),
        "closed form of the n×n blocks: G_λ = λ(I − X) -> λ(I + X)",
    ),
    Mutation(
        "nstate-rho-min",
        "platoon_design/triggering/modal/_nstate.py",
        "np.abs(np.linalg.eigvals(M)).max(axis=-1)",
        "np.abs(np.linalg.eigvals(M)).min(axis=-1)",
        (
            "tests/codesign/test_codesign_models.py::test_mode_sigma_limit_matches_a_brute_force_sweep",
        ),
        "spectral radius of the n×n blocks: largest -> smallest |eigenvalue|",
    ),
    Mutation(
        "nstate-recheck-worst-e",
        "platoon_design/triggering/modal/recheck.py",
        "/ (self.mu[None] + g[..., None])",
        "/ (self.mu[None] - g[..., None])",
        (
            "tests/codesign/test_codesign_models.py::test_certificate_holds_on_the_dense_closed_loop",
        ),
        "recheck_modal's worst-e search for n×n blocks: (G0 + gI)⁻¹ -> (G0 − gI)⁻¹",
    ),
    Mutation(
        "codesign-model-grid-attack-entry",
        "platoon_design/triggering/limits.py",
        "Kg[0, 1] = attack.attacked_gain(K[:1, :2])[0, 1]",
        "Kg[0, -1] = attack.attacked_gain(K[:1, :2])[0, 1]",
        (
            "tests/codesign/test_codesign_models.py::test_certificate_holds_on_the_dense_closed_loop",
        ),
        "the attack on a 1×n gain overwrites the last entry instead of k_v = K[0, 1]",
    ),
    Mutation(
        "batch-general-counts",
        "platoon_design/simulation/_batch_general.py",
        "counts[b] = r.triggers[1:].sum(axis=0)",
        "counts[b] = r.triggers.sum(axis=0)",
        ("tests/simulation/test_batch_models.py",),
        "simulate_batch (general models): broadcasts counted from t = 0",
    ),
    Mutation(
        "batch-general-envelope-factor",
        "platoon_design/simulation/_batch_general.py",
        "factors = np.where(aff, la, log_safe)",
        "factors = np.where(aff, log_safe, la)",
        ("tests/simulation/test_batch_models.py",),
        "simulate_batch (general models): envelope factors of safe and affected steps swapped",
    ),
    # 2. branch and bound pruning: > → >=
    Mutation(
        "bb-structure-size",
        "platoon_design/mitigation/_branch_bound.py",
        "if size[c] > ell:",
        "if size[c] >= ell:",
        _BB,
        "_structure_ok: a pinned component of exactly ell vehicles pruned",
    ),
    Mutation(
        "bb-structure-fragment",
        "platoon_design/mitigation/_branch_bound.py",
        "if sz + extra > ell:",
        "if sz + extra >= ell:",
        _BB,
        "_structure_ok: a fragment that just fits pruned",
    ),
    Mutation(
        "bb-structure-room",
        "platoon_design/mitigation/_branch_bound.py",
        "if need > cap_room:",
        "if need >= cap_room:",
        _BB,
        "_structure_ok: vehicles that exactly fill the room pruned",
    ),
    Mutation(
        "bb-structure-fragments",
        "platoon_design/mitigation/_branch_bound.py",
        "if future_pins == 0 and len(frags) > n - v:",
        "if future_pins == 0 and len(frags) >= n - v:",
        _BB,
        "_structure_ok: as many fragments as undecided vehicles pruned",
    ),
    # 3. the static rule ‖e‖² ≥ σ‖q̂‖² → >
    Mutation(
        "static-rule-engine",
        "platoon_design/simulation/_stepper.py",
        "return self.ne >= tmp",
        "return self.ne > tmp",
        _ENGINE,
        "numpy step of simulate (the kernel's fallback): never broadcasts from an equilibrium",
    ),
    Mutation(
        "static-rule-kernel",
        "platoon_design/simulation/_kernel_jit.py",
        "return ne >= tmp",
        "return ne > tmp",
        _ENGINE,
        "the compiled rule (numba) of simulate, and of simulate_batch's further rounds: >= -> >",
    ),
    # The batch's first-round ">= -> >" is an equivalent mutant since issue 23: the second
    # round always runs, tests the same sums with ">=" where nothing broadcast and the further
    # rounds reach the same set (498 kernel fingerprints identical with it); its second round:
    Mutation(
        "static-rule-kernel-batch",
        "platoon_design/simulation/_kernel_jit.py",
        "v = (~S[i, b]) & (ne[i, b] >= si * (a + d))",
        "v = S[i, b] & (ne[i, b] >= si * (a + d))",
        ("tests/simulation/test_kernel.py",),
        "the compiled step (numba) of simulate_batch, second round: new violators looked for "
        "among the broadcasters (the consistent decision stops after one round)",
    ),
    Mutation(
        "batch-long-row-restarts",
        "platoon_design/simulation/_kernel_jit.py",
        "        ap = zc if q == eptr[k, i] else sp\n",
        "        ap = zc\n",
        ("tests/simulation/test_kernel_rows.py",),
        "the batch's rows of more than three terms: each pass restarts the position sum from 0",
    ),
    Mutation(
        "batch-padding-not-zero",
        "platoon_design/simulation/_kernel.py",
        "    plen = np.maximum(3, -(-lens // 3) * 3)\n",
        "    plen = np.maximum(3, lens)\n",
        ("tests/simulation/test_kernel_rows.py",),
        "the batch's rows of H not padded to a multiple of three (a pass reads the next row)",
    ),
    Mutation(
        "batch-second-round-unreset",
        "platoon_design/simulation/_kernel_jit.py",
        "            X2p[i, b] = dp if v else xp\n",
        "            X2p[i, b] = xp\n",
        ("tests/simulation/test_kernel.py", "tests/simulation/test_kernel_rows.py"),
        "the batch's second round sums the broadcasters' old estimate (e not reset) in position",
    ),
    Mutation(
        "static-rule-general",
        "platoon_design/simulation/_general_step.py",
        "return ne >= tmp",
        "return ne > tmp",
        (
            "tests/simulation/test_static_rule_boundary.py",
            "tests/synthesis/test_general_simulation.py",
        ),
        "simulate_general (other models): the same rule, >= -> >",
    ),
    # 4. the gain certificate re-check
    Mutation(
        "gain-recheck-decay",
        "platoon_design/gains/stability.py",
        "m = lmi.min_eig((1 - decay_rate) * Pt - M.T @ Pt @ M) / nP",
        "m = lmi.min_eig((1 + decay_rate) * Pt - M.T @ Pt @ M) / nP",
        _GAIN,
        "verify_certificate: decay factor 1 - alpha -> 1 + alpha",
    ),
    Mutation(
        "gain-recheck-margin",
        "platoon_design/gains/stability.py",
        "tol = 1e-9 * min(1.0, max(decay_rate, 0.0) / RATIONAL_BELOW)",
        "tol = 1e-2 * min(1.0, max(decay_rate, 0.0) / RATIONAL_BELOW)",
        _GAIN,
        "verify_certificate: the rounding margin 1e-9 loosened to 1e-2",
    ),
    # 5. Lemma 1: 2/(T λmax) + T kp/2 → + T kp
    Mutation(
        "lemma1-upper",
        "platoon_design/gains/stability.py",
        "2.0 / (T * lam) + T * kp / 2.0, lam, T)",
        "2.0 / (T * lam) + T * kp, lam, T)",
        ("tests/test_synthesis.py",),
        "stability_region: Lemma 1's upper end with T kp instead of T kp / 2",
    ),
    Mutation(
        "lemma1-mitigation-target",
        "platoon_design/mitigation/mitigate.py",
        "d = kv - T * kp / 2.0",
        "d = kv - T * kp",
        ("tests/mitigation/test_mitigate.py",),
        "lemma1_lambda_max_target: the inverse of Lemma 1 with T kp instead of T kp / 2",
    ),
    # 6. tolerance episode certificates
    Mutation(
        "tolerance-valid-dwell",
        "platoon_design/tolerance/certificates.py",
        "return self.margin > MARGIN",
        "return self.margin > MARGIN - 0.5",
        _TOL,
        "EpisodeCertificate.valid (dwell): max mu < 1 loosened to max mu < 1.5",
    ),
    Mutation(
        "tolerance-valid-average",
        "platoon_design/tolerance/certificates.py",
        "return self.rate < -MARGIN",
        "return self.rate < 0.2",
        _TOL,
        "EpisodeCertificate.valid (average): rate < 0 loosened to rate < 0.2",
    ),
    Mutation(
        "tolerance-recheck-sprocedure",
        "platoon_design/tolerance/certificates.py",
        "mus[k] = min_mu(base, R0.T @ P[s] @ R0)",
        "mus[k] = min_mu(base, R0.T @ P[s] @ R0) / 1.5",
        _TOL,
        "recheck (sigma > 0): every contraction mu_e understated by 1.5",
    ),
    Mutation(
        "tolerance-recheck-sigma0",
        "platoon_design/tolerance/certificates.py",
        "mus[sel] = pnorm_sq(M[None], P[dst[sel]], P[src[sel]])",
        "mus[sel] = pnorm_sq(M[None], P[dst[sel]], P[src[sel]]) / 1.5",
        _TOL,
        "recheck (sigma = 0): the contraction of the S^l edges understated by 1.5",
    ),
    # 7. sweep resume identity
    Mutation(
        "sweep-key-by-position",
        "platoon_design/sweep/plan.py",
        "key = identity.task_key(task, params, inputs, r, s)",
        'key = identity.task_key(task, {"position": len(tasks)}, inputs, r, s)',
        _SWEEP,
        "tasks matched by their position in the given order, not by their parameters",
    ),
    Mutation(
        "sweep-key-without-inputs",
        "platoon_design/sweep/identity.py",
        '        "inputs": inputs,\n        "repeat": repeat,',
        '        "inputs": {},\n        "repeat": repeat,',
        _SWEEP,
        "input files identified by name only (their content left out of the key)",
    ),
    Mutation(
        "sweep-resume-no-identity-check",
        "platoon_design/sweep/store.py",
        "        if k is None:\n            raise identity.mismatch(",
        "        if False:\n            raise identity.mismatch(",
        _SWEEP,
        "resume accepts rows that are no task of this sweep",
    ),
    Mutation(
        "sweep-mismatch-skips-base-keys",
        "platoon_design/sweep/identity.py",
        "if canonical(now.get(k)) != canonical(was.get(k)):",
        "if False:",
        _SWEEP,
        "a refused resume no longer names a differing non-swept key",
    ),
    Mutation(
        "sweep-truncated-line-kept",
        "platoon_design/sweep/store.py",
        "    if valid < len(data):  # a torn row of this output (proven above): drop it",
        "    if False:",
        (*_SWEEP, "tests/sweep/test_sweep.py"),
        "a line cut short by a kill is not dropped before appending",
    ),
    Mutation(
        "sweep-duplicate-row-accepted",
        "platoon_design/sweep/store.py",
        "        if k in done:",
        "        if False:",
        ("tests/sweep/test_resume_duplicates.py", *_SWEEP),
        "a file holding one task twice is resumed",
    ),
    # 8. issue 23: single-line bugs that passed the whole suite
    Mutation(
        "codesign-max-budget-no-cover",
        "platoon_design/codesign/search.py",
        "if r_req is not None and not cert.budget > r_req:",
        "if False:",
        ("tests/codesign/test_codesign_requirements.py",),
        "co_design(objective='max_budget'): a design below the required budget is accepted",
    ),
    Mutation(
        "codesign-budget-limit-swapped",
        "platoon_design/codesign/search.py",
        "return 1.0 if g <= 0 else a / (a + g)",
        "return 1.0 if g <= 0 else g / (a + g)",
        ("tests/codesign/test_codesign_requirements.py",),
        "_budget_limit: the spectral budget limit computed as g/(a+g) instead of a/(a+g)",
    ),
    Mutation(
        "codesign-max-consensus-time-ignored",
        "platoon_design/codesign/rank.py",
        "key = (0 if _in_time(ct, setup.max_ct, runs) else 1, _mean(b))",
        "key = (0 if _in_time(ct, None, runs) else 1, _mean(b))",
        ("tests/codesign/test_codesign_requirements.py",),
        "co_design's max_consensus_time no longer ranks the designs in time first",
    ),
    Mutation(
        "block-decay-drops-imaginary",
        "platoon_design/gains/_closed_loop.py",
        "F = At[None] - lams[:, None, None] * BKt[None]",
        "F = At[None] - lams.real[:, None, None] * BKt[None]",
        ("tests/synthesis/test_block_decay_polygon.py",),
        "_block_decay: the imaginary part of a directed H's complex eigenvalues dropped",
    ),
    Mutation(
        "polygon-inscribed",
        "platoon_design/gains/_general_design.py",
        "return c + (r / math.cos(math.pi / m)) * np.exp(2j * math.pi * np.arange(m) / m)",
        "return c + r * np.exp(2j * math.pi * np.arange(m) / m)",
        ("tests/synthesis/test_block_decay_polygon.py",),
        "polygon_vertices (> 24 hull vertices): inscribed instead of circumscribed polygon",
    ),
    Mutation(
        "lifted-drops-current-error",
        "platoon_design/triggering/modal/lifted.py",
        "Qk = lj * (Xs[k] @ T_) + s_par * (lj * (Ys[k] + Ek) @ T_)",
        "Qk = lj * (Xs[k] @ T_) + s_par * (lj * Ys[k] @ T_)",
        ("tests/codesign/test_lifted_dense.py",),
        "lifted_sigma_limit: q-hat_k loses the current e_k term",
    ),
    # 7. this round's new code (issues 21, 23): a flipped comparison, a dropped term or cap
    Mutation(
        "brent-accepts-ties-differently",
        "platoon_design/_brent.py",
        "        if fu <= fx:",
        "        if fu < fx:",
        ("tests/test_brent.py",),
        "fminbound: a tie no longer moves the best point (not SciPy's method any more)",
    ),
    Mutation(
        "robustness-min-instead-of-max",
        "platoon_design/robustness.py",
        "r = np.maximum(reach[proper], sub[outside[proper]])",
        "r = np.minimum(reach[proper], sub[outside[proper]])",
        ("tests/topology/test_robustness.py",),
        "r_robustness: 'one of the two sets is r-reachable' read as 'both'",
    ),
    Mutation(
        "riccati-search-objective-drops-offdiagonal",
        "platoon_design/gains/synthesis.py",
        "mu = 0.5 * (m11 + c22) + math.hypot(0.5 * (m11 - c22), c12)",
        "mu = 0.5 * (m11 + c22) + math.hypot(0.5 * (m11 - c22), 0.5 * c12)",
        ("tests/synthesis/test_riccati_warm.py",),
        "the ξ search's scalar decay no longer the numpy decay (off-diagonal halved)",
    ),
    Mutation(
        "riccati-verify-sdp-tolerance",
        "platoon_design/gains/synthesis.py",
        'if not margins["sdp_vs_closed_form"] <= 1e-5:',
        'if not margins["sdp_vs_closed_form"] <= 1e5:',
        ("tests/synthesis/test_riccati_warm.py",),
        "verify='sdp' accepts an SDP answer that disagrees with the closed form",
    ),
    Mutation(
        "robustness-upper-bound-max-degree",
        "platoon_design/robustness.py",
        "upper = int(np.maximum(heard, heard_by.astype(np.int64)).min())",
        "upper = int(np.maximum(heard, heard_by.astype(np.int64)).max())",
        ("tests/mitigation/test_search_robustness.py",),
        "robustness_bounds: the upper bound from the largest degree instead of the smallest",
    ),
    Mutation(
        "search-min-degree-overprunes",
        "platoon_design/mitigation/_branch_bound.py",
        "if np.any(self.deg[: v + 1] + fut < self.min_degree):",
        "if np.any(self.deg[: v + 1] + fut <= self.min_degree):",
        ("tests/mitigation/test_search_robustness.py",),
        "min_robustness search: the degree prune drops nodes that can still reach the degree",
    ),
    Mutation(
        "search-robust-accept-off-by-one",
        "platoon_design/mitigation/_robust.py",
        "return r_robustness(topo) >= min_r",
        "return r_robustness(topo) >= min_r - 1",
        ("tests/mitigation/test_search_robustness.py",),
        "min_robustness search: a topology one short of the required r is accepted",
    ),
    Mutation(
        "gain-recheck-exact-ignored",
        "platoon_design/gains/stability.py",
        "failed = decay_rate > true * (1 + 1e-9)",
        "failed = m < -tol",
        ("tests/synthesis/test_tiny_rate_recheck.py",),
        "verify_certificate at a tiny rate: the exact rational check computed and not acted on",
    ),
    Mutation(
        "riccati-rational-decay-never-used",
        "platoon_design/gains/synthesis.py",
        "    if decay < _RATIONAL_BELOW:",
        "    if decay < 0.0:",
        ("tests/synthesis/test_riccati_warm.py::test_a_long_platoon_reports_the_exact_decay",),
        "a long platoon's decay from the floating-point 1 - mu (over-stated by 3e-6 at N = 1e5)",
    ),
    Mutation(
        "lmi-large-n-congruence-dropped",
        "platoon_design/gains/_paper_lmi.py",
        "cs = (1.0 / math.sqrt(lams[0]), 1.0)",
        "cs = (1.0, 1.0)",
        (
            "tests/synthesis/test_riccati_warm.py::test_lmi_design_of_a_long_platoon_is_certified_exactly",
        ),
        "the large-N LMI without the per-end congruence (the SolverError of N >= 5e4 returns)",
    ),
    Mutation(
        "initial-state-spread-uncapped",
        "platoon_design/simulation/initial.py",
        "s = min(sp_, 0.5 * (spacing - gap))",
        "s = sp_",
        ("tests/simulation/test_initial_order.py",),
        "random_initial_state: the spread no longer keeps vehicles in order",
    ),
    Mutation(
        "string-response-drops-coupling",
        "platoon_design/safety/_freq.py",
        'rhs = rhs + np.einsum("ajb,fjb->fa", Av[i][:, js, :], X[:, js])',
        "rhs = rhs",
        ("tests/safety/test_analysis.py",),
        "block forward substitution: a vehicle no longer hears the vehicles ahead of it",
    ),
    Mutation(
        "string-noise-floor-lost",
        "platoon_design/safety/_freq.py",
        "NOISE = 1e-10",
        "NOISE = 1e-30",
        ("tests/safety/test_analysis.py",),
        "rounding of a structurally zero spacing error read as a real (infinite) link gain",
    ),
    Mutation(
        "block-decay-drops-coupling",
        "platoon_design/safety/_bounds.py",
        "vals = A[r, c] * np.power(float(weight), (pos[r] - pos[c]).astype(float))",
        "vals = A[r, c] * (pos[r] == pos[c])",
        ("tests/safety/test_block_decay.py",),
        "structured decay check: the couplings to the vehicles ahead left out of the decrease",
    ),
    Mutation(
        "block-decay-dropped-entries-unaccounted",
        "platoon_design/safety/_bounds.py",
        "return 0.5 * (M + M.T), 2.0 * (norm + dropped) * dropped",
        "return 0.5 * (M + M.T), 0.0",
        ("tests/safety/test_block_decay.py",),
        "structured decay check: the far couplings dropped without widening the margin",
    ),
    Mutation(
        "chain-bound-one-source-vehicle",
        "platoon_design/safety/_chain_bounds.py",
        "beta = np.sqrt(np.cumsum(np.maximum(g1, t1**2)) + np.maximum(gs, ts**2))",
        "beta = np.sqrt(np.maximum(g1, t1**2) + np.maximum(gs, ts**2))",
        ("tests/safety/test_chain_bounds.py",),
        "structured input bound: only the follower's own initial error, not those ahead of it",
    ),
    Mutation(
        "chain-bound-no-tail",
        "platoon_design/safety/_chain_bounds.py",
        "            tb = tb / (1.0 - rate)\n",
        "            tb = 0.0 * tb\n",
        ("tests/safety/test_chain_bounds.py",),
        "structured input bound: the tail of the impulse response after K steps dropped",
    ),
    Mutation(
        "chain-bound-upstream-weights",
        "platoon_design/safety/_chain_bounds.py",
        "    return acc - 2.0 * b * log_w\n",
        "    return acc\n",
        ("tests/safety/test_chain_bounds.py",),
        "structured input bound: the tail's weight^-2i conversion of the upstream states lost",
    ),
    Mutation(
        "block-decay-shared-states-unchecked",
        "platoon_design/safety/_bounds.py",
        "    if m == k:\n        return True\n",
        "    if True:\n        return True\n",
        ("tests/safety/test_block_decay.py",),
        "structured decay check: the Schur complement of the shared (leader) states skipped",
    ),
    Mutation(
        "string-l1-sparse-transposed",
        "platoon_design/safety/_freq.py",
        "                x = As @ x\n",
        "                x = As.T @ x\n",
        ("tests/safety/test_impulse_sparse.py",),
        "sparse impulse sums of a long string propagated with Aᵀ instead of A",
    ),
    Mutation(
        "string-link-certificate-wrong-reference",
        "platoon_design/safety/analysis.py",
        "        F2 = np.r_[np.zeros(sub.n_states), 1.0]\n        what = (",
        "        F2 = np.r_[sub.C[0], 0.0]\n        what = (",
        (
            "tests/safety/test_synthesis.py::test_default_worst_link_certificate_on_feedforward_designs",
        ),
        "PF link certificate: U_1 bounded against e_1 instead of the leader's w",
    ),
    Mutation(
        "string-cumulative-policy-own-speed",
        "platoon_design/safety/_loop.py",
        'W = H @ np.tril(np.ones((N, N))) if spacing == "cumulative" else np.diag(g)',
        "W = np.diag(g)",
        ("tests/safety/test_analysis.py::test_error_system_matches_absolute_simulation",),
        "cumulative spacing: the desired gap to the leader uses the follower's own speed",
    ),
    Mutation(
        "string-leader-prediction-drops-held-input",
        "platoon_design/safety/_loop.py",
        "coef[-1] = np.sum(pw[:-1], axis=0) if d > 1 else 0.0",
        "coef[-1] = -pw[-1]",
        ("tests/safety/test_analysis.py::test_error_system_matches_absolute_simulation",),
        "pinned follower predicts the delayed leader without its received input",
    ),
    Mutation(
        "string-input-bound-sparse-untransposed",
        "platoon_design/safety/_bounds.py",
        "        At = sparse.csr_matrix(At)",
        "        At = sparse.csr_matrix(A)",
        (
            "tests/safety/test_synthesis.py::"
            "test_input_bound_of_a_long_string_matches_the_impulse_sum_and_free_peak",
        ),
        "the input bound's sparse branch propagates c_i A^t with A instead of Aᵀ",
    ),
    Mutation(
        "netcache-key-ignores-length",
        "platoon_design/sumo/scenario.py",
        "digest = _netcache.key(nodes_text, edges_text,",
        "digest = _netcache.key(edges_text,",
        ("tests/sumo/test_netcache.py",),
        "SUMO network cache: a road of another length reuses the wrong network",
    ),
    Mutation(
        "netcache-trusts-damaged-entry",
        "platoon_design/sumo/_netcache.py",
        "    if not _complete(target):  # a damaged entry: removed, and the run builds its own\n"
        "        _unlink(entry)\n        return False\n",
        "",
        ("tests/sumo/test_netcache.py",),
        "SUMO network cache: a torn entry is copied into the run",
    ),
    Mutation(
        "netcache-evicts-newest",
        "platoon_design/sumo/_netcache.py",
        "entries.sort(reverse=True)",
        "entries.sort()",
        ("tests/sumo/test_netcache.py",),
        "SUMO network cache: eviction removes the most recently used networks",
    ),
    Mutation(
        "netcache-trusts-shared-folder",
        "platoon_design/sumo/_netcache.py",
        "st.st_mode & 0o022",
        "st.st_mode & 0",
        ("tests/sumo/test_netcache.py",),
        "SUMO network cache: a folder others can write to is trusted",
    ),
    Mutation(
        "speed-clamp-ignores-applied",
        "platoon_design/sumo/result.py",
        "out = (asked < -tol_v) & (acc > a_hat + tol_a)",
        "out = asked < -tol_v",
        ("tests/sumo/test_speed_clamp.py",),
        "speed_clamped: a negative commanded speed read as a clamp without looking at SUMO",
    ),
    Mutation(
        "speed-clamp-no-engine-floor",
        "platoon_design/sumo/result.py",
        "asked = np.minimum(v + T * U, v + T * a_hat)",
        "asked = v + T * U",
        ("tests/sumo/test_speed_clamp.py",),
        "speed_clamped: the lag engine's output floored at 0 is missed",
    ),
    Mutation(
        "speed-clamp-engine-forgets",
        "platoon_design/sumo/result.py",
        "prev = np.vstack([np.zeros((1, U.shape[1])), acc[:-1]])",
        "prev = np.zeros_like(U)",
        ("tests/sumo/test_speed_clamp.py",),
        "speed_clamped: the lag engine's state (last applied acceleration) dropped",
    ),
    Mutation(
        "fleet-drops-leader-coupling",
        "platoon_design/simulation/_general_step.py",
        'self.D = np.einsum("nij,nj->ni", self.Af, self.D) + BU + lead',
        'self.D = np.einsum("nij,nj->ni", self.Af, self.D) + BU',
        ("tests/simulation/test_fleet.py",),
        "per-vehicle models: (A_i - A_0) x_0 dropped (the leader's lag read as the follower's)",
    ),
    Mutation(
        "fleet-estimates-with-leader-model",
        "platoon_design/simulation/_general_step.py",
        'self.E = np.einsum("nij,nj->ni", self.Af, self.E) - BU',
        "self.E = self.E @ self.A.T - BU",
        ("tests/simulation/test_fleet.py",),
        "per-vehicle models: receivers predict a broadcast with the leader's model",
    ),
    Mutation(
        "acceleration-feedforward-relative",
        "platoon_design/simulation/_general_step.py",
        "now = np.concatenate([[a0], self.D[:-1, 2] + a0])",
        "now = np.concatenate([[a0], self.D[:-1, 2]])",
        ("tests/simulation/test_fleet.py",),
        "the predecessor's acceleration fed forward relative to the leader's",
    ),
    Mutation(
        "acceleration-feedforward-undelayed",
        "platoon_design/simulation/_general_step.py",
        "out = self._a_hist[d - 1].copy()",
        "out = now.copy()",
        ("tests/simulation/test_fleet.py",),
        "the communication delay of the acceleration feed-forward lost",
    ),
    Mutation(
        "sumo-one-vtype-for-a-fleet",
        "platoon_design/sumo/_vtypes.py",
        "shared = all(np.ndim(p) == 0 for p in params)",
        "shared = True",
        ("tests/sumo/test_sumo_fleet.py",),
        "every SUMO vehicle gets the leader's vType",
    ),
    Mutation(
        "sumo-vtype-readback-skipped",
        "platoon_design/sumo/_plants.py",
        "            if self.expect is not None:\n                self._check_types()",
        "            if False:\n                self._check_types()",
        ("tests/sumo/test_sumo_fleet.py",),
        "SUMO's vehicle types no longer checked against what was written",
    ),
    Mutation(
        "sumo-gap-own-length",
        "platoon_design/sumo/_loop.py",
        "else fleet.length[:-1]",
        "else fleet.length[1:]",
        ("tests/sumo/test_sumo_fleet.py",),
        "a follower's bumper gap measured with its own length, not the vehicle's ahead",
    ),
    # issue 20.2 (D1): triggering and attack tolerance on directed topologies
    Mutation(
        "trigger-decrease-block-drops-trigger-set",
        "platoon_design/triggering/sprocedure.py",
        'a22 = c["s2"] * (Fe.T @ V @ Fe) + c["wqs2"] * GG - Ee',
        'a22 = c["s2"] * (Fe.T @ V @ Fe) + c["wqs2"] * GG',
        (
            "tests/triggering/test_directed_acceptance.py",
            "tests/triggering/test_chain_certificate.py",
        ),
        "the shared S-procedure block without the trigger set's multiplier term −Ee (directed and chain LMIs)",
    ),
    Mutation(
        "trigger-directed-unweighted",
        "platoon_design/triggering/sprocedure.py",
        'Hb = self.graph["H"][None]',
        "Hb = top.H[None]",
        ("tests/triggering/test_directed_acceptance.py",),
        "a directed H certified with I ⊗ P while the design reports the graph weighting Π ⊗ P",
    ),
    Mutation(
        "trigger-directed-weight-sign",
        "platoon_design/triggering/_graph_weight.py",
        "lag = np.where(H != 0, pos[:, None] - pos[None, :], 0.0)",
        "lag = np.where(H != 0, pos[None, :] - pos[:, None], 0.0)",
        ("tests/triggering/test_directed_acceptance.py",),
        "the scaled H̃ = S⁻¹HS instead of SHS⁻¹: the coupling grows down the chain",
    ),
    Mutation(
        "trigger-cyclic-weight-not-posdef",
        "platoon_design/triggering/_graph_weight.py",
        "            C = np.linalg.cholesky(Pi).T\n",
        "            w, V = np.linalg.eigh(Pi)\n            C = (V * np.sqrt(np.abs(w))).T\n",
        ("tests/triggering/test_cyclic_weighting.py::test_forged_weighting_and_P_are_refused",),
        "a graph weighting Π that is not positive definite accepted (factored as |Π|)",
    ),
    Mutation(
        "modal-decay-grid-below-ulp",
        "platoon_design/triggering/modal/frequency.py",
        "    width = np.maximum((1.0 - lo0) * 2.0**-_DECAY_STEPS, _MIN_WIDTH)\n",
        "    width = (1.0 - lo0) * 2.0**-_DECAY_STEPS\n",
        ("tests/codesign/test_frequency_fast.py",),
        "the decay-limit root search loops for ever on a mode within 2^34 ulps of the pole",
    ),
    Mutation(
        "modal-sigma-descent-moving-floor",
        "platoon_design/triggering/modal/search.py",
        "        while best is c0 and sig > floor:\n",
        "        while best is c0 and sig > hi * _DESCENT_FLOOR:\n",
        ("tests/codesign/test_sigma_descent.py",),
        "the sigma descent's floor moves with the bracket: the search runs to the underflow of sigma",
    ),
    Mutation(
        "modal-decay-backoff-overshoot",
        "platoon_design/triggering/modal/certify.py",
        "        back = min(4 * back, _BACKOFF_MAX)  # never past half the limit (never α ≤ 0)\n",
        "        back *= 4\n",
        ("tests/codesign/test_sigma_descent.py",),
        "the decay back-off steps past half the limit, to a negative rate",
    ),
    Mutation(
        "modal-tau-d-unscaled",
        "platoon_design/triggering/modal/blocks.py",
        "        Pt = Pt / tau_d\n",
        "        Pt = Pt\n",
        ("tests/codesign/test_modal_long.py",),
        "the free safe-step multiplier is read as tau_d = 1 without rescaling P",
    ),
    Mutation(
        "modal-no-free-form",
        "platoon_design/triggering/modal/blocks.py",
        "            if sol is not None or free is False or not self.positive:\n",
        "            if True:\n",
        ("tests/codesign/test_modal_long.py",),
        "the free-multiplier form is never tried: long platoons get sigma = 0",
    ),
    Mutation(
        "modal-growth-no-backoff",
        "platoon_design/triggering/modal/certify.py",
        "        for back in (1e-3, 1e-2, 0.1, 0.5) if alpha_req is None else (None,):\n",
        "        for back in (1e-3,) if alpha_req is None else (None,):\n",
        ("tests/codesign/test_modal_long.py",),
        "the joint decay-growth LMI is tried only 1e-3 below the decay-only rate",
    ),
    Mutation(
        "trigger-edge-backoff-unchecked",
        "platoon_design/triggering/certificates.py",
        "        except (InfeasibleDesignError, SolverError) as exc:  # CertificateSearchError included\n"
        "            first = first or exc\n"
        "            continue\n",
        "        except (InfeasibleDesignError, SolverError) as exc:  # CertificateSearchError included\n"
        "            first = first or exc\n"
        "            if s == 0.0:\n"
        "                return Certificate.__new__(Certificate)\n"
        "            continue\n",
        ("tests/triggering/test_long_undirected.py",),
        "the edge back-off returns an unchecked certificate when sigma = 0 fails too",
    ),
    Mutation(
        "trigger-edge-backoff-silent",
        "platoon_design/triggering/certificates.py",
        '            search.stats["edge_backoff"] = (sigma, s)\n',
        "            pass\n",
        ("tests/triggering/test_long_undirected.py",),
        "sigma lowered below the search's edge without saying so in solver_stats.status",
    ),
    Mutation(
        "trigger-cyclic-weight-schur",
        "platoon_design/triggering/_graph_weight.py",
        "else _cycle_weight(gd)\n",
        "else None\n",
        ("tests/triggering/test_cyclic_weighting.py",),
        "a digraph with a cycle back on the gain design's Schur Π (cond 1e4-1e13): no certificate",
    ),
    Mutation(
        "trigger-cyclic-weight-block-pattern-dropped",
        "platoon_design/triggering/_graph_weight.py",
        "    X = _weight_sdp(J, P, a0, same)\n",
        "    X = _weight_sdp(J, P, a0, None)\n",
        (
            "tests/triggering/test_cyclic_weighting.py::"
            "test_weighting_keeps_the_components_apart_when_well_conditioned",
        ),
        "a dense Π where the components' block-diagonal one is well conditioned: the LMI loses "
        "the sparsity of H (seed 1007 x Euler: 17 s -> a 60 s timeout)",
    ),
    Mutation(
        "trigger-cyclic-weight-key-ignores-gain",
        "platoon_design/triggering/_graph_weight.py",
        "for X in (gd.topology.H, gd.model.A, gd.model.B, gd.K, gd.P):",
        "for X in (gd.topology.H, gd.model.A, gd.model.B):",
        (
            "tests/triggering/test_cyclic_weighting.py::"
            "test_weighting_is_reproducible_and_keyed_on_the_gain",
        ),
        "the cached Π of one gain reused for another gain on the same digraph (a certificate "
        "whose re-check in a fresh process rebuilds a different Π)",
    ),
    Mutation(
        "tolerance-directed-modal",
        "platoon_design/tolerance/_context.py",
        'method = "modal" if mask.all() and not directed else "full"',
        'method = "modal" if mask.all() else "full"',
        ("tests/tolerance/test_directed_tolerance.py",),
        "a directed H analysed in the modal form (float eigenvalues of a non-normal H)",
    ),
    # issue 20.2 / 22.3 (T1): attack_tolerance on n-state models, the direct Clarabel route
    Mutation(
        "tolerance-nstate-trigger-rows",
        "platoon_design/tolerance/certificates.py",
        "rows = [np.arange(nx * i, nx * i + nx) for i in range(n)]",
        "rows = [np.arange(nx * i, nx * i + 2) for i in range(n)]",
        (
            "tests/tolerance/test_models.py::"
            "test_triggered_certificate_holds_on_the_dense_lifted_loop",
        ),
        "the per-vehicle trigger rule of an n-state vehicle over its first 2 states only",
    ),
    Mutation(
        "tolerance-nstate-spectral-radius",
        "platoon_design/tolerance/_loops.py",
        "    if M.shape[-1] == 2:\n        tr = M[..., 0, 0] + M[..., 1, 1]",
        "    if M.shape[-1] >= 2:\n        tr = M[..., 0, 0] + M[..., 1, 1]",
        (
            "tests/tolerance/test_models.py::"
            "test_worst_case_search_scores_n_state_words_by_their_true_spectral_radius",
        ),
        "the worst-case search's spectral radius of an n×n map from its first 2×2 block",
    ),
    Mutation(
        "tolerance-clarabel-factors-dropped",
        "platoon_design/tolerance/_clarabel.py",
        "*((r, c, factors[e] * v) for r, c, v, e in self.scaled)",
        "*((r, c, v) for r, c, v, e in self.scaled)",
        ("tests/tolerance/test_clarabel_route.py",),
        "the direct Clarabel route ignores the edge factors c_e (every edge asks mu <= 1)",
    ),
    Mutation(
        "tolerance-one-step-closed-form",
        "platoon_design/tolerance/one_step.py",
        "y12 = (b + x * d - x * y11) / e",
        "y12 = (b + x * d) / e",
        ("tests/tolerance/test_clarabel_route.py",),
        "the closed-form one-step contraction with an entry of L^T M L^-T dropped",
    ),
    # issue 20.2 (D4): the N-independent chain certificate of a predecessor string
    Mutation(
        "chain-string-previous-vehicle-dropped",
        "platoon_design/triggering/chain.py",
        "diagb[:-1] += aa[1:]",
        "diagb[:-1] += 0.0 * aa[1:]",
        ("tests/triggering/test_chain_certificate.py",),
        "the banded string matrix forgets that x_i is also the predecessor of follower i + 1",
    ),
    Mutation(
        "chain-string-coupling-transposed",
        "platoon_design/triggering/chain.py",
        "band[(Ro - Co).ravel(), Co.ravel()] = ba[1:].ravel()",
        "band[(Ro - Co).ravel(), Co.ravel()] = np.swapaxes(ba[1:], 1, 2).ravel()",
        ("tests/triggering/test_chain_certificate.py",),
        "the coupling block (i, i-1) of the banded string matrix stored transposed",
    ),
    Mutation(
        "chain-recheck-growth-lenient",
        "platoon_design/triggering/chain.py",
        "c.multipliers_growth, c.sigma, 1.0 + c.gamma, gains=gains",
        "c.multipliers_growth, c.sigma, 2.0 + c.gamma, gains=gains",
        ("tests/triggering/test_chain_certificate.py",),
        "the banded re-check of a stored growth rate checks a larger rate than the claimed one",
    ),
    # 9. issue 22.2-22.3: the vectorised frequency limits, the nested gain search, the hold
    Mutation(
        "freq-decay-infeasible-grid-point",
        "platoon_design/triggering/modal/frequency.py",
        "g1[inside], g1[inside] + width[inside])",
        "g1[inside], g1[inside])",
        ("tests/codesign/test_frequency_fast.py",),
        "the decay limit returns the grid point above lo even when it fails the predicate",
    ),
    Mutation(
        "freq-cache-brackets-swapped",
        "platoon_design/triggering/modal/frequency.py",
        'for sel, end in ((~feas, "lo"), (feas, "hi")):',
        'for sel, end in ((feas, "lo"), (~feas, "hi")):',
        ("tests/codesign/test_frequency_fast.py",),
        "cached evaluations start the bracket on the wrong sides (answers depend on history)",
    ),
    Mutation(
        "codesign-coarse-levels-skipped",
        "platoon_design/codesign/search.py",
        "    for lev in sorted(set(levels)):",
        "    for lev in sorted(set(levels))[-1:]:",
        (
            "tests/codesign/test_codesign_search.py::test_certify_pool_keeps_what_every_coarser_grid_certifies",
        ),
        "only the finest level certified: a finer grid may lose the coarser grid's winner",
    ),
    Mutation(
        "codesign-grid-not-nested",
        "platoon_design/codesign/search.py",
        "    f = _positions(grid, closed=False)",
        "    f = np.linspace(0.0, 1.0, grid + 2)[1:-1]",
        ("tests/codesign/test_hangs.py::test_vectorised_gain_grid_is_the_window_of_lemma_1",),
        "k_v fractions of the former uniform grid: a finer grid misses a coarser one's points",
    ),
    Mutation(
        "codesign-hold-ignored",
        "platoon_design/codesign/rank.py",
        "model=model, hold=setup.hold,",
        "model=model,",
        ("tests/codesign/test_codesign_search.py::test_the_hold_is_a_design_input",),
        "the ranking simulations run the predictor hold whatever co_design(hold=) says",
    ),
    Mutation(
        "cyclic-schur-never-kept",
        "platoon_design/triggering/_graph_weight.py",
        "matrix = None if np.linalg.cond(schur) <= _SCHUR_KEEP_COND else _cycle_weight(gd)",
        "matrix = _cycle_weight(gd)",
        ("tests/triggering/test_cyclic_weighting.py",),
        "issue 20: the well-conditioned Schur weighting is replaced by the SDP's (lower rates)",
    ),
    Mutation(
        "cyclic-best-always-sdp",
        "platoon_design/triggering/_graph_weight.py",
        "    return tuple(out)\n",
        '    return ("sdp",) if sdp else tuple(out)\n',
        ("tests/triggering/test_cyclic_best.py",),
        "issue 20: a digraph with a cycle always certifies with the SDP Π (seed 1010 x lag: the "
        "Schur Π certifies more)",
    ),
    Mutation(
        "cyclic-best-always-schur",
        "platoon_design/triggering/_graph_weight.py",
        "    return tuple(out)\n",
        '    return ("schur",)\n',
        ("tests/triggering/test_cyclic_best.py",),
        "issue 20: a digraph with a cycle always certifies with the Schur Π (seed 1019 x ZOH: "
        "the SDP Π certifies more)",
    ),
    Mutation(
        "cyclic-best-keeps-the-worse",
        "platoon_design/triggering/certificates.py",
        "return c.alpha > b.alpha",
        "return c.alpha < b.alpha",
        ("tests/triggering/test_cyclic_best.py",),
        "issue 20: of the two weightings' certificates the smaller alpha is kept",
    ),
    Mutation(
        "cyclic-best-second-never-tried",
        "platoon_design/triggering/certificates.py",
        'return s is None or (search._ok(s) and s["rates"][0] >= a)',
        "return False",
        ("tests/triggering/test_cyclic_best.py",),
        "issue 20: the pre-check skips the other weighting always (only the default one certifies)",
    ),
    Mutation(
        "cyclic-recheck-ignores-weighting-label",
        "platoon_design/triggering/certificates.py",
        "graph_choice=c.graph_weighting,",
        "graph_choice=None,",
        ("tests/triggering/test_cyclic_best.py",),
        "issue 20: the re-check rebuilds the default Π, not the one the certificate names",
    ),
    Mutation(
        "cyclic-barrier-stops-at-first-positive-margin",
        "platoon_design/_barrier.py",
        "rel_gap is not None and width <= rel_gap * abs(t) and",
        "rel_gap is not None and",
        ("tests/triggering/test_cyclic_best.py",),
        "the barrier method returns the first point with a positive margin (far from the "
        "optimum: smaller certified rates)",
    ),
    Mutation(
        "codesign-consensus-first-dip",
        "platoon_design/codesign/rank.py",
        "t.append(float(r.consensus_time(rule=setup.consensus_rule)))",
        "t.append(float(r.consensus_time()))",
        ("tests/codesign/test_codesign_requirements.py",),
        "issue 22: the per-scenario ranking credits the first dip below 1e-2 as consensus",
    ),
    Mutation(
        "codesign-batched-consensus-first-dip",
        "platoon_design/codesign/rank.py",
        'r.consensus_stays if setup.consensus_rule == "stays" else r.consensus_first',
        "r.consensus_first",
        ("tests/codesign/test_codesign_requirements.py",),
        "issue 22: the batched ranking credits the first dip below 1e-2 as consensus",
    ),
    # issue 22 (F2): the N = 20 range 3 design with lasting consensus
    Mutation(
        "consensus-stays-credits-last-bad-step",
        "platoon_design/simulation/result.py",
        "stays = np.where(all_below, 0, last_bad + 1).astype(float)",
        "stays = np.where(all_below, 0, last_bad).astype(float)",
        ("tests/codesign/test_episode_consensus_n20.py",),
        "issue 22: the 'stays' consensus time starts at the last step above the tolerance",
    ),
    Mutation(
        "episode-dwell-gap-one-short",
        "platoon_design/codesign/_episode.py",
        "edges += [(S(k), S(k + 1), False) for k in range(1, g - 1)]\n    if g > 1:\n"
        "        edges.append((S(g - 1), R, False))",
        "edges += [(S(k), S(k + 1), False) for k in range(1, g - 2)]\n    if g > 1:\n"
        "        edges.append((S(g - 2), R, False))",
        ("tests/codesign/test_episode_consensus_n20.py",),
        "issue 22: the dwell automaton's safe chain one step short (the class D(a, g - 1))",
    ),
    Mutation(
        "modal-direct-sigma0-bound-sign",
        "platoon_design/triggering/modal/_direct.py",
        "b_modes[:, :d_p] = -svI_p  # P̃_j − I ⪰ 0 (σ = 0, free form)",
        "b_modes[:, :d_p] = svI_p  # P̃_j − I ⪰ 0 (σ = 0, free form)",
        ("tests/codesign/test_modal_direct.py",),
        "the direct Clarabel data of P_j >= I (sigma = 0) written as P_j >= -I",
    ),
    Mutation(
        "modal-direct-tau-column-dropped",
        "platoon_design/triggering/modal/_direct.py",
        'C_.append(np.full(n * d_lmi, 1 if ph == "nom" else self.col_tau_g, dtype=int))',
        "C_.append(np.full(n * d_lmi, 0, dtype=int))",
        ("tests/codesign/test_modal_direct.py",),
        "the multipliers' columns of the direct data (tau_g; tau_d of the free form) added to t's",
    ),
    Mutation(
        "heterogeneous-controller-feeds-command",
        "platoon_design/safety/heterogeneous.py",
        '"feedforward": "predecessor_acceleration",',
        '"feedforward": "predecessor",',
        (
            "tests/safety/test_heterogeneous.py::test_the_design_brakes_a_sampled_string_in_simulate",
        ),
        "the design's controller run with the command feed-forward, not the acceleration",
    ),
    Mutation(
        "heterogeneous-fleet-accepts-any-lag",
        "platoon_design/safety/heterogeneous.py",
        "out = ~((taus >= self.tau_lo) & (taus <= self.tau_hi))",
        "out = np.zeros(taus.shape, dtype=bool)",
        (
            "tests/safety/test_heterogeneous.py::test_the_design_brakes_a_sampled_string_in_simulate",
        ),
        "a fleet with lags outside the certified interval accepted",
    ),
    Mutation(
        "batch-range-offset",
        "platoon_design/simulation/_kernel_jit.py",
        "        lo = k * chunk\n",
        "        lo = (k - first) * chunk\n",
        ("tests/simulation/test_kernel_threads.py",),
        "the batch kernel's chunk ranges: a range starting at chunk k > 0 writes chunk 0's columns",
    ),
    Mutation(
        "batch-threads-skip-first-range",
        "platoon_design/simulation/_kernel.py",
        "part(bounds[0], bounds[1])",
        "part(0, 0)",
        ("tests/simulation/test_kernel_threads.py",),
        "the batch on threads: the calling thread's own range of chunks is never run",
    ),
    Mutation(
        "directed-codesign-growth-with-nominal-gain",
        "platoon_design/codesign/directed.py",
        "Ka = np.where(mask[:, None, None], _attacked_gain(attack, K)[None], Kn)",
        "Ka = Kn",
        ("tests/codesign/test_codesign_directed.py",),
        "the dense re-check of a directed co-design checks the growth with the nominal gain",
    ),
    Mutation(
        "directed-codesign-trigger-term-sign",
        "platoon_design/codesign/directed.py",
        "M[N * nx :, N * nx :] -= np.kron(np.diag(kap), np.eye(nx))",
        "M[N * nx :, N * nx :] += np.kron(np.diag(kap), np.eye(nx))",
        ("tests/codesign/test_codesign_directed.py",),
        "the S-procedure's -|e_i|^2 term enters with the wrong sign (the trigger set grows)",
    ),
    Mutation(
        "directed-codesign-recheck-tolerance",
        "platoon_design/codesign/directed.py",
        "_RECHECK_TOL = 0.0",
        "_RECHECK_TOL = 1.0",
        ("tests/codesign/test_codesign_directed.py",),
        "the dense re-check accepts any LMI (a forged rate is returned)",
    ),
    Mutation(
        "directed-codesign-weighting-transposed",
        "platoon_design/codesign/directed.py",
        "np.exp(np.clip(logc[:, None] - logc[None, :], -700, 700))",
        "np.exp(np.clip(logc[None, :] - logc[:, None], -700, 700))",
        ("tests/codesign/test_codesign_directed.py",),
        "the graph weighting's congruence H_ij c_i/c_j transposed (c_j/c_i)",
    ),
    # issue 20 (D2): the directed co-design's barrier solver and bracketed σ search
    Mutation(
        "directed-sigma-bracket-upper-end",
        "platoon_design/codesign/_directed_search.py",
        "    return lo, w\n",
        "    return hi, w\n",
        ("tests/codesign/test_directed_fast.py",),
        "the σ search returns its bracket's upper end, never certified by a solve",
    ),
    Mutation(
        "barrier-not-certified-without-the-gap",
        "platoon_design/_barrier.py",
        "bound = t + 2.0 * width",
        "bound = t",
        ("tests/codesign/test_directed_fast.py",),
        "a probe settled 'not certified' from the current margin, not the central-path bound",
    ),
    Mutation(
        "barrier-dense-block-wide-layout",
        "platoon_design/_barrier.py",
        "X = (Li @ self._wide).reshape(k, na, k).transpose(1, 0, 2).reshape(na * k, k)",
        "X = (Li @ self._wide).reshape(na * k, k)",
        ("tests/codesign/test_directed_fast.py::test_dense_block_against_brute_force",),
        "issue 20 (B2): the wide product L⁻¹[F_1, …, F_m] cut into k×k pieces without the "
        "transpose (rows of different F_j mixed)",
    ),
    Mutation(
        "barrier-dense-block-wrong-unknowns",
        "platoon_design/_barrier.py",
        "return self.F[0] + (x[self.active] @ self._flat).reshape(k, k)",
        "return self.F[0] + (x[: self.active.size] @ self._flat).reshape(k, k)",
        ("tests/codesign/test_directed_fast.py::test_dense_block_against_brute_force",),
        "issue 20 (B2): a block's matrices paired with the first unknowns, not its active ones",
    ),
    Mutation(
        "barrier-hessian-cross-term-sign",
        "platoon_design/codesign/_directed_search.py",
        "H[np.ix_(ip, it)] = cpt",
        "H[np.ix_(ip, it)] = -cpt",
        ("tests/codesign/test_directed_fast.py",),
        "the structured Hessian's P-multiplier block with the wrong sign",
    ),
    Mutation(
        "directed-alpha-best-not-kept",
        "platoon_design/codesign/_directed_search.py",
        "            best = s\n            lo = min(",
        "            lo = min(",
        (
            "tests/codesign/test_directed_grid.py::test_attack_keeps_the_decay_only_sigma",
            "tests/codesign/test_directed_fast.py",
        ),
        "the decay search at the σ edge returns the σ witness, not its best certified decay",
    ),
    Mutation(
        "directed-sigma-rtol-loose",
        "platoon_design/codesign/_directed_search.py",
        "SIGMA_RTOL = 1e-3",
        "SIGMA_RTOL = 0.3",
        ("tests/codesign/test_directed_fast.py",),
        "the σ bisection stopped 30 % below the edge (a search that stops early)",
    ),
    Mutation(
        "directed-codesign-partial-mask-ignored",
        "platoon_design/codesign/directed.py",
        "return attack is not None and not bool(attack.target_mask(topology.n).all())",
        "return False",
        (
            "tests/test_support_matrix.py::test_every_supported_cell_runs[co_design-undirected-euler-partial]",
        ),
        "a partial attack on an undirected topology is sent to the modal route",
    ),
    Mutation(
        "api-conventions-legacy-call-warns-nothing",
        "platoon_design/_deprecation.py",
        "warn_deprecated(old, new, stacklevel=3)",
        "pass",
        (
            "tests/test_api_conventions.py::test_helper_rewrites_once_and_keeps_signature",
            "tests/test_api_conventions.py::test_mitigate_old_float_equals_new_attack",
        ),
        "a former spelling is rewritten silently (no FutureWarning naming the new one)",
    ),
    Mutation(
        "api-conventions-co-design-legacy-model-dropped",
        "platoon_design/_deprecation.py",
        '{**kwargs, "model": args[0]},',
        "dict(kwargs),",
        ("tests/test_api_conventions.py::test_co_design_old_order_equals_new",),
        "co_design(model, topology) runs the default model instead of the one given",
    ),
    Mutation(
        "api-conventions-simulate-topology-keyword-dropped",
        "platoon_design/_deprecation.py",
        'if "topology" in kwargs and not args and "design" not in kwargs:',
        "if False:",
        (
            "tests/test_api_conventions.py::test_simulate_former_topology_keyword_warns_once_and_agrees",
        ),
        "simulate(topology=..., gains=...) no longer rewritten: the former keyword breaks",
    ),
    Mutation(
        "api-conventions-mitigate-kv-keyword-dropped",
        "platoon_design/_deprecation.py",
        "attack = GainAttack(attacked_kv=kv_kw)",
        "attack = GainAttack()",
        ("tests/test_api_conventions.py::test_mitigate_old_float_equals_new_attack",),
        "mitigate(d, attacked_kv=kv, ...) mitigates the paper's k_v = 3.25 instead of the kv given",
    ),
    Mutation(
        "api-conventions-mitigate-legacy-kv-dropped",
        "platoon_design/_deprecation.py",
        "attack = GainAttack(attacked_kv=kv)",
        "attack = GainAttack()",
        ("tests/test_api_conventions.py::test_mitigate_old_float_equals_new_attack",),
        "mitigate(d, kv, limits) mitigates the paper's k_v = 3.25 instead of the kv given",
    ),
    Mutation(
        "api-conventions-mitigate-partial-attack-accepted",
        "platoon_design/mitigation/mitigate.py",
        "if attack.targets is not None:",
        "if False:",
        ("tests/test_api_conventions.py::test_mitigate_attack_errors",),
        "a GainAttack on some followers is mitigated as if every follower were attacked",
    ),
    Mutation(
        "api-conventions-simulate-design-model-mismatch-ignored",
        "platoon_design/simulation/_plan.py",
        "if model is not None and own is not None and model != own:",
        "if False:",
        ("tests/test_api_conventions.py::test_simulate_takes_a_co_design",),
        "simulate(co_design, model=other) silently simulates another model than the design's",
    ),
    # issue 22.3: the co-design's fast paths (compiled s_max, kept Clarabel data, deferred
    # budget, batched ranking, cached eigenbasis) against their references
    Mutation(
        "modal-kernel-unfused-det",
        "platoon_design/triggering/modal/_hinf_jit.py",
        "detr = _fma(ar, dr, -(ai * di)) - bb * cc",
        "detr = (ar * dr - ai * di) - bb * cc",
        (
            "tests/codesign/test_modal_fast_paths.py::test_kernel_is_the_numpy_expression_bit_for_bit",
        ),
        "the compiled s_max rounds a complex product twice where numpy's loop fuses it",
    ),
    Mutation(
        "modal-kernel-refinement-forgets-grid-max",
        "platoon_design/triggering/modal/_hinf_jit.py",
        "best = max(best, bq)",
        "best = bq",
        (
            "tests/codesign/test_modal_fast_paths.py::test_compiled_hinf_is_the_numpy_grid_and_refinement",
        ),
        "the compiled H-inf search keeps the last refinement round's maximum, not the best seen",
    ),
    Mutation(
        "modal-layout-tau-column-stale",
        "platoon_design/triggering/modal/_direct.py",
        "                    vals[lo : lo + C.size] = C.ravel()",
        "                    pass",
        (
            "tests/codesign/test_modal_fast_paths.py::test_layout_gives_the_former_assembly_bit_for_bit",
        ),
        "the kept Clarabel data never fill the growth multiplier's column for the current sigma",
    ),
    Mutation(
        "codesign-deferred-budget-dropped",
        "platoon_design/codesign/search.py",
        "seen = seen() if isinstance(seen, _Deferred) else seen",
        "seen = None if isinstance(seen, _Deferred) else seen",
        ("tests/codesign/test_modal_fast_paths.py::test_deferred_best_budget_is_the_eager_one",),
        "co_design's error drops the best budget at sigma = 0 it deferred",
    ),
    Mutation(
        "codesign-batched-ranking-attack-dropped",
        "platoon_design/codesign/rank.py",
        "attack = None if atk is None else (np.stack(masks), atk)",
        "attack = None",
        ("tests/codesign/test_modal_fast_paths.py::test_batched_ranking_runs_are_the_single_runs",),
        "the batched ranking simulates the attacked case without the attack",
    ),
    Mutation(
        "modal-eigenbasis-cache-key",
        "platoon_design/triggering/modal/certify.py",
        "key = (H.shape, H.tobytes(), k)",
        "key = (H.shape, k)",
        ("tests/codesign/test_modal_fast_paths.py::test_cached_eigenbasis_follows_the_topology",),
        "the cached eigenbasis of one topology assembles the P of another of the same size",
    ),
    # issue 20.1: the Riccati route's numpy Newton continuation of the MARE (long platoons)
    Mutation(
        "mare-newton-jacobian-sign",
        "platoon_design/gains/mare.py",
        "- g * (np.kron(BK.T, At.T) + np.kron(At.T, BK.T) - np.kron(BK.T, BK.T))",
        "- g * (np.kron(BK.T, At.T) + np.kron(At.T, BK.T) + np.kron(BK.T, BK.T))",
        ("tests/synthesis/test_long_platoon_mare_limit.py",),
        "MareNewtonPath: the (BK)ᵀΔBK term of G's derivative with the wrong sign",
    ),
    Mutation(
        "mare-newton-indefinite-accepted",
        "platoon_design/gains/mare.py",
        "        if not pd:\n            raise SolverError(",
        "        if False:\n            raise SolverError(",
        ("tests/synthesis/test_long_platoon_mare_limit.py",),
        "MareNewtonPath: an indefinite P beyond double precision returned as the MARE's solution",
    ),
    Mutation(
        "mare-newton-fallback-skipped",
        "platoon_design/gains/_general_design.py",
        "K, P, w, margins, stats, extra = _riccati_solve(*args, mare=MareNewtonPath(model, Wm))",
        "raise err",
        ("tests/synthesis/test_long_platoon_mare_limit.py",),
        "design_riccati: the SDP's accuracy limit is final again (BD(100) ZOH/lag SolverError)",
    ),
    Mutation(
        "directed-codesign-attack-sigma-shrunk",
        "platoon_design/codesign/directed.py",
        "return design_triggering(gd, attack=attack, sigma=td0.sigma, solver=solver)",
        "return design_triggering(gd, attack=attack, sigma=0.5 * td0.sigma, solver=solver)",
        ("tests/codesign/test_directed_grid.py::test_attack_keeps_the_decay_only_sigma",),
        "directed co_design with an attack certifies less than the largest sigma",
    ),
    Mutation(
        "directed-codesign-attack-dropped",
        "platoon_design/codesign/directed.py",
        "return design_triggering(gd, attack=attack, sigma=td0.sigma, solver=solver)",
        "return td0",
        ("tests/codesign/test_directed_grid.py",),
        "directed co_design with an attack returns the decay-only certificate",
    ),
    Mutation(
        "support-size-limit-ignored",
        "platoon_design/_support.py",
        "    if size > lim.limit:",
        "    if False:",
        ("tests/codesign/test_directed_size_limit.py",),
        "the support matrix's size axis is data only: require_within_limits never refuses",
    ),
    # issue 23.2: small topologies dense (no scipy.sparse), dstebz without scipy.linalg
    Mutation(
        "dense-laplacian-pairwise-row-sum",
        "platoon_design/topology.py",
        "        deg[rows] = np.add.reduceat(W[nz], starts[rows])",
        "        deg[rows] = np.cumsum(W, axis=1)[rows, -1]",
        (
            "tests/topology/test_dense_build.py::test_dense_matrices_are_the_sparse_ones_bit_for_bit",
        ),
        "the dense degrees summed in another order than the sparse route (last bits differ)",
    ),
    Mutation(
        "dense-reachability-one-squaring",
        "platoon_design/_topology_parse.py",
        "        for _ in range(max(1, (n + 1).bit_length())):",
        "        for _ in range(1):",
        ("tests/topology/test_dense_build.py",),
        "the dense reachability follows paths of two links only: long chains refused",
    ),
    Mutation(
        "dstebz-wrong-index",
        "platoon_design/_eigen.py",
        'm, w, _, _, info = stebz(d, e, 2, 0.0, 1.0, k + 1, k + 1, 0.0, "E")',
        'm, w, _, _, info = stebz(d, e, 2, 0.0, 1.0, k, k, 0.0, "E")',
        ("tests/topology/test_dense_build.py",),
        "the file-loaded dstebz asked for the wrong eigenvalue index (off by one)",
    ),
    # issue 23.3: the periodic seed of a floor-constrained long platoon
    Mutation(
        "bloch-phase-not-conjugated",
        "platoon_design/mitigation/_heuristics.py",
        "            M[:, w, v] -= x * np.conj(ph)",
        "            M[:, w, v] -= x * ph",
        ("tests/mitigation/test_periodic_seed.py",),
        "the Bloch matrix L(θ) not Hermitian: the strip's λ_max is wrong",
    ),
    Mutation(
        "periodic-seed-dropped",
        "platoon_design/mitigation/_heuristics.py",
        "        if x is not None:\n            out.insert(0, x)",
        "        if False:\n            out.insert(0, x)",
        ("tests/mitigation/test_periodic_seed.py",),
        "the floor-constrained long search no longer starts from the periodic pattern",
    ),
    # issue 20.1 (M1): a solver limit never reads as "no design exists"
    Mutation(
        "codesign-numerical-limit-dropped",
        "platoon_design/codesign/search.py",
        "                if limit is not None:\n                    faults.append(limit)",
        "                if limit is not None:\n                    pass",
        ("tests/codesign/test_solver_limit_errors.py",),
        "a candidate stopped at a numerical limit is read as a proof: InfeasibleDesignError",
    ),
    Mutation(
        "codesign-proof-read-as-limit",
        "platoon_design/codesign/search.py",
        '    if cond in _PROVED or cond == "required budget":',
        "    if False:",
        ("tests/codesign/test_solver_limit_errors.py",),
        "the closed form's own failure is reported as a solver limit",
    ),
    Mutation(
        "codesign-closed-form-decay-ignored",
        "platoon_design/codesign/search.py",
        "    if not a_star > setup.required_decay:\n        return None",
        "    if False:\n        return None",
        ("tests/codesign/test_solver_limit_errors.py",),
        "a required decay above the closed-form limit is reported as a solver limit",
    ),
    Mutation(
        "codesign-sigma-fallback-dropped",
        "platoon_design/codesign/search.py",
        'if not certified and limited and setup.objective != "max_budget":',
        'if False and not certified and limited and setup.objective != "max_budget":',
        ("tests/codesign/test_solver_limit_errors.py",),
        "a pair stopped at a numerical limit of the sigma search is not certified at min_sigma",
    ),
    Mutation(
        "triggering-undecided-as-proof",
        "platoon_design/triggering/search.py",
        "            cond_p = float(np.linalg.cond(fam.gd.P))\n            raise CertificateSearchError(",
        "            cond_p = float(np.linalg.cond(fam.gd.P))\n            raise InfeasibleDesignError(",
        ("tests/triggering/test_long_undirected.py",),
        "design_triggering's numerically undecided decay LMI reads as no certificate existing",
    ),
    Mutation(
        "triggering-recheck-alpha-as-proof",
        "platoon_design/triggering/certificates.py",
        "        # the solver reported a margin t > 0 whose exact rate is none: a numerical limit\n"
        "        raise CertificateSearchError(",
        "        # the solver reported a margin t > 0 whose exact rate is none: a numerical limit\n"
        "        raise InfeasibleDesignError(",
        ("tests/triggering/test_long_undirected.py",),
        "a solver point failing the exact re-check reads as no certificate existing",
    ),
    # issue 21: the weighted PLF (leader weight searched, checked, resized, re-swept)
    Mutation(
        "plf-weight-search-returns-last-tried",
        "platoon_design/safety/synthesis.py",
        "    return lo, best, probes",
        "    return probes[-1][0], best, probes",
        (_PLF,),
        "the weight search reports the last weight it tried, not the largest certified one",
    ),
    Mutation(
        "plf-weight-search-keeps-first-design",
        "platoon_design/safety/synthesis.py",
        "            lo, best = mid, got",
        "            lo = mid",
        (_PLF,),
        "the weight search raises lo but returns the design of an earlier (smaller) weight",
    ),
    Mutation(
        "plf-leader-weight-unchecked",
        "platoon_design/safety/_string_design.py",
        "        if family is None or family[1] != w:",
        "        if family is None:",
        (_PLF,),
        "a design's leader_weight is not checked against its topology's weight",
    ),
    Mutation(
        "plf-spacing-links-not-reswept",
        "platoon_design/safety/_string_design.py",
        "            if not self.spacing_link_peak >= swept * (1 - 1e-6):",
        "            if False:",
        (_PLF,),
        "the stored spacing-link peak is trusted on load (a forged weight keeps its old peak)",
    ),
    Mutation(
        "plf-resize-drops-weight",
        "platoon_design/safety/analysis.py",
        "        return Topology.predecessor_leader_following(n, r=r, leader_weight=w)",
        "        return Topology.predecessor_leader_following(n, r=r)",
        (_PLF,),
        "string_stability(n=) / braking_test(n=) of a weighted PLF resize it to equal weights",
    ),
    Mutation(
        "input-link-sweep-drops-low-end",
        "platoon_design/safety/_string_search.py",
        "np.logspace(-5, math.log10(math.pi), n_freq), np.linspace(0.0, math.pi, 65)[1:]]",
        "np.logspace(-2, math.log10(math.pi), n_freq), np.linspace(0.0, math.pi, 65)[1:]]",
        (_PLF,),
        "the input-link sweep starts at θ = 1e-2: it misses the peak at the low-frequency end",
    ),
    Mutation(
        "string-sweep-drops-low-end",
        "platoon_design/safety/_freq.py",
        "np.logspace(-5, math.log10(math.pi), n_freq), np.linspace(0.0, math.pi, 65)[1:]]",
        "np.logspace(-2, math.log10(math.pi), n_freq), np.linspace(0.0, math.pi, 65)[1:]]",
        (_PLF,),
        "the string-stability sweep starts at θ = 1e-2: the PLF spacing peak is at its low end",
    ),
    Mutation(
        "local-bound-knapsack-dropped",
        "platoon_design/mitigation/_local_bound.py",
        "np.full(len(F), 1.0 - _FLOOR_RELAX)",
        "np.full(len(F), -np.inf)",
        ("tests/mitigation/test_local_bound.py",),
        "issue 23: the local MILP bound without its floor cuts (knapsack): the floor is ignored",
    ),
    Mutation(
        "local-bound-incumbent-not-dual",
        "platoon_design/mitigation/_local_bound.py",
        "duals.append(float(dual))",
        "duals.append(float(res.fun) if res.fun is not None else float(dual))",
        ("tests/mitigation/test_local_bound.py",),
        "issue 23: the MILP's incumbent (a point of the relaxation) taken as the bound",
    ),
    Mutation(
        "local-bound-top-cut-unnormalised",
        "platoon_design/mitigation/_local_bound.py",
        "    return c / float(vz @ vz)",
        "    return c / float(np.abs(vz).max() ** 2)",
        ("tests/mitigation/test_local_bound.py",),
        "issue 23: the Rayleigh quotient's ‖v‖² replaced by max|v|²: cuts too strong",
    ),
    Mutation(
        "local-bound-sdp-cut-sign",
        "platoon_design/mitigation/_local_bound.py",
        "ub_lim = np.r_[ub_lim, -cut[1]]",
        "ub_lim = np.r_[ub_lim, cut[1]]",
        ("tests/mitigation/test_local_bound.py",),
        "issue 23: the SDP Lagrangian cut with its constant's sign flipped",
    ),
    Mutation(
        "relaxation-cut-drops-cut-multipliers",
        "platoon_design/mitigation/relaxation.py",
        "    cost = cost - (cpi[b] - cpi[a])\n",
        "",
        ("tests/mitigation/test_local_bound.py", "tests/mitigation/test_bounds.py"),
        "issue 23: the Lagrangian cut keeps π·1 in its constant but drops π from the links",
    ),
)


# ---------------------------------------------------------------------------- machinery
def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def count(m: Mutation, root: pathlib.Path = ROOT) -> int:
    """How often the mutation's snippet occurs in its file under ``root``."""
    return (root / m.path).read_text(encoding="utf-8").count(m.find)


def apply(m: Mutation, root: pathlib.Path) -> bytes:
    """Apply ``m`` to the file under ``root``; return the original bytes (for :func:`restore`)."""
    f = root / m.path
    original = f.read_bytes()
    text = original.decode("utf-8")
    n = text.count(m.find)
    if n != 1:
        raise LookupError(f"{m.name}: the snippet occurs {n} times in {m.path}, not once")
    f.write_bytes(text.replace(m.find, m.replace).encode("utf-8"))
    return original


def restore(m: Mutation, root: pathlib.Path, original: bytes) -> None:
    """Write the original bytes back and check them."""
    f = root / m.path
    f.write_bytes(original)
    if sha(f.read_bytes()) != sha(original):  # pragma: no cover - a failing disk
        raise RuntimeError(f"{f} was not restored byte for byte")


def _worktree_files() -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "--", *COPIED],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return [p for p in out.splitlines() if p and (ROOT / p).is_file()]


def make_copy(dest: pathlib.Path, *, head: bool = False) -> pathlib.Path:
    """Copy the package, tests, examples and pyproject into ``dest`` (working tree or HEAD)."""
    dest.mkdir(parents=True, exist_ok=True)
    if head:
        arch = subprocess.run(
            ["git", "archive", "--format=tar", "HEAD", *COPIED],
            cwd=ROOT,
            check=True,
            capture_output=True,
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
        return dest
    for rel in _worktree_files():
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)
    return dest


def _env(copy: pathlib.Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + (
        os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else ""
    )
    env["MPLBACKEND"] = "Agg"
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.pop("PYTEST_ADDOPTS", None)
    return env


def check_import(copy: pathlib.Path, python: str) -> None:
    """The copy, not the editable install of the repository, must be what is imported."""
    r = subprocess.run(
        [python, "-c", "import platoon_design, sys; sys.stdout.write(platoon_design.__file__)"],
        cwd=copy,
        env=_env(copy),
        capture_output=True,
        text=True,
        timeout=120,
    )
    got = pathlib.Path(r.stdout.strip() or "?").resolve()
    if r.returncode or copy.resolve() not in got.parents:
        raise RuntimeError(f"the copy is not what gets imported: {got} ({r.stderr.strip()[-300:]})")


@dataclasses.dataclass
class Run:
    status: str  # passed / failed / timeout / error (collection, usage, interrupted)
    seconds: float
    failed: str  # first failing test id or error line
    tail: str


_FAILED = re.compile(r"^(FAILED|ERROR) (\S+)", re.M)


def run_tests(copy: pathlib.Path, tests, python: str, timeout: float) -> Run:
    cmd = [python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-rfEs", *tests]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        cwd=copy,
        env=_env(copy),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill(proc)
        out = proc.communicate()[0] or ""
        return Run("timeout", time.perf_counter() - t0, f"> {timeout:g} s", out[-2000:])
    except BaseException:  # Ctrl-C: stop the tests, then let the caller restore the file
        _kill(proc)
        raise
    dt = time.perf_counter() - t0
    hit = _FAILED.search(out)
    first = hit.group(2) if hit else ""
    if proc.returncode == 0:
        return Run("passed", dt, "", out[-2000:])
    if proc.returncode == 1:
        return Run("failed", dt, first, out[-4000:])
    last = next((ln for ln in reversed(out.splitlines()) if ln.strip()), "")
    return Run("error", dt, first or last[:120], out[-4000:])


def _kill(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(Exception):
        proc.wait(timeout=10)


@dataclasses.dataclass
class Outcome:
    mutation: Mutation
    verdict: str  # killed / survived / timeout / invalid / not-found / baseline-failed
    seconds: float = 0.0
    by: str = ""


def probe(
    mutations, *, head: bool, python: str, timeout: float, baseline: bool, keep: bool, verbose: bool
) -> list[Outcome]:
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="platoon-mutate-"))
    outcomes: list[Outcome] = []
    try:
        copy = make_copy(tmp / "repo", head=head)
        check_import(copy, python)
        base_runs: dict[tuple, Run] = {}
        for m in mutations:
            n = count(m, copy)
            if n != 1:
                outcomes.append(Outcome(m, "not-found", by=f"snippet occurs {n} times"))
                _say(outcomes[-1])
                continue
            if baseline and m.tests not in base_runs:
                base_runs[m.tests] = run_tests(copy, m.tests, python, timeout)
                b = base_runs[m.tests]
                print(
                    f"  baseline {b.status} in {b.seconds:.1f} s: {' '.join(m.tests)}", flush=True
                )
                if verbose and b.status != "passed":
                    print(b.tail)
            b = base_runs.get(m.tests)
            if b is not None and b.status != "passed":
                outcomes.append(Outcome(m, "baseline-failed", b.seconds, b.failed))
                _say(outcomes[-1])
                continue
            original = apply(m, copy)
            try:
                r = run_tests(copy, m.tests, python, timeout)
            finally:
                restore(m, copy, original)
            verdict = {
                "failed": "killed",
                "passed": "survived",
                "timeout": "timeout",
                "error": "invalid",
            }[r.status]
            outcomes.append(Outcome(m, verdict, r.seconds, r.failed))
            _say(outcomes[-1])
            if verbose and verdict != "killed":
                print(r.tail)
    finally:
        if keep:
            print(f"copy kept in {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return outcomes


def _say(o: Outcome) -> None:
    print(f"  {o.mutation.name:32s} {o.verdict:15s} {o.seconds:7.1f} s  {o.by}", flush=True)


def table(outcomes) -> str:
    w = max([len(o.mutation.name) for o in outcomes] + [8])
    lines = [f"{'mutation':{w}s}  {'verdict':15s} {'time':>8s}  killed by / note", "-" * (w + 60)]
    for o in outcomes:
        lines.append(f"{o.mutation.name:{w}s}  {o.verdict:15s} {o.seconds:7.1f}s  {o.by}")
    killed = sum(o.verdict == "killed" for o in outcomes)
    lines.append(f"{killed} of {len(outcomes)} mutants killed")
    return "\n".join(lines)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "-k",
        dest="pattern",
        action="append",
        help="only mutations whose name contains this (repeat -k for any of several)",
    )
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--head", action="store_true", help="mutate the last commit (git archive)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per pytest run")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated runs")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copy")
    ap.add_argument("-v", "--verbose", action="store_true", help="show pytest output tails")
    ap.add_argument(
        "-t",
        "--tests",
        nargs="+",
        help="run these pytest arguments instead of each mutation's own tests (to try a killer)",
    )
    ap.add_argument("--python", default=str(ROOT / ".venv" / "bin" / "python"))
    a = ap.parse_args(argv)
    sel = [m for m in MUTATIONS if not a.pattern or any(p in m.name for p in a.pattern)]
    if a.tests:
        sel = [dataclasses.replace(m, tests=tuple(a.tests)) for m in sel]
    if not sel:
        print(f"no mutation matches {a.pattern!r}", file=sys.stderr)
        return 2
    if a.list:
        for m in sel:
            print(
                f"{m.name}\n    {m.path}: {m.find!r}\n    -> {m.replace!r}\n    tests: {' '.join(m.tests)}\n    {m.why}"
            )
        return 0
    t0 = time.perf_counter()
    signal.signal(signal.SIGTERM, _interrupt)  # kill <pid>: stop the tests, remove the copy
    try:
        outcomes = probe(
            sel,
            head=a.head,
            python=a.python,
            timeout=a.timeout,
            baseline=not a.no_baseline,
            keep=a.keep,
            verbose=a.verbose,
        )
    except KeyboardInterrupt:
        print("interrupted (the repository was never modified; the copy is removed)")
        return 130
    print()
    print(table(outcomes))
    print(f"total {time.perf_counter() - t0:.0f} s ({'HEAD' if a.head else 'working tree'})")
    return 0 if all(o.verdict == "killed" for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
