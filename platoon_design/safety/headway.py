r"""The smallest string-stable time headway of a fixed gain, and Ploeg et al.'s CACC.

:func:`smallest_string_stable_headway` bisects ``h`` on the verdict of
:func:`~platoon_design.safety.string_stability` for a given gain;
:func:`ploeg_minimum_headway` applies it to Ploeg et al.'s controller.

Ploeg et al.'s CACC, reproduced
-------------------------------
:func:`ploeg_minimum_headway` runs the same analysis on Ploeg et al.'s CACC: engine lag
``τ = 0.1 s``, ``k_p = 0.2``, ``k_d = 0.7`` (also the defaults ``ploegKp``, ``ploegKd`` of SUMO's
``MSCFModel_CC``, whose ``_ploeg`` integrates ``h u̇ = −u + k_p e + k_d ė + u_{i−1}``: the
``filtered=True`` form with ``K = [k_p, k_d, 0]``; SUMO's default ``ploegH`` is 0.5 s), the
predecessor's input received after ``θ``. Their analysis is in continuous time,
``Γ(s) = (K G + e^{−θs}) / ((1 + hs)(1 + K G))``; its closed form gives the smallest
string-stable headway ``h_min = 0.2248 s`` for ``θ = 0.02 s`` and ``0.6650 s`` for
``θ = 0.15 s`` (bisection on a 40 000-point grid, in the tests). The sampled analysis here
converges to it as ``T → 0``: ``0.2563 s`` (``T = 0.01``), ``0.2313 s`` (``T = 0.002``),
``0.2283 s`` (``T = 0.001``) for ``θ = 0.02 s``; ``0.678 s`` (``T = 0.01``) for ``θ = 0.15 s``.
The gap is ``O(T)``: the zero-order hold and the one-step feed-forward add about a sample of
delay. (The published figure itself was not retrieved when this was written, so the comparison
with the paper's number is left open; nothing here is tuned to any published value.)

References: Ploeg, van de Wouw, Nijmeijer, "Lp string stability of cascaded systems",
IEEE TCST 2014; Ploeg, Scheepers, van Nunen, van de Wouw, Nijmeijer, "Design and experimental
evaluation of cooperative adaptive cruise control", IEEE ITSC 2011.
"""

from __future__ import annotations

import numpy as np

from .._checks import check_choice, check_real
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from . import _freq
from ._loop import FEEDFORWARD
from .analysis import error_system

__all__ = ["ploeg_minimum_headway", "smallest_string_stable_headway"]


def smallest_string_stable_headway(
    topology: Topology,
    model: PlatoonModel,
    K,
    *,
    feedforward: str = "predecessor",
    delay_steps: int = 0,
    filtered: bool = False,
    spacing: str = "cumulative",
    max_headway: float = 5.0,
    resolution: float = 1e-3,
    tolerance: float = 1e-3,
    n_freq: int = 400,
) -> tuple[float, float]:
    """Bisection on ``h`` of the sweep's string-stability verdict for a fixed gain ``K``.

    Assumes the verdict is monotone in ``h`` (string stable above a threshold, as for Ploeg's
    CACC); the bracket returned holds the threshold under that assumption.

    Parameters
    ----------
    topology, model, K
        The string and the gain (``u_i = K q̂_i + ff``).
    feedforward, delay_steps, filtered, spacing
        As in :func:`~platoon_design.safety.string_stability`.
    max_headway : float, default 5.0
        Must be string stable.
    resolution : float, default 1e-3
        Width of the returned bracket (s).
    tolerance : float, default 1e-3
        String stable means every link peak ``≤ 1 + tolerance``.
    n_freq : int, default 400

    Returns
    -------
    (unstable, stable) : tuple of float
        ``h`` not string stable (or ``0``) and ``h`` string stable, ``stable − unstable ≤
        resolution``.

    Raises
    ------
    InfeasibleDesignError
        ``max_headway`` is not string stable.
    """
    check_choice("feedforward", feedforward, FEEDFORWARD)
    hi = check_real("max_headway", max_headway, low=0.0, low_open=True)
    res = check_real("resolution", resolution, low=0.0, low_open=True)
    tolerance = check_real("tolerance", tolerance, low=0.0)

    def stable(h):
        if filtered and h <= 0.0:
            return False
        s = error_system(
            topology,
            model,
            K,
            headway=h,
            feedforward=feedforward,
            delay_steps=delay_steps,
            filtered=filtered,
            spacing=spacing,
        )
        if not s.spectral_radius() < 1.0:
            return False
        links = _freq.sweep(s, n_freq=n_freq)[2]
        return bool(np.all(links[1:] <= 1.0 + tolerance))

    if not stable(hi):
        raise InfeasibleDesignError(
            f"max_headway: h = {hi:g} s is not string stable for K = {np.ravel(K).tolist()}",
            condition="string stability",
        )
    lo = 0.0
    if stable(lo):
        return 0.0, 0.0
    while hi - lo > res:
        mid = 0.5 * (lo + hi)
        if stable(mid):
            hi = mid
        else:
            lo = mid
    return lo, hi


def ploeg_minimum_headway(
    theta: float,
    *,
    tau: float = 0.1,
    kp: float = 0.2,
    kd: float = 0.7,
    sampling_time: float = 0.002,
    resolution: float = 1e-3,
) -> tuple[float, float]:
    """Smallest string-stable headway of Ploeg et al.'s CACC by :func:`string_stability`'s sweep.

    Parameters
    ----------
    theta : float
        Communication delay ``θ ≥ 0`` (s), rounded to whole samples.
    tau : float, default 0.1
        Engine lag (s).
    kp, kd : float, default 0.2, 0.7
        PD gains on the spacing error and its derivative.
    sampling_time : float, default 0.002
        ``T`` of the sampled loop (the module docstring gives the ``O(T)`` gap to continuous
        time).
    resolution : float, default 1e-3

    Returns
    -------
    (unstable, stable) : tuple of float
        As :func:`smallest_string_stable_headway`.
    """
    theta = check_real("theta", theta, low=0.0)
    model = PlatoonModel.actuator_lag(sampling_time, tau=tau)
    d = round(theta / model.sampling_time)
    return smallest_string_stable_headway(
        Topology.predecessor_following(2),
        model,
        [check_real("kp", kp), check_real("kd", kd), 0.0],
        delay_steps=d,
        filtered=True,
        resolution=resolution,
    )
