"""``analysis/bench/speed_list.py``: issue 28's Speed list in one table and one JSON file.

The smoke run (``--quick``: every figure at small sizes, about a minute with its cold demo) is
slow; the judging of a row (at most / at least its goal, not judged in ``--quick``) is checked
on the script's own functions."""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from _wheel import strict_json

from ioext_pin.instruction_set import detected_instruction_set

SCRIPT = Path(__file__).resolve().parents[1] / "analysis" / "bench" / "speed_list.py"


def _script():
    """The script as a module (``os.environ`` and ``sys.path`` as they were after)."""
    environ, path = dict(os.environ), list(sys.path)
    spec = importlib.util.spec_from_file_location("speed_list", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["speed_list"] = module              # its dataclasses look their module up
    try:
        spec.loader.exec_module(module)
    finally:
        os.environ.clear()
        os.environ.update(environ)
        sys.path[:] = path
        del sys.modules["speed_list"]
    return module


def test_a_row_is_met_on_the_goals_side_only_when_judged():
    """``at_most`` rows are met at or below the goal, the others at or above it; unjudged rows
    (``--quick``) say ``None``, and the table prints them as ``-``."""
    speed_list = _script()
    assert speed_list.row("t", 1.5, "s", 1.5, "", True).met is True
    assert speed_list.row("t", 1.6, "s", 1.5, "", True).met is False
    assert speed_list.row("r", 29.0, "x", 30.0, "", True, at_most=False).met is False
    assert speed_list.row("r", 31.0, "x", 30.0, "", True, at_most=False).met is True
    quick = speed_list.row("q", 1.0, "s", 2.0, "tiny", False)
    assert quick.met is None
    head, line = speed_list.table([quick])
    assert head.split()[:4] == ["figure", "measured", "goal", "met"]
    assert line.split() == ["q", "1", "s", "<=", "2", "s", "-", "tiny"]
    assert speed_list.QUICK.res ** 2 == speed_list.QUICK.states
    assert speed_list.Sizes().res == 1000


@pytest.mark.slow
def test_the_quick_speed_list_runs_every_figure_and_writes_strict_json(tmp_path):
    """``speed_list.py --quick --json FILE``: exit 0; the JSON is strict, names this CPU's
    model and detected instruction set, the load average before and after, and holds every
    figure of the list (σ_min per state and vs numpy for AVX2 and the detected set, the long
    vs short simulate and the short one, the cold mount study and demo, the warm map vs numpy,
    the Monte Carlo's pool and command), each measured finite and not judged; the printed table
    has every figure."""
    out = tmp_path / "speed_list.json"
    done = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--json", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    report = strict_json(out.read_text())
    model = next((line.partition(":")[2].strip()
                  for line in Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), "unknown")
    assert report["cpu"] == model
    assert report["isa_detected"] == detected_instruction_set().name
    assert report["quick"] is True
    for key in ("load_before", "load_after"):
        assert len(report[key]) == 3 and all(v >= 0 for v in report[key])
    figures = report["figures"]
    names = [f["figure"] for f in figures]
    avx2 = detected_instruction_set().name in ("avx2", "avx512")
    kernels = 2 if avx2 else 1
    assert sum(n.startswith("σ_min per state") for n in names) == kernels
    assert sum(n.startswith("σ_min vs numpy") for n in names) == kernels
    for part in ("vs 2, wall", "duration=2 end to end", "mount study", "demo --quick",
                 "100² ioext map vs numpy", "(pool), CPU beyond", "--mc 2, CPU beyond"):
        assert sum(part in n for n in names) == 1, part
    assert len(figures) == 2 * kernels + 7
    for f in figures:
        assert math.isfinite(f["measured"]) and f["measured"] >= 0, f
        assert f["met"] is None and f["goal"] > 0
        assert f["figure"] in done.stdout
