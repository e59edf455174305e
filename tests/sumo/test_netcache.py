"""SUMO's road network is built once per input and reused (issue 23): the cached copy is the
very bytes ``netconvert`` writes, a run from it is bit-identical to one without cache, and the
cache is safe (atomic, checked, bounded, refuses folders that are not safely ours)."""

from __future__ import annotations

import math
import os
import subprocess
import threading

import numpy as np
import pytest

pytest.importorskip("libsumo")

from platoon_design import Topology, design_gains
from platoon_design.simulation import StaticTrigger
from platoon_design.sumo import _netcache, simulate_sumo
from platoon_design.sumo import scenario as scenario_mod


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "nets"
    monkeypatch.setenv(_netcache.ENV, str(folder))
    return folder


@pytest.fixture
def calls(monkeypatch):
    """Count the netconvert subprocesses."""
    real = subprocess.run
    seen: list[list[str]] = []

    def counting(cmd, *args, **kwargs):
        seen.append(list(cmd))
        return real(cmd, *args, **kwargs)

    monkeypatch.setattr(scenario_mod.subprocess, "run", counting)
    return seen


@pytest.fixture(scope="module")
def gains():
    return design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))


def _fresh_net(tmp_path, length):
    """The network netconvert writes for ``length``, with the cache switched off."""
    d = tmp_path / f"fresh{length:g}"
    d.mkdir()
    old = os.environ.get(_netcache.ENV)
    os.environ[_netcache.ENV] = "0"
    try:
        return scenario_mod._run_netconvert(d, length, 1000.0).read_bytes()
    finally:
        if old is None:
            del os.environ[_netcache.ENV]
        else:
            os.environ[_netcache.ENV] = old


def test_second_run_reuses_the_network_and_is_bit_identical(gains, cache, calls, tmp_path):
    run = {"trigger": StaticTrigger(1e-3), "steps": 40}
    first = simulate_sumo(gains, **run, output_dir=tmp_path / "a")
    assert len(calls) == 1  # built once
    second = simulate_sumo(gains, **run, output_dir=tmp_path / "b")
    assert len(calls) == 1  # ... and reused
    net_a = (tmp_path / "a" / "road.net.xml").read_bytes()
    assert (tmp_path / "b" / "road.net.xml").read_bytes() == net_a
    assert [p.read_bytes() for p in cache.iterdir()] == [net_a]
    os.environ[_netcache.ENV] = "0"  # the cache off: netconvert every time, same bytes
    off = simulate_sumo(gains, **run, output_dir=tmp_path / "c")
    assert len(calls) == 2
    assert (tmp_path / "c" / "road.net.xml").read_bytes() == net_a
    for r in (second, off):
        assert np.array_equal(r.states, first.states)
        assert np.array_equal(r.triggers, first.triggers)


def test_distinct_inputs_get_distinct_networks(cache, calls, tmp_path):
    nets = {}
    for length in (2000.0, 4000.0, 2000.0):
        d = tmp_path / f"d{len(calls)}_{length:g}"
        d.mkdir()
        nets.setdefault(length, []).append(scenario_mod._run_netconvert(d, length, 1000.0))
    assert len(calls) == 2  # 2000 m built once, 4000 m once
    assert len(list(cache.iterdir())) == 2
    first, again = (p.read_bytes() for p in nets[2000.0])
    assert again == first == _fresh_net(tmp_path, 2000.0)  # the copy is netconvert's bytes
    assert nets[4000.0][0].read_bytes() != first


def test_a_damaged_entry_is_rebuilt(cache, calls, tmp_path):
    d1, d2 = tmp_path / "1", tmp_path / "2"
    d1.mkdir(), d2.mkdir()
    scenario_mod._run_netconvert(d1, 2000.0, 1000.0)
    (entry,) = cache.iterdir()
    good = entry.read_bytes()
    entry.write_bytes(good[: len(good) // 2])  # a torn write
    net = scenario_mod._run_netconvert(d2, 2000.0, 1000.0)
    assert len(calls) == 2  # not trusted: built again
    assert net.read_bytes() == good and entry.read_bytes() == good


@pytest.mark.parametrize("unsafe", ["symlink", "group-writable", "file"])
def test_a_folder_that_is_not_safely_ours_is_not_used(unsafe, tmp_path, monkeypatch, calls):
    real = tmp_path / "real"
    real.mkdir(mode=0o700)
    folder = tmp_path / "nets"
    if unsafe == "symlink":
        folder.symlink_to(real)
    elif unsafe == "group-writable":
        folder.mkdir()
        folder.chmod(0o770)
    else:
        folder.write_text("x")
    monkeypatch.setenv(_netcache.ENV, str(folder))
    assert _netcache.cache_dir() is None
    d = tmp_path / "run"
    d.mkdir()
    scenario_mod._run_netconvert(d, 2000.0, 1000.0)
    assert len(calls) == 1 and (d / "road.net.xml").is_file()  # the run builds its own
    assert list(real.iterdir()) == []  # and stores nothing
    if unsafe == "group-writable":
        assert list(folder.iterdir()) == []


def test_the_cache_is_bounded_and_cleans_its_temporary_files(cache, monkeypatch, tmp_path):
    monkeypatch.setattr(_netcache, "MAX_ENTRIES", 2)
    lengths, nets = (1000.0, 2000.0, 4000.0), []
    for k, length in enumerate(lengths):
        d = tmp_path / f"r{k}"
        d.mkdir()
        built = scenario_mod._run_netconvert(d, length, 1000.0).read_bytes()
        nets.append(built)
        for e in cache.iterdir():  # stamp the entry just stored: a clear order of access
            if e.read_bytes() == built:
                os.utime(e, (1e9 + k, 1e9 + k))
    left = sorted(cache.iterdir())
    assert len(left) == 2
    stale = cache / ".tmp_dead.net.xml"
    stale.write_text("partial")
    os.utime(stale, (1e8, 1e8))
    young = cache / ".tmp_live.net.xml"
    young.write_text("partial")
    removed = _netcache.evict(cache)
    assert removed == [stale] and young.exists()
    # the entries kept are the last two stored (2000 m and 4000 m); the 1000 m one went
    assert {p.read_bytes() for p in left} == set(nets[1:])


def test_concurrent_builds_leave_one_whole_entry(cache, tmp_path):
    out, errors = [], []

    def build(k):
        d = tmp_path / f"t{k}"
        d.mkdir()
        try:
            out.append(scenario_mod._run_netconvert(d, 8000.0, 1000.0).read_bytes())
        except Exception as exc:  # pragma: no cover - the assertion below shows it
            errors.append(exc)

    threads = [threading.Thread(target=build, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert len(out) == 3 and out[0].rstrip().endswith(b"</net>")
    assert out == [out[0]] * 3
    assert [p.read_bytes() for p in cache.iterdir()] == [out[0]]  # no temporary file left


def test_missing_netconvert_is_an_error_even_with_a_cached_network(cache, monkeypatch, tmp_path):
    d = tmp_path / "a"
    d.mkdir()
    scenario_mod._run_netconvert(d, 2000.0, 1000.0)
    monkeypatch.setattr(scenario_mod, "sumo_home", lambda: "/nonexistent/sumo")
    with pytest.raises(scenario_mod.SumoError, match="netconvert") as info:
        scenario_mod._run_netconvert(d, 2000.0, 1000.0)
    assert info.value.cause == "netconvert"


def test_road_length_is_the_next_power_of_two_kilometres_and_changes_nothing(
    gains, cache, monkeypatch
):
    for need in (0.0, 999.0, 1000.0, 1000.5, 8191.0, 8192.0, 123456.7, 2.0**40):
        got = scenario_mod.road_length(need)
        k = math.log2(got / 1000.0)
        assert k == int(k) and k >= 0
        assert need <= got and (got < 2 * need or got == 1000.0)
    run = {"trigger": StaticTrigger(1e-3), "steps": 60}
    quantised = simulate_sumo(gains, **run)
    monkeypatch.setattr(scenario_mod, "road_length", lambda need: float(np.ceil(need)))
    exact = simulate_sumo(gains, **run)  # the road length before the cache
    assert np.array_equal(quantised.states, exact.states)
    assert np.array_equal(quantised.gaps, exact.gaps)
