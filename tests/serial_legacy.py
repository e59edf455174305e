"""Frozen copy of the hand-written ``to_dict`` methods as they were at commit fee8404.

Generated once by an AST extraction (the bodies are verbatim, nested ``x.to_dict()`` calls
become ``legacy(x)``); tests/test_serial.py checks that the codec in ``platoon_design._serial``
writes exactly the JSON these wrote. Do not edit: it is the reference, not the code under test. One deliberate change since:
``ToleranceResult.solver_stats`` is a :class:`SolverStats` (issue 11), written by its own
``to_dict``.
"""

# ruff: noqa
import copy
import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict

import numpy as np


def _arr_simulation_result(a):
    return None if a is None else np.asarray(a).tolist()


def _jsonable_simulation_triggers(value):
    return value if isinstance(value, float) else value.tolist()


def _to_dict_sweep(obj):
    if hasattr(obj, "to_dict"):
        return legacy(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def _clean_sweep(value):
    """Plain JSON: numpy scalars → Python, non-finite floats → ``None``."""
    if isinstance(value, Mapping):
        return {str(k): _clean_sweep(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_clean_sweep(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def _arr_synthesis(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


def _sigma_json_tolerance_certificates(sigma):
    return sigma.tolist() if isinstance(sigma, np.ndarray) else float(sigma)


def _arr_triggering_certificates(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


def _jsonable_triggering_design(v):
    """Replace non-finite floats by ``None`` and numpy scalars/arrays by Python objects (recursive)."""
    if isinstance(v, dict):
        return {str(k): _jsonable_triggering_design(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable_triggering_design(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable_triggering_design(v.tolist())
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _arr_triggering_design(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


def _attacks__AttackBudget(self):
    return {"zeta0": self.zeta0, "tau0": self.tau0, "F0": self.F0, "f0": self.f0}


def _attacks__GainAttack(self):
    return {
        "attacked_kv": self.attacked_kv,
        "gain_offset": self.gain_offset,
        "targets": None if self.targets is None else list(self.targets),
    }


def _attacks__AttackSequence(self):
    return {
        "intervals": [list(iv) for iv in self.intervals],
        "steps": self.steps,
        "sampling_time": self.sampling_time,
    }


def _config__Config(self):
    """The sections and keys given, as plain JSON data (a copy)."""
    return copy.deepcopy(self.data)


def _lmi__SolverStats(self):
    return asdict(self)


def _mitigation_bounds__RelaxationBound(self):
    return {
        "value": self.value,
        "certified": self.certified,
        "status": self.status,
        "solve_time": self.solve_time,
        "weights": list(self.weights),
        "details": dict(self.details),
    }


def _mitigation_limits__BandwidthLimits(self):
    """JSON-serialisable representation."""
    return {
        "comm_range": self.comm_range,
        "max_degree": self.max_degree,
        "leader_fanout": self.leader_fanout,
        "max_links": self.max_links,
        "forbidden_links": [list(p) for p in self.forbidden_links],
        "required_links": [list(p) for p in self.required_links],
    }


def _mitigation_mitigate__MitigationResult(self):
    return {
        "topology": legacy(self.topology),
        "lambda_max": self.lambda_max,
        "lambda_min": self.lambda_min,
        "lambda_max_target": self.lambda_max_target,
        "margin": self.margin,
        "kv_attacked": self.kv_attacked,
        "kv_high": self.kv_high,
        "attacked_spectral_radius": self.attacked_spectral_radius,
        "nominal_spectral_radius": self.nominal_spectral_radius,
        "original_attacked_spectral_radius": self.original_attacked_spectral_radius,
        "window": dict(self.window),
        "search": legacy(self.search),
    }


def _mitigation_search__TopologyCandidate(self):
    return {
        "topology": legacy(self.topology),
        "lambda_min": self.lambda_min,
        "lambda_max": self.lambda_max,
    }


def _mitigation_search__TopologySearchResult(self):
    return {
        "n": self.n,
        "limits": legacy(self.limits),
        "lambda_min_floor": self.lambda_min_floor,
        "candidates": [legacy(c) for c in self.candidates],
        "lower_bound": self.lower_bound,
        "bounds": dict(self.bounds),
        "method": self.method,
        "nodes_explored": self.nodes_explored,
        "proven_optimal": self.proven_optimal,
        "complete": self.complete,
        "num_candidate_links": self.num_candidate_links,
        "elapsed": self.elapsed,
        "time_limit_reached": self.time_limit_reached,
    }


def _mitigation_search__ParetoFront(self):
    return {
        "n": self.n,
        "limits": legacy(self.limits),
        "points": [legacy(p) for p in self.points],
        "method": self.method,
        "proven": self.proven,
        "nodes_explored": self.nodes_explored,
        "elapsed": self.elapsed,
        "time_limit_reached": self.time_limit_reached,
    }


def _model__PlatoonModel(self):
    """JSON-serialisable representation."""
    return {"sampling_time": self.sampling_time}


def _simulation_batch__Envelope(self):
    return {
        "P": self.P.tolist(),
        "alpha": self.alpha,
        "gamma": self.gamma,
        "mu_weight": self.mu_weight,
        "gain_attack": None if self.gain_attack is None else legacy(self.gain_attack),
        "trigger": None if self.trigger is None else legacy(self.trigger),
        "certified": self.certified,
        "source": self.source,
    }


def _simulation_batch__BatchResult(self):
    def lst(a):
        return None if a is None else np.asarray(a).tolist()

    return {
        "consensus_first": lst(self.consensus_first),
        "consensus_stays": lst(self.consensus_stays),
        "counts": lst(self.counts),
        "attack_masks": lst(self.attack_masks),
        "affected_fraction": lst(self.affected_fraction),
        "delta_star": lst(self.delta_star),
        "final_error": lst(self.final_error),
        "max_ratio": lst(self.max_ratio),
        "violations": lst(self.violations),
        "envelope": None if self.envelope is None else legacy(self.envelope),
        "trigger": legacy(self.trigger),
        "steps": self.steps,
        "sampling_time": self.sampling_time,
        "consensus_tol": self.consensus_tol,
        "hold": self.hold,
        "control": self.control,
        "elapsed": self.elapsed,
    }


def _simulation_result__SimulationResult(self):
    """JSON-serialisable dictionary; :meth:`from_dict` inverts it."""
    return {
        "states": _arr_simulation_result(self.states),
        "tracking_errors": _arr_simulation_result(self.tracking_errors),
        "triggers": _arr_simulation_result(self.triggers),
        "mu": _arr_simulation_result(self.mu),
        "attack_mask": _arr_simulation_result(self.attack_mask),
        "attacked": _arr_simulation_result(self.attacked),
        "affected": _arr_simulation_result(self.affected),
        "delta_star": self.delta_star,
        "forced_steps": list(self.forced_steps),
        "topology": legacy(self.topology),
        "switches": [legacy(s) for s in self.switches],
        "K": _arr_simulation_result(self.K),
        "kv_attacked": self.kv_attacked,
        "trigger": legacy(self.trigger),
        "sequence": None if self.sequence is None else legacy(self.sequence),
        "gain_attack": None if self.gain_attack is None else legacy(self.gain_attack),
        "steps": self.steps,
        "sampling_time": self.sampling_time,
        "spacing": self.spacing,
        "hold": self.hold,
        "control": self.control,
    }


def _simulation_triggers__StaticTrigger(self):
    return {"scheme": "static", "sigma": _jsonable_simulation_triggers(self.sigma)}


def _simulation_triggers__DynamicTrigger(self):
    return {
        "scheme": "dynamic",
        **{
            k: _jsonable_simulation_triggers(v)
            for k, v in {
                "sigma": self.sigma,
                "rho": self.rho,
                "vartheta": self.vartheta,
                "theta": self.theta,
                "mu0": self.mu0,
            }.items()
        },
    }


def _simulation_triggers__PeriodicTrigger(self):
    return {"scheme": "periodic"}


def _simulation_triggers__TopologySwitch(self):
    return {"at_step": self.at_step, "topology": legacy(self.topology)}


def _sweep__Evaluation(self):
    """JSON-serialisable: task, seed, metrics, ``legacy(result)`` and extras."""
    return {
        "task": self.task,
        "seed": self.seed,
        "metrics": _clean_sweep(self.metrics),
        "result": _to_dict_sweep(self.result),
        "extra": {k: _to_dict_sweep(v) for k, v in self.extra.items()},
    }


def _sweep__SweepTask(self):
    return {
        "index": self.index,
        "repeat": self.repeat,
        "values": dict(self.values),
        "seed": self.seed,
        "key": self.key,
    }


def _sweep__SweepResult(self):
    return {
        "output": self.output,
        "total": self.total,
        "skipped": self.skipped,
        "computed": self.computed,
        "errors": self.errors,
        "elapsed": self.elapsed,
        "backend": self.backend,
        "workers": self.workers,
        "sweep_hash": self.sweep_hash,
    }


def _synthesis__StabilityRegion(self):
    return {
        "kp": self.kp,
        "kv_low": self.kv_low,
        "kv_high": self.kv_high,
        "lambda_max": self.lambda_max,
        "sampling_time": self.sampling_time,
    }


def _synthesis__GainDesign(self):
    """JSON-serialisable dictionary; :meth:`from_dict` inverts it."""
    return {
        "K": _arr_synthesis(self.K),
        "P": _arr_synthesis(self.P),
        "method": self.method,
        "topology": legacy(self.topology),
        "model": legacy(self.model),
        "decay_rate": self.decay_rate,
        "spectral_radius": self.spectral_radius,
        "stability_region": legacy(self.stability_region),
        "W": _arr_synthesis(self.W),
        "xi": self.xi,
        "xi_window": None
        if self.xi_window is None
        else {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.xi_window.items()},
        "spectrum": self.spectrum,
        "attack_margin": self.attack_margin,
        "margins": dict(self.margins),
        "solver_stats": None if self.solver_stats is None else legacy(self.solver_stats),
    }


def _tolerance_api__ToleranceResult(self):
    return {
        "family": self.family,
        "query": dict(self.query),
        "query_budget": self.query_budget,
        "status": self.status,
        "certified_budget": self.certified_budget,
        "falsified_budget": self.falsified_budget,
        "certified_class": None if self.certified_class is None else dict(self.certified_class),
        "falsified_class": None if self.falsified_class is None else dict(self.falsified_class),
        "one_step_budget": self.one_step_budget,
        "one_step_limit": self.one_step_limit,
        "certificates": [legacy(c) for c in self.certificates],
        "counterexamples": [legacy(c) for c in self.counterexamples],
        "sigma": self.sigma.tolist() if isinstance(self.sigma, np.ndarray) else self.sigma,
        "attacked_kv": self.attacked_kv,
        "targets": None if self.targets is None else list(self.targets),
        "method": self.method,
        "K": self.K.tolist(),
        "topology": legacy(self.topology),
        "model": legacy(self.model),
        "timings": dict(self.timings),
        # issue 11 ("SolverStats everywhere"): a SolverStats now, a plain dict at fee8404
        "solver_stats": legacy(self.solver_stats)
        if hasattr(self.solver_stats, "to_dict")
        else dict(self.solver_stats),
        "notes": list(self.notes),
    }


def _tolerance_api__ToleranceSweep(self):
    return {
        "over": self.over,
        "values": list(self.values),
        "results": [legacy(r) for r in self.results],
    }


def _tolerance_certificates__EpisodeCertificate(self):
    return {
        "family": self.family,
        "method": self.method,
        "block": self.block,
        "eigenvalue": None if math.isnan(self.eigenvalue) else self.eigenvalue,
        "klass": dict(self.klass),
        "sigma": _sigma_json_tolerance_certificates(self.sigma),
        "nodes": list(self.nodes),
        "edges": [list(e) for e in self.edges],
        "factors": self.factors.tolist(),
        "P": self.P.tolist(),
        "multipliers": None if self.multipliers is None else self.multipliers.tolist(),
        "S": self.S.tolist(),
        "G": self.G.tolist(),
        "ES": self.ES.tolist(),
        "EG": self.EG.tolist(),
        "Q": self.Q.tolist(),
        "launch_rate": self.launch_rate,
        "contraction": self.contraction.tolist(),
    }


def _tolerance_classes__DwellTime(self):
    return {"max_attack": self.max_attack, "min_gap": self.min_gap}


def _tolerance_search__Counterexample(self):
    return {
        "family": self.family,
        "sequence": legacy(self.sequence),
        "word": [list(e) for e in self.word],
        "period": self.period,
        "periods": self.periods,
        "targets": None if self.targets is None else list(self.targets),
        "attacked_kv": self.attacked_kv,
        "K": self.K.tolist(),
        "topology": legacy(self.topology),
        "model": legacy(self.model),
        "sigma": self.sigma,
        "initial_state": self.initial_state.tolist(),
        "spacing": self.spacing,
        "spectral_radius": self.spectral_radius,
        "block": self.block,
        "eigenvalue": None if math.isnan(self.eigenvalue) else self.eigenvalue,
        "predicted_norms": self.predicted_norms.tolist(),
        "kind": self.kind,
        "within": dict(self.within),
    }


def _topology__Topology(self):
    """JSON-serialisable representation (links include the pins)."""
    return {
        "n": self.n,
        "links": [list(ij) for ij in self.links],
        "weights": list(self.weights),
    }


def _triggering_certificates__Certificate(self):
    return {
        "sigma": self.sigma,
        "scheme": self.scheme,
        "multipliers": self.multipliers,
        "alpha": self.alpha,
        "gamma": self.gamma,
        "budget": self.budget,
        "P": _arr_triggering_certificates(self.P),
        "multipliers_decay": _arr_triggering_certificates(self.multipliers_decay),
        "multipliers_growth": _arr_triggering_certificates(self.multipliers_growth),
        "mu_weight": self.mu_weight,
        "margins": dict(self.margins),
        "solver_stats": None if self.solver_stats is None else legacy(self.solver_stats),
    }


def _triggering_design__TriggeringDesign(self):
    """JSON-serialisable dictionary (non-finite numbers become ``None``)."""
    d = {
        "scheme": self.scheme,
        "certificate": self.certificate,
        "objective": self.objective,
        "sigma": self.sigma,
        "alpha": self.alpha,
        "gamma": self.gamma,
        "budget": self.budget,
        "P": _arr_triggering_design(self.P),
        "gain_design": legacy(self.gain_design),
        "attack": None if self.attack is None else legacy(self.attack),
        "multipliers": self.multipliers,
        "s1": self.s1,
        "s2": self.s2,
        "s3": self.s3,
        "beta": self.beta,
        "W1": self.W1,
        "W2": self.W2,
        "partial": self.partial,
        "rho": self.rho,
        "vartheta": self.vartheta,
        "theta": self.theta,
        "mu0": self.mu0,
        "sound": self.sound,
        "caveat": self.caveat,
        "conditions": self.conditions,
        "paper": None if self.paper is None else legacy(self.paper),
        "multipliers_decay": _arr_triggering_design(self.multipliers_decay),
        "multipliers_growth": _arr_triggering_design(self.multipliers_growth),
        "margins": self.margins,
        "solver_stats": None if self.solver_stats is None else legacy(self.solver_stats),
        "alpha_per_second": self.alpha_per_second,
        "gamma_per_second": self.gamma_per_second,
    }
    return _jsonable_triggering_design(d)


def _triggering_design__SecureConsensusVerdict(self):
    d = {k: getattr(self, k) for k in self.__dataclass_fields__}
    d["budget"] = legacy(self.budget)
    return _jsonable_triggering_design(d)


def _triggering_paper__PaperFigures(self):
    d = asdict(self)
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


_BY_NAME = {
    "AttackBudget": _attacks__AttackBudget,
    "GainAttack": _attacks__GainAttack,
    "AttackSequence": _attacks__AttackSequence,
    "Config": _config__Config,
    "SolverStats": _lmi__SolverStats,
    "RelaxationBound": _mitigation_bounds__RelaxationBound,
    "BandwidthLimits": _mitigation_limits__BandwidthLimits,
    "MitigationResult": _mitigation_mitigate__MitigationResult,
    "TopologyCandidate": _mitigation_search__TopologyCandidate,
    "TopologySearchResult": _mitigation_search__TopologySearchResult,
    "ParetoFront": _mitigation_search__ParetoFront,
    "PlatoonModel": _model__PlatoonModel,
    "Envelope": _simulation_batch__Envelope,
    "BatchResult": _simulation_batch__BatchResult,
    "SimulationResult": _simulation_result__SimulationResult,
    "StaticTrigger": _simulation_triggers__StaticTrigger,
    "DynamicTrigger": _simulation_triggers__DynamicTrigger,
    "PeriodicTrigger": _simulation_triggers__PeriodicTrigger,
    "TopologySwitch": _simulation_triggers__TopologySwitch,
    "Evaluation": _sweep__Evaluation,
    "SweepTask": _sweep__SweepTask,
    "SweepResult": _sweep__SweepResult,
    "StabilityRegion": _synthesis__StabilityRegion,
    "GainDesign": _synthesis__GainDesign,
    "ToleranceResult": _tolerance_api__ToleranceResult,
    "ToleranceSweep": _tolerance_api__ToleranceSweep,
    "EpisodeCertificate": _tolerance_certificates__EpisodeCertificate,
    "DwellTime": _tolerance_classes__DwellTime,
    "Counterexample": _tolerance_search__Counterexample,
    "Topology": _topology__Topology,
    "Certificate": _triggering_certificates__Certificate,
    "TriggeringDesign": _triggering_design__TriggeringDesign,
    "SecureConsensusVerdict": _triggering_design__SecureConsensusVerdict,
    "PaperFigures": _triggering_paper__PaperFigures,
}


def legacy(obj):
    """The JSON data the old hand-written ``to_dict`` of ``type(obj)`` gave."""
    return _BY_NAME[type(obj).__name__](obj)
