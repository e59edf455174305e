"""Figures of a :class:`~platoon_design.simulation.SimulationResult` (the paper's Figs. 5–8, 10).

matplotlib is imported when a function is called, never at package import. Every function
takes an optional ``ax`` (draws into it) and returns the :class:`matplotlib.figure.Figure`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "plot_attack",
    "plot_spacing_errors",
    "plot_thresholds",
    "plot_triggers",
    "plot_velocity_errors",
]


def _axes(ax, *, figsize=(7.0, 3.2)):
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    else:
        fig = ax.figure
    return fig, ax


def _mark_switches(ax, result) -> None:
    for s in result.switches:
        ax.axvline(s.at_step * result.sampling_time, color="0.3", ls="--", lw=0.8)


def plot_attack(result, ax=None):
    """Attack active (top) and platoon-level affected interval Ψ̃ (bottom) versus time."""
    fig, ax = _axes(ax, figsize=(7.0, 2.4))
    t = np.arange(result.steps) * result.sampling_time
    ax.step(
        t, result.attack_mask.astype(float), where="post", color="tab:red", label="attack active"
    )
    ax.step(
        t,
        result.affected_any.astype(float) * 0.5,
        where="post",
        color="tab:orange",
        label="affected",
        alpha=0.8,
    )
    ax.set_yticks([0, 0.5, 1], ["off", "affected", "attack"])
    ax.set_xlabel("time (s)")
    ax.set_title("attack sequence")
    ax.legend(loc="upper right", fontsize="small")
    _mark_switches(ax, result)
    return fig


def _per_vehicle(result, values, ylabel, title, ax):
    fig, ax = _axes(ax)
    t = result.times
    for i in range(values.shape[1]):
        ax.plot(
            t, values[:, i], lw=1.0, label=f"vehicle {i + 1}" if values.shape[1] <= 12 else None
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if values.shape[1] <= 12:
        ax.legend(fontsize="small", ncol=2)
    _mark_switches(ax, result)
    return fig


def plot_velocity_errors(result, ax=None):
    """Velocity errors ``v_i − v_0`` (Figs. 6a, 7a, 10a)."""
    return _per_vehicle(result, result.velocity_errors, "v_i − v_0 (m/s)", "velocity errors", ax)


def plot_spacing_errors(result, ax=None):
    """Spacing errors ``p_i − p_0 + i·d`` (Figs. 6b, 7b, 10b)."""
    return _per_vehicle(result, result.spacing_errors, "p_i − p_0 + i·d (m)", "spacing errors", ax)


def plot_triggers(result, ax=None):
    """Raster of broadcast instants (``t ≥ 1``), one row per follower (Fig. 7, right)."""
    fig, ax = _axes(ax, figsize=(7.0, 0.4 * result.n + 1.2))
    T = result.sampling_time
    rows = [np.flatnonzero(result.triggers[1:, i]) * T + T for i in range(result.n)]
    ax.eventplot(rows, lineoffsets=np.arange(1, result.n + 1), linelengths=0.7, linewidths=0.6)
    ax.set_yticks(np.arange(1, result.n + 1))
    ax.set_ylabel("vehicle")
    ax.set_xlabel("time (s)")
    ax.set_title(f"broadcast instants (average {result.average_count:.1f} per vehicle)")
    _mark_switches(ax, result)
    return fig


def plot_thresholds(result, ax=None):
    """Dynamic thresholds ``μ_i(t)`` on a log scale (Fig. 8)."""
    if result.mu is None:
        raise ValueError("plot_thresholds needs a result of the dynamic rule (result.mu is None)")
    fig = _per_vehicle(result, result.mu, "μ_i(t)", "dynamic thresholds", ax)
    fig.axes[0].set_yscale("log")
    return fig
