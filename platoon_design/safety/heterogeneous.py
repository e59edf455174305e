r"""Heterogeneous strings: one gain certified for every actuator lag in an interval.

Every vehicle obeys the lag model of :meth:`~platoon_design.PlatoonModel.actuator_lag` with its
own ``τ_i ∈ [τ_lo, τ_hi]`` (sampled exactly, period ``T``), and runs the predecessor-following
CACC with one gain ``K``, headway ``h`` and the predecessor's *acceleration* received ``d`` steps
late: ``u_i = K [e_i, ε_i − h a_i, a_{i−1} − a_i] + a_{i−1}(t − d)``,
``e_i = p_{i−1} − p_i − r − h v_i``, ``ε_i = v_{i−1} − v_i`` (the feedback of
:mod:`platoon_design.safety._loop`). The feed-forward is the acceleration, not the command
``u_{i−1}`` of the homogeneous analysis: with command feed-forward a slower vehicle behind a
faster one must ask for more input, and a faster one behind a slower one accelerates more than
its predecessor, so with lags ``τ ∈ [0.1, 0.6]`` s neither the input links nor the acceleration
links stay ``≤ 1`` (measured on the ``6 × 6`` grid of pairs for ``K = [1, 1, −0.5]``,
``h = 0.6`` s, ``d = 1``: input links up to 1.48, acceleration links up to 5.6).

Coordinates and structure
-------------------------
The exact ZOH of ``τȧ = u − a`` is affine in ``φ(τ) = (α, τ, f, g)``, ``α = e^{−T/τ}``,
``f = τ(1 − α)``, ``g = τ²(1 − α)``: ``a⁺ = αa + (1 − α)u``, ``v⁺ = v + f a + (T − f)u``,
``p⁺ = p + Tv + (Tτ − g)a + (T²/2 − Tτ + g)u``. In the states ``(e_i, ε_i, a_i, Z_i)`` (``Z_i``
the delay line of ``a_{i−1}``) the absolute positions and speeds drop out, vehicle ``i`` reads
only vehicle ``i − 1`` (``a_{i−1}``, ``u_{i−1}``), and the string's closed loop is block lower
triangular. Hence

* its eigenvalues are those of the blocks ``D(τ_i)`` (``(e, ε, a)`` under feedback), ``0``
  (delay lines) and the leader's ``α_0``: a *common* ``P_D`` with
  ``D(τ)ᵀ P_D D(τ) ≺ ρ̄² P_D`` for every ``τ`` of the interval certifies every eigenvalue of
  every string (any ``N``, any lags in the interval) inside ``|λ| ≤ ρ̄``;
* the acceleration link ``a_{i−1} → a_i``,
  ``Γ_i = G^a_i (K G_{i−1} + z^{−d} G^a_{i−1}) / (G^a_{i−1} (1 + K(I + hJ) G_i))``
  (``G = (zI − A)⁻¹B`` of each vehicle, ``G^a`` its acceleration row), depends on the pair
  ``(τ_{i−1}, τ_i)`` only, so ``sup |Γ| ≤ 1`` over the square of pairs gives acceleration
  string stability of every string, uniformly in ``N``. This part is **checked, not
  certified**: on a dense grid of pairs (uniform in ``τ^{−1/2}``) and frequencies, re-checked on
  construction and load. (A common KYP matrix over the pairs was tried: the ratio form
  ``|a_i| ≤ γ|a_{i−1}|`` needs an indefinite ``P`` — measured on single pairs — and the
  vertex argument below needs ``P ⪰ 0``; left open.) The spacing-error links
  ``|e_i/e_{i−1}|`` are *not* ``≤ 1`` for heterogeneous strings (they depend on three lags;
  measured on 1000 sampled 20-follower strings with the searched gain at ``h = 0.6`` s: up to
  2.41), while ``‖w → e_20‖∞ / ‖w → e_1‖∞ ≤ 0.35`` on the same strings.

Why the decay certificate holds on the whole interval
-----------------------------------------------------
The condition, written as a Schur complement
``S = [[ρ̄²P, DᵀP], [PD, P]] ⪰ 0``, is affine in ``D``, which is affine in ``φ``. On a grid ``τ_0 < … < τ_M`` the curve
``φ(τ)`` of each segment lies within ``ε = Δτ²/8 · max|φ''|`` (componentwise) of its chord,
with the bounds, at the segment's left end ``τ`` (``x = T/τ``, all decreasing in ``τ`` for
``τ ≥ T/3``): ``|α''| = α|x² − 2x|/τ² ≤ 2x e^{−x}/τ²`` (``x ≤ 3``), ``|f''| = αT²/τ³ ≤ T²/τ³``,
``|g''| = |2f' − αx²| ≤ x²`` (``0 ≤ f' = 1 − e^{−x}(1 + x) ≤ x²/2``). The grid is uniform in
``τ^{−1/2}``. On a chord ``S`` is a convex
combination of its values at the two ends, so ``λmin(S) ≥ min_ends λmin``; the deviation from
the chord changes ``D`` by at most ``δ = Σ_k ε_k ‖∂D/∂φ_k‖₂`` and ``S`` by at most ``‖P‖₂ δ``.
The certificate holds on the segment when ``min_ends λmin(S) > ‖P‖₂ δ``; the numpy re-check
verifies exactly this on every segment (:meth:`HeterogeneousDesign.recheck`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial, lmi
from .._checks import check_int, check_real
from ..errors import CertificateSearchError, InfeasibleDesignError

__all__ = ["HeterogeneousDesign", "design_heterogeneous", "lag_phi", "pair_link_peaks"]


# ----------------------------------------------------------------------------- the lag model
def lag_phi(tau, T: float) -> np.ndarray:
    """``φ(τ) = (α, τ, f, g)``, shape ``(..., 4)`` (module docstring)."""
    tau = np.asarray(tau, dtype=float)
    alpha = np.exp(-T / tau)
    f = tau * (1.0 - alpha)
    return np.stack([alpha, tau, f, tau * f], axis=-1)


def _phi_curvature(tau_left, T: float) -> np.ndarray:
    """Bounds of ``|φ''|`` on ``[τ_left, ∞)`` for ``τ_left ≥ T/3`` (module docstring), shape
    ``(..., 4)``."""
    t = np.asarray(tau_left, dtype=float)
    x = T / t
    return np.stack([2 * x * np.exp(-x) / t**2, np.zeros_like(t), T**2 / t**3, x**2], axis=-1)


def _model_rows(phi, T):
    """Per vehicle: ``(α, 1 − α, f, T − f, Tτ − g, T²/2 − Tτ + g)`` from ``φ``, shape (..., 6)."""
    a, tau, f, g = np.moveaxis(np.asarray(phi, dtype=float), -1, 0)
    return np.stack([a, 1 - a, f, T - f, T * tau - g, T * T / 2 - T * tau + g], axis=-1)


def _vehicle_block(phi, K, h, T):
    """``D(τ)``: the ``(e, ε, a)`` closed loop of one vehicle (predecessor inputs removed),
    shape ``(..., 3, 3)``; affine in ``φ``."""
    al, bl, av, bv, ap, bp = np.moveaxis(_model_rows(phi, T), -1, 0)
    kp, kv, ka = np.ravel(K)
    F = np.array([kp, kv, -kv * h - ka])  # u = F (e, ε, a) + (terms of vehicle i − 1)
    shape = np.shape(al)
    D = np.zeros((*shape, 3, 3))
    D[..., 0, 0] = 1.0
    D[..., 0, 1] = T
    D[..., 0, 2] = -(ap + h * av)
    D[..., 1, 1] = 1.0
    D[..., 1, 2] = -av
    D[..., 2, 2] = al
    bu = np.stack([-(bp + h * bv), -bv, bl], axis=-1)  # how u enters (e, ε, a)
    return D + bu[..., :, None] * F


# ---------------------------------------------------------------- vectorised sampled checks
def _lag_transfers(phi, z, T):
    """``(G_p, G_v, G_a)`` of ``u → (p, v, a)`` for every vehicle and frequency (closed form of
    the triangular ZOH model), shapes ``phi[..., None]`` broadcast against ``z``."""
    al, bl, av, bv, ap, bp = (x[..., None] for x in np.moveaxis(_model_rows(phi, T), -1, 0))
    Ga = bl / (z - al)
    Gv = (av * Ga + bv) / (z - 1)
    Gp = (T * Gv + ap * Ga + bp) / (z - 1)
    return Gp, Gv, Ga


def pair_link_peaks(K, h, d, tau_prev, tau, T, *, n_freq: int = 256) -> np.ndarray:
    """``sup_θ |Γ(e^{jθ}; τ_{i−1}, τ_i)|`` of the acceleration link (module docstring) on
    ``n_freq`` frequencies, vectorised over the pairs (any broadcastable shapes)."""
    theta = np.r_[np.logspace(-4, math.log10(math.pi), n_freq)]
    z = np.exp(1j * theta)
    K = np.ravel(K)
    Kh = np.array([K[0], K[1] + h * K[0], K[2] + h * K[1]])
    Gp_p, Gv_p, Ga_p = _lag_transfers(lag_phi(tau_prev, T), z, T)
    Gp, Gv, Ga = _lag_transfers(lag_phi(tau, T), z, T)
    num = Ga * (K[0] * Gp_p + K[1] * Gv_p + K[2] * Ga_p + z ** (-d) * Ga_p)
    den = Ga_p * (1 + Kh[0] * Gp + Kh[1] * Gv + Kh[2] * Ga)
    return np.abs(num / den).max(axis=-1)


# ------------------------------------------------------------------------------ the result
def _grid(lo, hi, M):
    """``M + 1`` lags uniform in ``τ^{−1/2}`` (cells shrink like ``τ^{3/2}`` where ``φ`` bends)."""
    s = np.linspace(lo**-0.5, hi**-0.5, M + 1)
    g = s**-2.0
    g[0], g[-1] = lo, hi
    return g


def _chord_eps(grid, T):
    """Per segment: componentwise deviation bound of ``φ`` from its chord, shape (M, 4)."""
    dt = np.diff(grid)
    return (dt**2 / 8.0)[:, None] * _phi_curvature(grid[:-1], T)


def _partials(fun, nphi=4):
    """``∂M/∂φ_k`` of an affine map ``fun(φ)`` (exact for affine maps up to rounding)."""
    base = np.array([0.5, 0.3, 0.2, 0.1])
    M0 = fun(base)
    out = []
    for k in range(nphi):
        e = base.copy()
        e[k] += 1.0
        out.append(fun(e) - M0)
    return out


def _schur(AB, P, Q):
    """``[[Q, [A B]ᵀP], [P[A B], P]]`` batched over the leading axes of ``AB``."""
    n = P.shape[0]
    PAB = P @ AB  # (..., n, n + 1)
    top = np.broadcast_to(Q, (*AB.shape[:-2], *Q.shape))
    upper = np.concatenate([top, np.swapaxes(PAB, -1, -2)], axis=-1)
    lower = np.concatenate([PAB, np.broadcast_to(P, (*AB.shape[:-2], n, n))], axis=-1)
    S = np.concatenate([upper, lower], axis=-2)
    return 0.5 * (S + np.swapaxes(S, -1, -2))


@dataclass(frozen=True, eq=False)
class HeterogeneousDesign(_serial.Record):
    """One gain for every lag in ``[tau_lo, tau_hi]``: an interval-wide decay certificate and a
    dense check of the acceleration links (module docstring), both re-checked with numpy on
    construction (and on JSON load); a failed re-check raises
    :class:`~platoon_design.errors.InfeasibleDesignError`.

    Attributes
    ----------
    K : ndarray, shape (3,)
    headway : float
    delay_steps : int
    sampling_time : float
    tau_lo, tau_hi : float
    grid_cells : int
        Segments of the ``τ`` grid of the decay certificate.
    decay : float
        ``ρ̄``: every eigenvalue of every string is in ``|λ| ≤ max(ρ̄, e^{−T/τ_0})``.
    decay_P : ndarray, shape (3, 3)
    link_peak : float
        Worst acceleration-link peak over the checked pairs and frequencies (``≤ 1 + tolerance``).
    link_cells : int
        Cells per axis of the checked grid of lag pairs.
    tolerance : float
    margin : float
        Smallest ``λmin(S) − ‖P‖δ`` over the segments (``> 0``).
    """

    K: np.ndarray
    headway: float
    delay_steps: int
    sampling_time: float
    tau_lo: float
    tau_hi: float
    grid_cells: int
    decay: float
    decay_P: np.ndarray = field(repr=False)
    link_peak: float
    link_cells: int = 60
    tolerance: float = 1e-3
    margin: float = math.nan

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, dtype=float).ravel())
        object.__setattr__(self, "decay_P", np.asarray(self.decay_P, dtype=float))
        object.__setattr__(self, "margin", self.recheck())

    def recheck(self) -> float:
        """Numpy re-check of the decay certificate on every segment and of the link peaks on
        the pair grid; returns the decay margin (``> 0``)."""
        T, h, d, K = self.sampling_time, self.headway, self.delay_steps, self.K
        check_real("tolerance", self.tolerance, low=0.0, high=0.05)
        check_real("sampling_time", T, low=0.0, low_open=True)
        if self.tau_lo < T / 3:
            raise InfeasibleDesignError(
                f"tau_lo must be >= sampling_time/3 (the curvature bounds), got {self.tau_lo:g}",
                condition="heterogeneous re-check",
            )
        if self.K.size != 3 or not 0.0 < self.tau_lo < self.tau_hi:
            raise InfeasibleDesignError(
                "K must hold 3 gains and 0 < tau_lo < tau_hi", condition="heterogeneous re-check"
            )
        grid = _grid(self.tau_lo, self.tau_hi, self.grid_cells)
        eps = _chord_eps(grid, T)
        P = self.decay_P
        if P.shape != (3, 3) or not np.all(np.isfinite(P)) or not np.allclose(P, P.T, atol=0):
            raise InfeasibleDesignError(
                "decay_P must be a finite symmetric 3x3 matrix", condition="decay re-check"
            )
        D = _vehicle_block(lag_phi(grid, T), K, h, T)
        lam = np.linalg.eigvalsh(_schur(D, P, self.decay**2 * P))[..., 0]
        nD = np.array(
            [np.linalg.norm(x, 2) for x in _partials(lambda p: _vehicle_block(p, K, h, T))]
        )
        need = float(np.linalg.norm(P, 2)) * (eps @ nD)
        m = float((np.minimum(lam[:-1], lam[1:]) - need).min())
        if not (np.linalg.eigvalsh(P).min() > 0 and m > 0 and 0 < self.decay < 1):
            raise InfeasibleDesignError(
                f"decay certificate fails its numpy re-check on the lag interval: margin "
                f"{m:.3e} (lambda_min(S) - ||P|| delta over the segments must be > 0)",
                condition="decay re-check",
                details={"margin": m},
            )
        pairs = _grid(self.tau_lo, self.tau_hi, self.link_cells)
        peak = float(pair_link_peaks(K, h, d, pairs[:, None], pairs[None, :], T).max())
        if not (peak <= 1.0 + self.tolerance and self.link_peak >= peak * (1 - 1e-9)):
            raise InfeasibleDesignError(
                f"acceleration links: worst checked peak {peak:.8g} (stored {self.link_peak:.8g})"
                f" must be <= 1 + {self.tolerance:g} and not above the stored value",
                condition="string stability",
                details={"link_peak": peak},
            )
        return m

    @property
    def controller(self) -> dict:
        """The options of :func:`~platoon_design.simulation.simulate` (and
        :func:`~platoon_design.sumo.simulate_sumo`) that run this design's CACC:
        ``headway``, ``feedforward="predecessor_acceleration"`` (``a_{i−1}``) and
        ``delay_steps``."""
        return {
            "headway": self.headway,
            "feedforward": "predecessor_acceleration",
            "delay_steps": self.delay_steps,
        }

    def fleet(self, tau, *, length=None, max_accel=None, max_decel=None):
        """Vehicles of the certified family: the actuator-lag model with the lags ``tau``
        (leader first, each in ``[tau_lo, tau_hi]``), as a
        :class:`~platoon_design.simulation.Fleet` for ``simulate(..., vehicles=)``.

        Parameters
        ----------
        tau : array_like, shape (N+1,)
            The lags (s), leader first.
        length, max_accel, max_decel : float or array_like, optional
            SUMO vehicle-type parameters (:class:`~platoon_design.simulation.Fleet`).

        Returns
        -------
        Fleet

        Raises
        ------
        ValueError
            A lag outside the interval the certificate covers (named).
        """
        from ..simulation.fleet import Fleet

        taus = np.asarray(tau, dtype=float)
        out = ~((taus >= self.tau_lo) & (taus <= self.tau_hi))
        if taus.ndim != 1 or np.any(out):
            bad = taus[out].tolist() if taus.ndim == 1 else taus.shape
            raise ValueError(
                f"tau must hold lags in [{self.tau_lo:g}, {self.tau_hi:g}] s (the interval the "
                f"certificate covers), one per vehicle; outside: {bad}"
            )
        return Fleet.actuator_lag(
            self.sampling_time, taus, length=length, max_accel=max_accel, max_decel=max_decel
        )

    def __repr__(self) -> str:
        k = ", ".join(f"{v:.4g}" for v in self.K)
        return (
            f"HeterogeneousDesign(K=[{k}], headway={self.headway:g}, delay_steps="
            f"{self.delay_steps}, tau=[{self.tau_lo:g}, {self.tau_hi:g}], decay={self.decay:.6g}, "
            f"link_peak={self.link_peak:.6g})"
        )


# --------------------------------------------------------------------------- the synthesis
def _solve_decay(phi, K, h, T, rate, margin):
    import cvxpy as cp

    D = _vehicle_block(phi, K, h, T)
    P = cp.Variable((3, 3), symmetric=True)
    cons = [P << np.eye(3), P >> 1e-6 * np.eye(3)]
    for Dj, mj in zip(D, margin, strict=True):
        S = cp.bmat([[rate**2 * P, Dj.T @ P], [P @ Dj, P]])
        cons.append(0.5 * (S + S.T) >> mj * np.eye(6))
    prob = cp.Problem(cp.Minimize(0), cons)
    ok, status, _ = lmi.solve(prob, "CLARABEL", what="the heterogeneous decay LMI", warn=False)
    return (np.asarray(P.value) if ok else None), status


def design_heterogeneous(
    sampling_time: float,
    *,
    tau_range: tuple[float, float] = (0.1, 0.6),
    headway: float = 0.6,
    delay_steps: int = 1,
    K=None,
    grid_cells: int = 200,
    link_cells: int = 60,
    tolerance: float = 1e-3,
) -> HeterogeneousDesign:
    """One gain for every lag in ``tau_range`` (module docstring).

    Parameters
    ----------
    sampling_time : float
        ``T`` (s).
    tau_range : (float, float), default (0.1, 0.6)
        ``[τ_lo, τ_hi]`` (s), ``τ_lo ≥ T/3``.
    headway : float, default 0.6
    delay_steps : int, default 1
    K : array_like, shape (3,), optional
        The gain; default: searched (Nelder–Mead on the worst pair peak of
        :func:`pair_link_peaks` over a 6×6 grid of pairs).
    grid_cells : int, default 200
        Segments of the ``τ`` grid of the decay certificate (the LMI has one constraint per
        grid point).
    link_cells : int, default 60
        Cells per axis of the checked grid of lag pairs.
    tolerance : float, default 1e-3
        The acceleration links must peak at ``≤ 1 + tolerance`` (at most 0.05).

    Returns
    -------
    HeterogeneousDesign

    Raises
    ------
    CertificateSearchError
        No certified design found (another ``K`` or grid may succeed; not a proof that none
        exists).
    """
    T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
    lo, hi = (check_real("tau_range", v, low=0.0, low_open=True) for v in tau_range)
    if not lo < hi:
        raise ValueError(f"tau_range must be increasing, got {tau_range}")
    if lo < T / 3:
        raise ValueError(f"tau_range must start at >= sampling_time/3 = {T / 3:g} s, got {lo:g}")
    h = check_real("headway", headway, low=0.0)
    d = check_int("delay_steps", delay_steps, low=0, high=50)
    M = check_int("grid_cells", grid_cells, low=1, high=5000)
    Ml = check_int("link_cells", link_cells, low=1, high=400)
    tolerance = check_real("tolerance", tolerance, low=0.0, high=0.05)
    if K is None:
        K = _search(T, lo, hi, h, d)
    K = np.asarray(K, dtype=float).ravel()
    if K.size != 3 or not np.all(np.isfinite(K)):
        raise ValueError(f"K must hold 3 finite gains, got {K.shape}")
    grid = _grid(lo, hi, M)
    eps = _chord_eps(grid, T)
    phi = lag_phi(grid, T)
    rho = float(np.abs(np.linalg.eigvals(_vehicle_block(phi, K, h, T))).max())
    if not rho < 1:
        raise InfeasibleDesignError(
            f"K: a vehicle of the lag grid is unstable (spectral radius {rho:.6g})",
            condition="closed-loop stability",
        )
    nD = np.array([np.linalg.norm(x, 2) for x in _partials(lambda p: _vehicle_block(p, K, h, T))])
    seg = eps @ nD
    need = 1.2 * np.maximum(np.r_[seg, 0.0], np.r_[0.0, seg]) + 1e-9
    pairs = _grid(lo, hi, Ml)
    peak = float(pair_link_peaks(K, h, d, pairs[:, None], pairs[None, :], T).max())
    if not peak <= 1.0 + tolerance:
        raise CertificateSearchError(
            f"K: the acceleration links peak at {peak:.6g} > 1 + {tolerance:g} on the pair grid",
            condition="string stability",
            details={"link_peak": peak},
        )
    last = None
    for s in (0.3, 0.5, 0.7, 0.85, 0.95):
        rate = rho + s * (1 - rho)
        Pd, status = _solve_decay(phi, K, h, T, rate, need)
        if Pd is None:
            last = status
            continue
        try:
            return HeterogeneousDesign(
                K=K,
                headway=h,
                delay_steps=d,
                sampling_time=T,
                tau_lo=lo,
                tau_hi=hi,
                grid_cells=M,
                decay=rate,
                decay_P=0.5 * (Pd + Pd.T),
                link_peak=peak,
                link_cells=Ml,
                tolerance=tolerance,
            )
        except InfeasibleDesignError as exc:
            last = exc
    raise CertificateSearchError(
        f"no decay certificate on the lag interval passed (last: {last}); try more grid_cells",
        condition="decay",
    )


def _search(T, lo, hi, h, d):
    from scipy.optimize import minimize

    taus = _grid(lo, hi, 5)
    tp, ti = np.meshgrid(taus, taus, indexing="ij")

    def f(k):
        rho = np.abs(np.linalg.eigvals(_vehicle_block(lag_phi(taus, T), k, h, T))).max()
        if not rho < 0.98:
            return 10 + rho
        return float(pair_link_peaks(k, h, d, tp, ti, T, n_freq=160).max()) + 0.1 * rho

    best = None
    for x0 in ([1.0, 1.0, -0.5], [0.3, 1.0, -0.5], [3.0, 3.0, -1.0]):
        r = minimize(f, np.asarray(x0), method="Nelder-Mead", options={"maxfev": 300})
        if best is None or r.fun < best.fun:
            best = r
    return np.asarray(best.x)
