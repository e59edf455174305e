"""The tasks a sweep point can run: one API call per task, its result and flat metrics."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping

import numpy as np

from .._checks import check_int
from .._evaluation import (
    Evaluation,
    _gain_metrics,
    _gains_and_trigger,
    _scalars,
    _simulation_metrics,
    _to_dict,
    _triggering,
)
from ..attacks import AttackSequence
from ..config import Config, load_config
from ..config.schema import DEFAULTS, TASKS, _building
from ..errors import ConfigError

__all__ = ["TASKS", "Evaluation", "evaluate"]


def _design_metrics(gd) -> dict:
    """Flat metrics of a design, for every topology and model: the extreme eigenvalues of a
    directed ``H`` are complex, so a directed design reports the smallest and largest real
    part (``re_lambda_min``, ``re_lambda_max``) instead of ``lambda_min``/``lambda_max``."""
    region = gd.stability_region
    out = {
        **_gain_metrics(gd),
        "xi": gd.xi,
        "decay_rate": gd.decay_rate,
        "spectral_radius": gd.spectral_radius,
        "kv_low": None if region is None else region.kv_low,
        "kv_high": None if region is None else region.kv_high,
    }
    topo = gd.topology
    if topo.directed:
        re = np.real(topo.eigenvalues)
        out.update(directed=True, re_lambda_min=float(re.min()), re_lambda_max=float(re.max()))
    else:
        out.update(lambda_min=topo.lambda_min, lambda_max=topo.lambda_max)
    return out


def _batch_metrics(br) -> dict:
    first = br.consensus_first[np.isfinite(br.consensus_first)]
    stays = br.consensus_stays[np.isfinite(br.consensus_stays)]
    c = br.counts.mean(axis=1)
    out = {
        "scenarios": br.scenarios,
        "n": br.n,
        "steps": br.steps,
        "average_count": float(c.mean()),
        "consensus_reached": int(first.size),
        "consensus_first_median": float(np.median(first)) if first.size else math.nan,
        "consensus_first_max": float(first.max()) if first.size else math.nan,
        "consensus_stays_max": float(stays.max()) if stays.size else math.nan,
        "affected_fraction_mean": float(br.affected_fraction.mean()),
        "affected_fraction_max": float(br.affected_fraction.max()),
        "delta_star_max": float(br.delta_star.max()),
        "final_error_max": float(br.final_error.max()),
    }
    if br.max_ratio is not None:
        out["envelope_max_ratio"] = float(np.max(br.max_ratio))
        out["envelope_violating"] = br.num_violating
    return out


def _task_design(cfg: Config, seed: int) -> Evaluation:
    gd = cfg.gain_design()
    return Evaluation("design", _design_metrics(gd), gd, seed)


def _task_trigger(cfg: Config, seed: int) -> Evaluation:
    gd = cfg.gain_design()
    td = _triggering(cfg, gd)
    metrics = {"kp": gd.kp, "kv": gd.kv, **_scalars(_to_dict(td))}
    extra = {"gain_design": gd}
    budget = cfg.budget()
    if budget is not None:
        from ..triggering import secure_consensus

        with _building("budget", cfg.source, api=True):
            verdict = secure_consensus(td, budget, cfg.delta_star())
        metrics.update(_scalars(_to_dict(verdict), "secure_"))
        extra["verdict"] = verdict
    return Evaluation("trigger", metrics, td, seed, extra)


def _task_simulate(cfg: Config, seed: int) -> Evaluation:
    topo, gains, trigger, extra = _gains_and_trigger(cfg)
    rng = np.random.default_rng(seed)
    opts = cfg.simulation_options()
    attack = cfg.attack(opts.get("steps", 500))
    common = dict(trigger=trigger, attack=attack, rng=rng, model=cfg.model(), **opts)
    tol = cfg.get("simulation.consensus_tol", DEFAULTS["simulation.consensus_tol"])
    scenarios = cfg.get("simulation.scenarios")
    head = _gain_metrics(gains)
    if scenarios is None:
        res = _simulate_one(cfg, topo, gains, common)
        metrics = _simulation_metrics(res, tol)
    else:
        res = _simulate_many(cfg, topo, gains, common, scenarios, tol, extra)
        metrics = _batch_metrics(res)
    return Evaluation("simulate", {**head, **metrics}, res, seed, extra)


def _simulate_one(cfg: Config, topo, gains, common: dict):
    """One run of :func:`~platoon_design.simulation.simulate` (``common``: shared options)."""
    from ..simulation import simulate

    if cfg.get("simulation.envelope", DEFAULTS["simulation.envelope"]):
        raise ConfigError(
            f"{cfg.source}: simulation.envelope needs simulation.scenarios (a batch)",
            key="simulation.envelope",
            source=cfg.source,
        )
    x0 = cfg.initial_state(topo.n, common["rng"])
    with _building("simulation", cfg.source, api=True):
        return simulate(topo, gains, initial_state=x0, **common)


def _simulate_many(cfg: Config, topo, gains, common: dict, scenarios: int, tol, extra: dict):
    """A :func:`~platoon_design.simulation.simulate_batch` of ``scenarios`` runs."""
    from ..simulation import simulate_batch

    init = cfg.get("simulation.initial_state", DEFAULTS["simulation.initial_state"])
    if init == "random" or (init == "auto" and topo.n != 6):
        x0 = None  # simulate_batch draws one initial state per scenario with rng
    else:
        x0 = cfg.initial_state(topo.n, common["rng"])
    attack = common["attack"]
    envelope = None
    if cfg.get("simulation.envelope", DEFAULTS["simulation.envelope"]):
        envelope = _envelope(cfg, topo, gains, attack, extra)
    if attack is not None and isinstance(attack[0], AttackSequence):
        attack = ([attack[0]] * scenarios, attack[1])  # the same sequence in every scenario
    with _building("simulation", cfg.source, api=True):
        return simulate_batch(
            topo,
            gains,
            scenarios=scenarios,
            initial_state=x0,
            envelope=envelope,
            consensus_tol=tol,
            **{**common, "attack": attack},
        )


def _envelope(cfg: Config, topo, gains, attack, extra: dict):
    """The certified envelope of a batch: from the designed trigger, else from the gains."""
    from ..simulation import Envelope

    if "triggering" in extra:
        return Envelope.from_design(extra["triggering"])
    if hasattr(gains, "P"):
        return Envelope.from_gains(topo, gains, None if attack is None else attack[1])
    raise ConfigError(
        f"{cfg.source}: simulation.envelope needs a certified gain, not gains.K",
        key="simulation.envelope",
        source=cfg.source,
    )


def _search_metrics(res) -> dict:
    best = res.best
    return {
        "n": res.n,
        "lambda_max": res.lambda_max,
        "lambda_min": res.lambda_min,
        "lower_bound": res.lower_bound,
        "gap": res.gap,
        "proven_optimal": res.proven_optimal,
        "method": res.method,
        "nodes_explored": res.nodes_explored,
        "candidates": len(res.candidates),
        "num_links": best.num_links,
        "links": " ".join(f"{i}-{j}" for i, j in best.links),
    }


def _task_search(cfg: Config, seed: int) -> Evaluation:
    from ..mitigation import search_topologies

    n = cfg.get("topology.n", DEFAULTS["topology.n"])
    limits, opts = cfg.limits(), cfg.search_options()
    with _building("search", cfg.source, api=True):
        res = search_topologies(n, limits, **opts)
    return Evaluation("search", _search_metrics(res), res, seed)


def _task_mitigate(cfg: Config, seed: int) -> Evaluation:
    from ..attacks import GainAttack
    from ..mitigation import mitigate

    if cfg.get("attack.targets") is not None:
        raise ConfigError(
            f"{cfg.source}: attack.targets is not used by mitigate (Lemma 1's target assumes "
            "every follower is attacked)",
            key="attack.targets",
            source=cfg.source,
        )
    gd = cfg.gain_design()
    kv_att = cfg.attacked_kv(gd)
    limits, opts = cfg.limits(), cfg.mitigate_options()
    with _building("mitigate", cfg.source, api=True):
        res = mitigate(gd, limits, attack=GainAttack(attacked_kv=kv_att), **opts)
    metrics = {
        "kp": gd.kp,
        "kv": gd.kv,
        **_scalars(_to_dict(res)),
        "stable_under_attack": res.stable_under_attack,
        "proven_optimal": res.search.proven_optimal,
        "window_rule": res.window.get("rule"),
        "links": " ".join(f"{i}-{j}" for i, j in res.topology.links),
    }
    return Evaluation("mitigate", metrics, res, seed, {"gain_design": gd})


def _task_sumo(cfg: Config, seed: int) -> Evaluation:
    from ..sumo.task import task_sumo

    return task_sumo(cfg, seed)


_RUNNERS = {
    "design": _task_design,
    "trigger": _task_trigger,
    "simulate": _task_simulate,
    "search": _task_search,
    "mitigate": _task_mitigate,
    "sumo": _task_sumo,
}


def evaluate(config, *, task: str | None = None, seed: int | None = None) -> Evaluation:
    """Run one task on a configuration: the Python side of every CLI subcommand.

    Parameters
    ----------
    config : Config, dict or path
        The configuration (a path is read with :func:`~platoon_design.config.load_config`).
    task : {"design", "trigger", "simulate", "search", "mitigate", "sumo"}, optional
        Default: ``sweep.task``, else ``"simulate"``.

        * ``design``: :func:`~platoon_design.design_gains` (metrics: ``kp``, ``kv``, ``xi``,
          ``decay_rate``, ``spectral_radius``, Lemma 1's ``kv_low``/``kv_high``, ``λ`` extremes);
        * ``trigger``: ``design_triggering`` on the gain design, and ``secure_consensus``
          with ``[budget]`` when given (metrics: the design's scalar fields, the verdict's
          prefixed ``secure_``);
        * ``simulate``: :func:`~platoon_design.simulation.simulate`, or
          :func:`~platoon_design.simulation.simulate_batch` when ``simulation.scenarios`` is
          set (metrics: broadcasts, consensus times, J, attacked/affected steps, Δ*, final
          error; batch: their distribution and the envelope check);
        * ``search``: ``search_topologies`` for ``topology.n`` under ``[limits]``;
        * ``mitigate``: ``mitigate`` of the gain design against ``[attack]``'s ``k_v``;
        * ``sumo``: ``platoon_design.sumo.simulate_sumo`` on the ``simulate`` sections plus
          ``[sumo]`` (metrics of ``simulate`` plus SUMO's gaps, collisions, braking).
    seed : int, optional
        Seed of the random draws (random initial states, attack sequences drawn from a
        budget). Default: ``simulation.seed``, else 0.

    Returns
    -------
    Evaluation

    Examples
    --------
    >>> ev = evaluate({"topology": {"n": 4}, "design": {"xi": 0.99}}, task="design")
    >>> ev.metrics["kv_low"] < ev.metrics["kv"] < ev.metrics["kv_high"]  # Lemma 1 window
    True
    >>> ev.metrics["spectral_radius"] < 1
    True
    """
    cfg = _as_config(config)
    task = task or cfg.get("sweep.task", DEFAULTS["sweep.task"])
    if task not in _RUNNERS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    seed = (
        cfg.get("simulation.seed", DEFAULTS["simulation.seed"])
        if seed is None
        else check_int("seed", seed, low=0)
    )
    return _RUNNERS[task](cfg, seed)


def _as_config(config) -> Config:
    if isinstance(config, Config):
        return config
    if isinstance(config, Mapping):
        return Config.from_dict(config)
    if isinstance(config, (str, os.PathLike)):
        return load_config(config)
    raise TypeError(f"config must be a Config, dict or path, got {type(config).__name__}")
