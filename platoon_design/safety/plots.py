"""Bode-style figure of the string's link gains ``|Γ_i(e^{jωT})|``.

matplotlib is imported when :func:`plot_link_gains` is called, never at package import.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import check_int
from . import _freq
from .analysis import _options, _parts, _spacing, error_system

__all__ = ["link_gains", "plot_link_gains"]


def link_gains(
    design,
    *,
    headway: float | None = None,
    feedforward: str | None = None,
    delay_steps: int | None = None,
    filtered: bool | None = None,
    spacing: str | None = None,
    n_freq: int = 400,
) -> tuple[np.ndarray, np.ndarray]:
    """``|Γ_i(e^{jωT})|`` on a logarithmic grid of ``ω`` (``Γ_1 = T_1``, ``Γ_i = T_i/T_{i−1}``).

    Parameters
    ----------
    design : GainDesign or StringStableDesign
    headway, feedforward, delay_steps, filtered, spacing : optional
        As in :func:`~platoon_design.safety.string_stability`.
    n_freq : int, default 400
        Grid points, ``ωT`` from ``10⁻³`` to ``π``.

    Returns
    -------
    omega : ndarray, shape (n_freq,)
        Frequencies (rad/s).
    gains : ndarray, shape (n_freq, N)
        ``|Γ_i|`` per follower.
    """
    topology, model, K = _parts(design)
    headway, feedforward, delay_steps, filtered = _options(
        design, headway, feedforward, delay_steps, filtered
    )
    spacing = _spacing(design, spacing)
    n_freq = check_int("n_freq", n_freq, low=2, high=100_000)
    system = error_system(
        topology,
        model,
        K,
        headway=headway,
        feedforward=feedforward,
        delay_steps=delay_steps,
        filtered=filtered,
        spacing=spacing,
    )
    theta = np.logspace(-3, math.log10(math.pi), n_freq)
    T = _freq.frequency_response(system, theta)
    return theta / model.sampling_time, _freq._ratios(T)


def plot_link_gains(design, *, links=None, ax=None, n_freq: int = 400, **options):
    """Plot ``|Γ_i(e^{jωT})|`` of the links ``i ≥ 2`` against ``ω`` with the line ``|Γ| = 1``.

    Parameters
    ----------
    design : GainDesign or StringStableDesign
    links : iterable of int, optional
        Followers ``i`` to draw (default: every ``i ≥ 2``, or ``1`` for a single follower).
    ax : matplotlib Axes, optional
        Draw into it (default: a new figure).
    n_freq : int, default 400
    **options
        ``headway``, ``feedforward``, ``delay_steps``, ``filtered``, ``spacing`` of
        :func:`link_gains`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    omega, gains = link_gains(design, n_freq=n_freq, **options)
    N = gains.shape[1]
    chosen = list(links) if links is not None else (list(range(2, N + 1)) or [1])
    for i in chosen:
        check_int("links", i, low=1, high=N)
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.0, 3.4), layout="constrained")
    else:
        fig = ax.figure
    for i in chosen:
        ax.semilogx(omega, gains[:, i - 1], lw=1.0, label=f"link {i}" if len(chosen) <= 8 else None)
    ax.axhline(1.0, color="0.3", ls="--", lw=0.8)
    ax.set_xlabel("ω (rad/s)")
    ax.set_ylabel("|Γ_i(e^{jωT})|")
    if len(chosen) <= 8:
        ax.legend(fontsize="small")
    return fig
