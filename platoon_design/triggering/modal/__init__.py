r"""Mode-dependent trigger certificates: one quadratic form per eigen-mode of ``H``.

Conventions
-----------
As in :mod:`platoon_design.triggering.certificates`: ``δ, e ∈ R^{2N}`` (vehicle-major),
``ζ = [δ; e]``, one step of the closed loop (12) is ``δ⁺ = (I⊗A − H⊗BK)δ − (H⊗BK)e`` and
the measurement of (4) is ``q̂ = −(H⊗I₂)(δ + e)``. The static rule (21) keeps every step in
``‖e_i‖² ≤ σ‖q̂_i‖²`` (``i = 1..N``); ``σ = 0`` (broadcast every step) is the limit case.
On an attacked step every follower uses ``K_g`` (this module needs **every** follower
attacked, or none). Rates are per step.

The certificate
---------------
Let ``H = UΛUᵀ`` (``U`` orthogonal, ``H`` symmetric: undirected topology) and
``δ̃ = (Uᵀ⊗I₂)δ``, ``ẽ = (Uᵀ⊗I₂)e``. Both steps are block diagonal in the modes:
``δ̃_j⁺ = (A − λ_jBK)δ̃_j − λ_jBK ẽ_j`` and ``‖q̂‖² = Σ_j λ_j²‖δ̃_j + ẽ_j‖²``,
``‖e‖² = Σ_j‖ẽ_j‖²``. Take

``V(δ) = Σ_j δ̃_jᵀ P_j δ̃_j = δᵀ (U⊗I₂) blkdiag(P_j) (U⊗I₂)ᵀ δ``,

one ``2×2`` block ``P_j ≻ 0`` per mode: a valid quadratic Lyapunov function on ``R^{2N}``
(the structured form ``δᵀ(I⊗P)δ`` of :mod:`.certificates` is the special case
``P_j = P``). The per-vehicle rule implies the aggregated one,
``Σ_i(σ‖q̂_i‖² − ‖e_i‖²) = σ‖q̂‖² − ‖e‖² ≥ 0``. The S-procedure for ``V⁺ ≤ (1 − α)V`` with
that single constraint and one multiplier ``τ ≥ 0`` reads
``Σ_j ζ̃_jᵀ M_j ζ̃_j ≤ 0`` for all ``ζ̃`` with

``M_j = F_jᵀP_jF_j − (1 − α)diag(P_j, 0) + τ(σλ_j²[I, I]ᵀ[I, I] − diag(0, I))``,
``F_j = [A − λ_jBK, −λ_jBK]``,

i.e. ``M_j ⪯ 0`` for every ``j``. For ``σ > 0`` the ``e`` block forces ``τ > 0``, and
``(P_1, …, P_N, τ) → c(P_1, …, P_N, τ)`` preserves feasibility, so **τ = 1 without loss**:
the blocks share no variable and the certificate **decouples into N independent 4×4 LMIs**,
one per eigenvalue. Each depends on ``λ_j`` only (and on ``K``, ``σ``, ``α``), so the largest
certified ``σ`` is ``min_j σ*(λ_j)`` of a scalar function of ``λ``.

*Numerically*, ``τ = 1`` is the first form the solver is handed (with ``P_j ⪰ t·I`` in the
margin problem); long platoons need ``P_j`` about ``10⁸`` times ``τ`` there (BD, ``N = 200``,
Riccati gain) and Clarabel stopped at a margin ``t ≈ −λ_max²`` for every ``σ > 0``. When the
first form does not certify a level, the *free-multiplier form* is solved: ``P̃_j ⪰ I`` in
block coordinates and ``τ`` free (in the growth search only when the first form certifies
no finite ``γ`` at all, and there for ``γ ≤ 3``: it is not monotone in ``γ`` numerically); its solution is divided by its ``τ``, so the stored
certificate has ``τ = 1`` (multiplier ``κ = 1/σ`` of ``σ‖q̂‖² − ‖e‖²``) and every re-check
reads it as before. Measured on BD × Euler, ZOH, lag with the Riccati gain (the former code
against this one): at ``N = 6`` and ``20`` every ``σ``, ``α``, ``γ`` is the same; at ``N = 50``
and ``100`` the decay-only results agree (to ``2·10⁻⁵``) and the 6 attacked cases that ended in
"no finite growth is certified" are
certified (with the joint LMI backing off to 1 %, 10 %, 50 % below the decay-only ``α``); at
``N = 200`` only the second form reaches the closed-form ``σ``
(``tests/codesign/test_modal_long.py``).

**Closed form of σ\*(λ)** (used for fast search, never as the certificate). By the KYP
lemma (the S-procedure with one constraint is lossless), block ``j`` is feasible with
``α ≥ 0`` iff ``ρ(A_λ) < c = √(1 − α)`` and ``σ‖G_λ(c·)‖²_∞ < 1`` on the unit circle, with the
transfer matrix ``G_λ(z) = λ(I − λ(zI − A_λ)⁻¹BK)`` from ``e`` to ``q̂``
(``A_λ = A − λBK``). :func:`mode_sigma_limit` evaluates ``σ*(λ) = 1/‖G_λ‖²_∞`` on a dense
frequency grid refined around the peak. Feasibility in ``λ`` is **not monotone** in
general (tests check it on a grid of ``λ``), so every eigenvalue is evaluated: no bound over
an eigenvalue interval is taken from its ends.

**Growth on attacked steps** (every follower attacked with ``K_g``): the same ``P_j`` and a
second multiplier ``τ_g`` with ``F_{g,j} = [A − λ_jBK_g, −λ_jBK_g]`` and ``1 + γ``. Once the
decay multiplier is normalised, ``τ_g`` is **shared by all modes**: the joint decay-growth
certificate is one SDP with ``2N`` blocks of ``4×4`` coupled by that one scalar (for fixed
``τ_g`` it decouples again). The budget is
``r < ln(1/(1−α)) / (ln(1/(1−α)) + ln(1+γ))`` (:func:`~.certificates.budget_bound`).
**Partial attacks** (a strict subset of followers) couple the modes: this module raises and
the per-vehicle certificates of :mod:`.certificates` (or a full ``2N×2N`` ``P``) apply.

**Episode (dwell-time and average-class) certificates** with ``σ > 0`` on the same kind of
``V`` are those of :func:`~platoon_design.tolerance.attack_tolerance` with
``method="modal"``: one ``2×2`` block per mode and per automaton node, the per-vehicle rules
aggregated, one multiplier per edge shared by the modes (homogeneity fixes only one of them,
so there the modes stay coupled). They need every follower attacked, like this module.

**Dynamic rule** (:func:`dynamic_certificate`): with ``V = ϑσ·δᵀPδ + Σ_iμ_i`` and ``P`` of
the static certificate at the same ``σ``, the decay is ``min(α, ρ)`` and the growth
``max(γ_P(t), ϑ(t − 1)/θ − ρ)`` over multiplier ratios ``t ≥ 1`` (class docstring of
:class:`ModalDynamicCertificate`).

**Lifted (m-step) S-procedure** (:func:`lifted_sigma_limit`): ``V(δ(t+m)) ≤ (1−α)^m V(δ(t))``
over ``[δ; ẽ(t); …; ẽ(t+m−1)]`` with one aggregated multiplier per step (shared by the
modes; their sum normalised to 1). It contains the one-step certificate (``m = 1``) and is
measured against it.

Numerics and re-checks
----------------------
``e = √σ ẽ`` (conditioning) and each block is written in the coordinates of the Lyapunov
solution of its own nominal map (congruences: exact). Each LMI is "maximise the margin
``t``" (always feasible); certified iff ``t > 0``. Every reported rate is **recomputed from
the returned** ``(P_j, τ)`` by an exact numpy formula (Schur complement on the ``ẽ`` block,
generalised eigenvalue against ``P_j``); before a certificate is returned the stored ``P_j``
(and, for small ``N``, the assembled ``P``) are re-checked in vehicle coordinates, and a
failed re-check raises. :func:`recheck_modal` rebuilds the full ``4N×4N`` inequality with
``np.kron`` in vehicle coordinates (block by block in ``H``'s eigenbasis for large ``N``:
exact) and, for sampled ``δ``, **searches the worst admissible** ``e`` (the exact maximiser
under the aggregated rule, S-lemma dual per sample), so a rate claimed 1 % too good is
refuted by the samples alone; :func:`~.recheck.recheck_failures` lists what fails.

Only a **symmetric** ``H`` has the orthonormal eigenbasis the certificate lives in: every
entry point raises :class:`~platoon_design.errors.NotSupportedError` for a directed topology
whose ``H`` is not symmetric (its eigenvalues do not describe the closed loop; for
predecessor following they are all 1).

Modules
-------
``frequency`` (closed form σ*(λ)), ``blocks`` (per-mode LMI blocks), ``result``
(:class:`ModalCertificate`), ``certify`` (:func:`certify_modal`), ``recheck``, ``search``
(:func:`largest_sigma_modal`), ``lifted``, ``dynamic``.
"""

from .certify import certify_modal
from .dynamic import ModalDynamicCertificate, dynamic_certificate
from .frequency import modal_sigma, mode_decay_limit, mode_sigma_limit
from .lifted import lifted_sigma_limit
from .recheck import recheck_modal, worst_initial_state
from .result import ModalCertificate
from .search import largest_sigma_modal

__all__ = [
    "ModalCertificate",
    "ModalDynamicCertificate",
    "certify_modal",
    "dynamic_certificate",
    "largest_sigma_modal",
    "lifted_sigma_limit",
    "modal_sigma",
    "mode_decay_limit",
    "mode_sigma_limit",
    "recheck_modal",
    "worst_initial_state",
]
