"""Resource limits (ioext_pin.limits): estimates, refusals with the estimate, worker caps."""

from __future__ import annotations

import os

import numpy as np
import pytest

from ioext_pin import limits
from ioext_pin.errors import ConfigError
from ioext_pin.limits import (
    estimate_memory,
    format_bytes,
    machine_memory,
    refuse_if_too_large,
    worker_count,
)


def test_estimate_memory_matches_numpy_and_does_not_overflow():
    assert estimate_memory((7, 5), (3,)) == np.zeros((7, 5)).nbytes + np.zeros(3).nbytes
    assert estimate_memory((4, 4), dtype=np.float32) == np.zeros((4, 4), np.float32).nbytes
    # map --res 100000: one float64 grid is 8e10 bytes, the 74.5 GiB of the issue
    assert estimate_memory((100_000, 100_000)) == 80_000_000_000
    assert format_bytes(80_000_000_000) == "74.5 GiB"
    # check --samples 10^12 of 18 states: 144 TB, exact
    assert estimate_memory((10**12, 18)) == 144 * 10**12


def test_format_bytes():
    assert [format_bytes(n) for n in (0, 1023, 1024, 1.5 * 2**20, 2**70)] == [
        "0 B", "1023 B", "1.0 KiB", "1.5 MiB", "1024.0 EiB"]


def test_machine_memory_is_the_physical_memory_or_less():
    physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert 0 < machine_memory() <= physical


def test_what_cannot_fit_is_refused_with_the_estimate():
    with pytest.raises(ConfigError) as info:
        refuse_if_too_large("map --res 100000", estimate_memory((100_000, 100_000)),
                            hint="lower --res", memory=16 * 2**30)
    assert str(info.value) == ("map --res 100000: needs about 74.5 GiB of memory, this machine "
                               "allows 12.8 GiB (80% of 16.0 GiB): lower --res")
    refuse_if_too_large("map --res 400", estimate_memory((400, 400)), memory=16 * 2**30)


def test_what_takes_too_long_is_refused_with_the_estimate():
    with pytest.raises(ConfigError, match=r"--mc 100000000: would take about 2.31e\+03 days "
                                          r"\(limit 12.0 h\): use --scheduler"):
        refuse_if_too_large("--mc 100000000", 1e6, seconds=1e8 * 2.0,
                            hint="use --scheduler", memory=2**30)
    refuse_if_too_large("--mc 20", 1e6, seconds=40.0, memory=2**30)
    refuse_if_too_large("--mc 10^6 on a cluster", 1e6, seconds=1e9, memory=2**30,
                        max_seconds=float("inf"))


def test_nan_estimates_are_refused():
    with pytest.raises(ConfigError, match="nan"):
        refuse_if_too_large("--range-x 1e308:1.7e308", float("nan"), memory=2**30)


def test_worker_count_is_capped_by_tasks_and_cores(monkeypatch):
    monkeypatch.setattr(limits, "usable_cores", lambda: 2)
    assert worker_count(40, 2) == 2       # --workers 40 --mc 2
    assert worker_count(40, 100) == 2     # never more than the cores
    assert worker_count(None, 1) == 1
    assert worker_count(None, 10) == 2
    assert worker_count(1, 0) == 1
