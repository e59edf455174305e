r"""Configuration files (TOML or JSON) → the toolbox's objects, strict about every key.

A configuration is a table of sections; each section configures one object of the pipeline.
Every key is optional; a missing key takes the default of the API it feeds. Unknown sections,
unknown keys and values of the wrong type are errors (:class:`~platoon_design.errors.ConfigError`)
whose message names the file and the dotted key, e.g. ``run.toml: design.xi must be a real
number, got str 'abc'``. JSON ``null`` means "not given". Relative paths (``gains.file``)
are resolved against the directory of the configuration file.

Rules that keep hostile input bounded and the command line consistent:

* an integer key takes an integer, never a float such as ``10.0`` (the Python API's rule:
  ``Topology.bidirectional(6.0)`` is a ``TypeError`` too);
* files are read only with a ``.toml``/``.json`` suffix, only if regular, and never past
  16 MiB (``gains.file`` likewise); nesting too deep for Python is a ``ConfigError``
  naming the file; messages echo at most a short prefix of an unknown key;
* a design read from ``gains.file`` brings its topology and model: a ``[topology]`` or
  ``[model]`` that builds another one is refused by name;
* :meth:`Config.overridden` (what command-line flags use) sets keys and clears the keys
  they exclude (``gains.file`` clears ``[design]``, ``attack.attacked_kv`` clears
  ``attack.gain_offset``, a topology kind clears the keys only other kinds read, ...; see
  :func:`platoon_design.config.overrides.excluded`).

Sections and keys (defaults in brackets)
----------------------------------------
``[model]``
    ``kind`` ["euler"]: ``"euler"`` (the paper's), ``"zoh"`` (exact double integrator),
    ``"lag"`` (actuator lag with ``tau`` [0.5] s), ``"matrices"`` (discrete ``A``, ``B``) or
    ``"continuous"`` (``A``, ``B`` of ``ẋ = Ax + Bu``, sampled by ZOH); ``sampling_time``
    [0.2] (required with ``A``, ``B``) → :class:`~platoon_design.PlatoonModel`. With
    ``gains.file`` and no ``[model]``: the design's model (another one is refused).
``[topology]``
    ``kind`` ["bidirectional"]: ``"bidirectional"``, ``"bidirectional_leader"``, ``"pf"``,
    ``"plf"`` (``r`` [1] predecessors (and the leader), directed), ``"tpf"``, ``"tplf"``
    (``r = 2``), ``"edges"`` or ``"laplacian"``; ``n`` [6] followers; ``edges`` (list of
    ``[i, j]`` or ``[i, j, w]``, ``0`` = leader) for ``kind = "edges"``; ``laplacian``
    (``(N+1)×(N+1)`` matrix) for ``kind = "laplacian"``; ``directed`` [false]: the edges
    are arcs ``i → j`` / the Laplacian is the in-degree one → :class:`~platoon_design.Topology`.
    With ``gains.file`` and no ``[topology]``: the design's topology (another one is
    refused by name).
``[design]``
    ``method`` ["riccati"], ``xi``, ``W`` (number or 2×2 matrix), ``spectrum`` ["laplacian"],
    ``attack_margin`` [0], ``solver`` ["CLARABEL"], ``tol`` [1e-4] → the keyword arguments of
    :func:`~platoon_design.design_gains`.
``[gains]``
    Instead of ``[design]``: ``file`` (a :class:`~platoon_design.GainDesign` JSON, e.g. the
    output of ``platoon-design design --output``) or ``K`` (``[k_p, k_v]``, a bare gain: enough
    to simulate, not to design a trigger).
``[trigger]``
    ``scheme`` ["static"]: ``"static"``, ``"dynamic"`` or ``"periodic"``; ``sigma``, ``rho``,
    ``vartheta``, ``theta``, ``mu0`` (numbers or one per follower) → the simulator's
    broadcast rule; ``design`` [false]: when true (and always for ``platoon-design
    trigger``) the rule is designed by ``platoon_design.triggering.design_triggering`` with
    every key of the section as its keyword arguments (``objective``, ``certificate``,
    ``sigma``, ``multipliers``, ``partial``, ``W1``, ``beta``, ``rho``, ``vartheta``,
    ``theta``, ``mu0``, ``solver``, ``tol``). Without a ``[trigger]`` section the simulator
    broadcasts every step.
``[attack]``
    ``attacked_kv`` or ``gain_offset`` [``attacked_kv = 3.25``], ``targets`` [every follower]
    → :class:`~platoon_design.GainAttack`; ``sequence`` ["reference"]: ``"none"``,
    ``"reference"`` (12 steps every 100), ``"periodic"`` (``period``, ``length``, ``offset``,
    ``count``), ``"intervals"`` (``intervals = [[start, stop], ...]``), ``"persistent"``
    (from ``start_step`` to the end) or ``"random"`` (drawn from ``[budget]`` with the seed)
    → :class:`~platoon_design.AttackSequence`. Without an ``[attack]`` section: no attack.
``[budget]``
    ``preset`` (``"paper_example1"``) and/or ``zeta0``, ``tau0``, ``F0``, ``f0`` (keys given
    override the preset) → :class:`~platoon_design.AttackBudget`; ``delta_star`` [0] (s) for
    the secure-consensus verdict.
``[simulation]``
    ``steps`` [500], ``spacing`` [20], ``hold`` ["predictor"], ``control`` ["every_step"],
    ``initial_state`` ["auto": the paper's for N = 6, else random], or ``"paper"``,
    ``"random"`` or an ``(N+1)×2`` matrix; ``seed`` [0]; ``switch`` (list of tables with
    ``at_step`` and topology keys); ``scenarios`` (a batch of random scenarios, Monte Carlo);
    ``envelope`` [false] (batch: compare ``V(t)`` with the certified envelope);
    ``consensus_tol`` [1e-2].
``[limits]``
    ``comm_range``, ``max_degree``, ``leader_fanout``, ``max_links``, ``forbidden_links``,
    ``required_links`` → ``platoon_design.mitigation.BandwidthLimits``.
``[search]``
    ``lambda_min_floor``, ``top`` [10], ``method`` ["auto"], ``time_limit`` → the options of
    ``search_topologies``.
``[mitigate]``
    ``keep_consensus_window`` [true] → the option of ``mitigate`` (the attacked gain is
    ``[attack]``'s).
``[codesign]``
    The ``codesign`` command (``platoon-design codesign``): the options of
    ``platoon_design.codesign.co_design`` — ``objective`` ["min_broadcasts"], ``gain`` (a
    fixed gain or candidate gains, one row each), ``budget`` (required affected fraction;
    a ``[budget]`` section instead gives an attack budget), ``required_decay`` [0],
    ``min_sigma`` [0], ``max_consensus_time``, ``kp_range`` [[0.02, 10]], ``grid`` [14],
    ``topologies`` [2], ``candidates`` [3], ``provisional`` [0.5], ``steps`` [500],
    ``seed`` [0], ``scheme`` ["static"], ``mu0`` [1], ``solver``, ``time_limit`` (s,
    set-up included: the best certified design found by then, flagged), ``progress``
    [false], ``hold`` ["predictor"] (of the ranking simulations); the model is
    ``[model]``'s, the topology ``[topology]``'s (or, with ``[limits]``, the search's), the
    attack ``[attack]``'s gain attack (absent: decay only) and its ``sequence`` the ranking
    scenario's.
``[sumo]``
    The ``sumo`` task (``platoon-design sumo``): the sections of ``simulate`` run in SUMO by
    ``platoon_design.sumo.simulate_sumo``; ``model_lag`` (s; absent: fidelity (a), the
    exact ZOH double integrator), ``max_accel``, ``max_decel`` (engine limits, with
    ``model_lag``), ``vehicle_length`` [4], ``emergency_decel`` [9], ``stop_at_collision``
    [false], ``output_dir`` (keep the SUMO scenario there), ``fcd`` [false].
``[sweep]``
    ``task`` ["simulate"], ``mode`` ["grid"], ``samples``, ``seed`` [0], ``repeats`` [1],
    ``workers``, ``chunksize``, ``output`` and the table ``parameters`` (dotted key → list of
    values, or ``{low, high, log, integer}`` / ``{choices}`` for random sampling); see
    :mod:`platoon_design.sweep`.

Examples
--------
>>> cfg = Config.from_dict({"topology": {"n": 6}, "design": {"xi": 0.98 ** 0.5}})
>>> cfg.topology()
Topology(n=6, links=6, pins=[1], lambda_min=0.0581164, lambda_max=3.77091)
>>> cfg.with_values({"design.xi": 0.99}).get("design.xi")
0.99
>>> Config.from_dict({"design": {"xii": 1.0}}, source="run.toml")
Traceback (most recent call last):
...
platoon_design.errors.ConfigError: run.toml: unknown key 'design.xii' (did you mean 'xi'?); [design] takes: method, xi, W, spectrum, attack_margin, solver, tol
"""

from .core import Config
from .files import load_config
from .parsing import parse_value
from .schema import SCHEMA

__all__ = [
    "SCHEMA",
    "Config",
    "load_config",
    "parse_value",
]
