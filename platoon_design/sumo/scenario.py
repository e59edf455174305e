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

import math
import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _netcache
from ._errors import SumoError, sumo_home
from ._vtypes import vtypes_xml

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


#: ``netconvert``'s header comment (date and folders of the build).
_HEADER = re.compile(rb"<!-- generated on .*?-->\s*", re.DOTALL)
#: Arguments of ``netconvert`` besides the files.
_NETCONVERT_ARGS = ("--no-turnarounds", "--no-warnings")


def _netconvert_identity(exe: str) -> str:
    """What identifies the ``netconvert`` binary in the cache key (path, size, mtime); a
    missing binary is a :class:`SumoError` (``cause="netconvert"``), cache or not."""
    try:
        st = os.stat(exe)
    except OSError as exc:
        raise SumoError(f"netconvert could not run ({exe}): {exc}", cause="netconvert") from exc
    return f"{exe}|{st.st_size}|{st.st_mtime_ns}"


def _run_netconvert(folder: Path, length: float, speed: float) -> Path:
    """Write the plain node and edge files and ``road.net.xml`` in ``folder``: copied from the
    network cache (:mod:`._netcache`) when the same inputs were built before, else built by
    ``netconvert`` and stored."""
    nodes, edges, net = folder / "road.nod.xml", folder / "road.edg.xml", folder / "road.net.xml"
    nodes_text = (
        '<nodes>\n  <node id="start" x="0" y="0"/>\n'
        f'  <node id="end" x="{length!r}" y="0"/>\n</nodes>\n'
    )
    edges_text = (
        '<edges>\n  <edge id="road" from="start" to="end" numLanes="1" '
        f'speed="{speed!r}"/>\n</edges>\n'
    )
    nodes.write_text(nodes_text)
    edges.write_text(edges_text)
    exe = os.path.join(sumo_home(), "bin", "netconvert")
    digest = _netcache.key(nodes_text, edges_text, *_NETCONVERT_ARGS, _netconvert_identity(exe))
    if _netcache.cached_net(digest, net):
        return net
    try:
        proc = subprocess.run(
            [exe, "-n", str(nodes), "-e", str(edges), "-o", str(net), *_NETCONVERT_ARGS],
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
    # netconvert's header comment holds the build's date and folders: dropped, so that a
    # network is the same bytes whoever built it and whenever (the cache stores those bytes)
    text = net.read_bytes()
    net.write_bytes(_HEADER.sub(b"", text, count=1))
    _netcache.store(digest, net)
    return net


def road_length(need: float) -> float:
    """The road's length for a run that needs ``need`` metres: the next ``1000·2^k`` m
    (``k ≥ 0``), so that runs of similar length share one cached network (a longer road
    changes nothing else: positions are lane positions from its start)."""
    k = max(0, math.ceil(math.log2(max(float(need), 1000.0) / 1000.0)))
    length = 1000.0 * 2.0**k
    return length if length >= need else 2.0 * length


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
    """Write the road (via ``netconvert``, or its cached copy), the vehicles and a
    ``sumo-gui``-ready config.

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
    vehicle_length : float or ndarray, shape (N+1,)
        Length of every vehicle (m).
    model_lag : float or ndarray, shape (N+1,)
        The ``CC`` model's engine time constant ``tauEngine`` (s).
    max_accel, max_decel, emergency_decel : float or ndarray, shape (N+1,)
        The vehicle type's ``accel``, ``decel`` and ``emergencyDecel`` (m/s²). Any
        parameter given per vehicle (leader first) gives each vehicle its own ``vType``.
    fcd : bool
        Make the config write a floating-car-data trace ``platoon.fcd.xml``.

    Returns
    -------
    Scenario
    """
    folder = Path(folder)
    x0 = np.asarray(x0, dtype=float)
    n1 = x0.shape[0]
    offset = float(-x0[:, 0].min() + np.max(vehicle_length) + 10.0)
    reach = steps * sampling_time * (float(np.abs(x0[:, 1]).max()) + 50.0)
    length = road_length(offset + x0[:, 0].max() + reach + 1000.0)
    vmax = 1000.0
    net = _run_netconvert(folder, length, vmax)
    ids = tuple(f"v{i}" for i in range(n1))
    vtype, types = vtypes_xml(
        n1, vehicle_length=vehicle_length, model_lag=model_lag, max_accel=max_accel,
        max_decel=max_decel, emergency_decel=emergency_decel, vmax=vmax,
    )  # fmt: skip
    vehicles = "".join(
        f'  <vehicle id="{vid}" type="{types[i]}" route="r" depart="0" '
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
    return Scenario(folder, net, routes, config, offset, length, ids)
