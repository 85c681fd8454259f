"""Cluster defaults a user can rely on: the worker count is what the backend offers (the CPUs
this process may use, a batch allocation's affinity included), and ``address="auto"``, which may
join another user's Ray on a shared node, prints a warning.
"""

from __future__ import annotations

import os
import sys
import types

import pytest
from ridegym.agents.parallel import AUTO_ADDRESS_WARNING, available_cpus, parallel_map


def _pid(_: int) -> int:
    return os.getpid()


def test_available_cpus_follows_the_affinity_mask(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3}, raising=False)
    assert available_cpus() == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(6)), raising=False)
    assert available_cpus() == 6


def test_process_backend_defaults_to_the_allocated_cpus(monkeypatch):
    """An allocation of one CPU (affinity {0}) on a many-core node: the jobs run in the driver,
    not in a pool sized by the node's core count."""
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    pids = {pid for _, pid in parallel_map(_pid, range(4), backend="process", progress=False)}
    assert pids == {os.getpid()}


def test_auto_address_warns_that_it_may_join_another_users_ray(monkeypatch, capsys):
    calls = {}

    class Stop(Exception):
        pass

    def init(**kwargs):
        calls.update(kwargs)
        raise Stop

    fake = types.SimpleNamespace(is_initialized=lambda: False, init=init)
    monkeypatch.setitem(sys.modules, "ray", fake)
    with pytest.raises(Stop):
        list(parallel_map(_pid, range(2), backend="ray", address="auto", progress=False))
    assert calls["address"] == "auto"
    assert AUTO_ADDRESS_WARNING in capsys.readouterr().err
    with pytest.raises(Stop):
        list(parallel_map(_pid, range(2), backend="ray", address="10.0.0.1:20001", progress=False))
    assert calls["address"] == "10.0.0.1:20001" and "num_cpus" not in calls
    assert AUTO_ADDRESS_WARNING not in capsys.readouterr().err


def test_benchmark_defaults_to_what_the_backend_offers():
    from ridegym.agents.benchmark_runs import BenchmarkConfig

    assert BenchmarkConfig().workers is None  # parallel_map's default: the CPUs, or the Ray cluster's
