r"""The SUMO scenario: a straight single-lane road, the platoon's vehicle type and vehicles.

Conventions
-----------
* The road is one edge ``road`` with one lane, built by ``netconvert`` from a plain node and
  edge file; lane position ``s`` (front bumper, m) is the toolbox's position ``p`` plus a
  fixed ``offset`` chosen so that every vehicle starts on the road with room behind it.
* Vehicle ``v0`` is the leader, ``v1 … vN`` the followers (platoon order). All use the
  vehicle type ``platoon`` with SUMO's ``CC`` car-following model (Plexe), inserted at
  ``t = 0`` at ``departPos = p_i(0) + offset`` and ``departSpeed = v_i(0)`` with
  ``insertionChecks="none"`` (the toolbox's state, whatever the gaps).
* ``gap_i = s_{i−1} − s_i − length`` is the bumper-to-bumper gap of follower ``i`` to the
  vehicle ahead of it in the platoon.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ._errors import SumoError, sumo_home

__all__ = ["Scenario", "write_scenario"]


@dataclass(frozen=True)
class Scenario:
    """Paths and geometry of a written scenario (all files inside ``folder``).

    Attributes
    ----------
    folder : Path
        Where the files are.
    net, routes, config : Path
        ``road.net.xml``, ``platoon.rou.xml`` and ``platoon.sumocfg`` (the last one opens in
        ``sumo-gui``).
    offset : float
        Lane position of the toolbox's ``p = 0`` (m).
    road_length : float
        Length of the road (m).
    vehicle_ids : tuple of str
        ``("v0", "v1", …)``, leader first.
    """

    folder: Path
    net: Path
    routes: Path
    config: Path
    offset: float
    road_length: float
    vehicle_ids: tuple[str, ...]


def _run_netconvert(folder: Path, length: float, speed: float) -> Path:
    nodes, edges, net = folder / "road.nod.xml", folder / "road.edg.xml", folder / "road.net.xml"
    nodes.write_text(
        '<nodes>\n  <node id="start" x="0" y="0"/>\n'
        f'  <node id="end" x="{length!r}" y="0"/>\n</nodes>\n'
    )
    edges.write_text(
        '<edges>\n  <edge id="road" from="start" to="end" numLanes="1" '
        f'speed="{speed!r}"/>\n</edges>\n'
    )
    exe = os.path.join(sumo_home(), "bin", "netconvert")
    try:
        proc = subprocess.run(
            [
                exe,
                "-n",
                str(nodes),
                "-e",
                str(edges),
                "-o",
                str(net),
                "--no-turnarounds",
                "--no-warnings",
            ],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SumoError(f"netconvert could not run ({exe}): {exc}", cause="netconvert") from exc
    if proc.returncode != 0 or not net.exists():
        raise SumoError(
            f"netconvert failed with exit code {proc.returncode}: {proc.stderr.strip()[-500:]}",
            cause="netconvert",
        )
    return net


def write_scenario(
    folder,
    x0: np.ndarray,
    *,
    steps: int,
    sampling_time: float,
    vehicle_length: float = 4.0,
    model_lag: float = 0.0,
    max_accel: float = 1e3,
    max_decel: float = 1e3,
    emergency_decel: float = 1e3,
    fcd: bool = False,
) -> Scenario:
    """Write the road (via ``netconvert``), the vehicles and a ``sumo-gui``-ready config.

    Parameters
    ----------
    folder : path-like
        Existing folder to write into.
    x0 : ndarray, shape (N+1, 2)
        Absolute initial ``[p, v]``, leader first.
    steps : int
        Horizon in steps (the road is long enough for it).
    sampling_time : float
        ``T`` (s), the SUMO step length.
    vehicle_length : float
        Length of every vehicle (m).
    model_lag : float
        The ``CC`` model's engine time constant ``tauEngine`` (s).
    max_accel, max_decel, emergency_decel : float
        The vehicle type's ``accel``, ``decel`` and ``emergencyDecel`` (m/s²).
    fcd : bool
        Make the config write a floating-car-data trace ``platoon.fcd.xml``.

    Returns
    -------
    Scenario
    """
    folder = Path(folder)
    x0 = np.asarray(x0, dtype=float)
    n1 = x0.shape[0]
    offset = float(-x0[:, 0].min() + vehicle_length + 10.0)
    reach = steps * sampling_time * (float(np.abs(x0[:, 1]).max()) + 50.0)
    road_length = float(np.ceil(offset + x0[:, 0].max() + reach + 1000.0))
    vmax = 1000.0
    net = _run_netconvert(folder, road_length, vmax)
    ids = tuple(f"v{i}" for i in range(n1))
    vtype = (
        f'  <vType id="platoon" carFollowModel="CC" lanesCount="1" length={quoteattr(repr(float(vehicle_length)))} '
        f'minGap="0" maxSpeed="{vmax!r}" accel={quoteattr(repr(float(max_accel)))} '
        f"decel={quoteattr(repr(float(max_decel)))} "
        f"emergencyDecel={quoteattr(repr(float(emergency_decel)))} "
        f'tauEngine={quoteattr(repr(float(model_lag)))} speedFactor="1" speedDev="0"/>\n'
    )
    vehicles = "".join(
        f'  <vehicle id="{vid}" type="platoon" route="r" depart="0" '
        f'departPos="{float(x0[i, 0] + offset)!r}" departSpeed="{float(x0[i, 1])!r}" '
        'departLane="0" insertionChecks="none"/>\n'
        for i, vid in enumerate(ids)
    )
    routes = folder / "platoon.rou.xml"
    routes.write_text(f'<routes>\n{vtype}  <route id="r" edges="road"/>\n{vehicles}</routes>\n')
    config = folder / "platoon.sumocfg"
    out = '    <fcd-output value="platoon.fcd.xml"/>\n' if fcd else ""
    config.write_text(
        "<configuration>\n"
        "  <input>\n"
        f'    <net-file value="{net.name}"/>\n'
        f'    <route-files value="{routes.name}"/>\n'
        "  </input>\n"
        "  <time>\n"
        '    <begin value="0"/>\n'
        f'    <step-length value="{sampling_time!r}"/>\n'
        "  </time>\n"
        "  <processing>\n"
        '    <step-method.ballistic value="true"/>\n'
        '    <collision.action value="warn"/>\n'
        '    <collision.mingap-factor value="0"/>\n'
        "  </processing>\n"
        f"  <output>\n{out}  </output>\n"
        "</configuration>\n"
    )
    return Scenario(folder, net, routes, config, offset, road_length, ids)
