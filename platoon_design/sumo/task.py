"""The ``sumo`` task of a sweep point and of ``platoon-design sumo``: :func:`simulate_sumo` on
a configuration, the same sections as the ``simulate`` task plus ``[sumo]``.

``[sumo]`` keys: ``model_lag`` (s; absent = fidelity (a)), ``max_accel``, ``max_decel``
(m/s², fidelity (b)), ``vehicle_length`` (m), ``emergency_decel`` (m/s²),
``stop_at_collision`` (bool), ``output_dir`` (keep the scenario there) and ``fcd`` (bool,
write the ``.fcd.xml`` trace into ``output_dir``).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["SUMO_KEYS", "task_sumo"]

#: The keys of ``[sumo]`` and the :func:`simulate_sumo` parameters they set.
SUMO_KEYS = (
    "model_lag",
    "max_accel",
    "max_decel",
    "vehicle_length",
    "emergency_decel",
    "stop_at_collision",
    "output_dir",
    "fcd",
)


def sumo_metrics(res) -> dict:
    """SUMO's own scalars of a :class:`SumoResult` (added to the simulation metrics)."""
    return {
        "fidelity": res.fidelity,
        "model_lag": res.model_lag,
        "min_gap": res.min_gap,
        "collisions": len(res.collisions),
        "first_collision_step": res.collisions[0][0] if res.collisions else -1,
        "emergency_braking": res.num_emergency_braking,
        "max_abs_acceleration": res.max_abs_acceleration,
        "standstill_steps": int(res.standstill.any(axis=1).sum()),
    }


def task_sumo(cfg, seed: int):
    """Run :func:`~platoon_design.sumo.simulate_sumo` on a configuration.

    Parameters
    ----------
    cfg : Config
        The configuration (``[model]``, ``[topology]``, ``[design]`` or ``[gains]``,
        ``[trigger]``, ``[attack]``, ``[budget]``, ``[simulation]``, ``[sumo]``).
    seed : int
        Seed of the random draws (initial state, attack sequence from a budget).

    Returns
    -------
    Evaluation
        Task ``"sumo"``; metrics: those of the ``simulate`` task plus ``fidelity``,
        ``model_lag``, ``min_gap``, ``collisions``, ``first_collision_step``,
        ``emergency_braking``, ``max_abs_acceleration``, ``standstill_steps``.
    """
    from .._evaluation import Evaluation, _gain_metrics, _gains_and_trigger, _simulation_metrics
    from ..config.schema import DEFAULTS, SCHEMA, _building
    from .run import simulate_sumo

    topo, gains, trigger, extra = _gains_and_trigger(cfg)
    if cfg.get("simulation.scenarios") is not None:
        raise ConfigError(
            f"{cfg.source}: simulation.scenarios (a batch) is not supported by the sumo task; "
            "run one scenario per point",
            key="simulation.scenarios",
            source=cfg.source,
        )
    rng = np.random.default_rng(seed)
    opts = cfg.simulation_options()
    attack = cfg.attack(opts.get("steps", 500))
    tol = cfg.get("simulation.consensus_tol", DEFAULTS["simulation.consensus_tol"])
    sumo_opts = cfg.section("sumo") if "sumo" in SCHEMA else {}
    x0 = cfg.initial_state(topo.n, rng)
    with _building("sumo", cfg.source, api=True):
        res = simulate_sumo(
            gains,
            topology=topo,
            model=None if hasattr(gains, "model") else cfg.model(),
            trigger=trigger,
            attack=attack,
            initial_state=x0,
            rng=rng,
            **opts,
            **sumo_opts,
        )
    metrics = {
        **_gain_metrics(gains),
        **_simulation_metrics(res, tol),
        **sumo_metrics(res),
    }
    return Evaluation("sumo", metrics, res, seed, extra)
