"""Benchmark: the CPU of one saved figure, per kind of figure ioext draws (issue 28).

Each kind is drawn from real inputs built once (simulated runs of Scenarios 1 and 2, a
Borinot manipulator run, a two-run Scenario 1 robustness study, the Scenario 1 run as a flight
record) and saved as its PNG, ``--repeats`` times; printed per kind: process CPU time per
figure (best and median; the machine is shared, CPU is the figure to compare), the PNG's size,
and beside it, measured in the same run, the old layout: the same drawing laid out by
``Figure.tight_layout`` (which leaves a placeholder layout engine, so ``savefig`` lays the
figure out once more before drawing it) with titles lifted over the tick labels
(``axes.titley`` unset). The old code's own figures (commit 4ed9407, this bench run on it) are
printed as the baseline. The CPU model and the load average head the output.

- ``run``: ``run.png`` of ``ioext simulate scenario2`` (:func:`~ioext_pin.sim.run_figure.plot_run`,
  four panels; 12 s at 1 kHz, decimated to the pixel columns),
- ``flight``: ``flight.png`` of ``ioext log`` (``commands.log._plot``: five panels, one on a
  log scale) of the Scenario 1 run as a flight record,
- ``fit``: ``fit.png`` of ``ioext identify`` (``commands.identify._plot``: four channels, fit
  and residual) of that run's internal inputs against a smoothed copy (a figure costs its
  samples and panels, not the fit's quality),
- ``comparison``: :func:`~ioext_pin.studies.figures.plot_comparison` of Scenario 2 flown by
  the Quad and Quad-IO (5 x 2 panels, legends right of the last column),
- ``robustness``: the mass case of :func:`~ioext_pin.studies.figures.plot_robustness`
  (3 x 2 panels),
- ``arm``: :func:`~ioext_pin.studies.figures.plot_arm_run` (three panels, one on a log scale),
- ``wall force``: :func:`~ioext_pin.studies.arm_wall.plot_wall_force` of the Scenario 2 runs
  (two panels).

Run: ``.venv/bin/python analysis/bench/bench_figures.py [--repeats R] [--save DIR]`` (``--save``
keeps the PNGs of both layouts to look at).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")           # numpy/LAPACK on one core as well
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: ms CPU per figure of the old code (commit 4ed9407: tight_layout, then savefig's second
#: layout pass; titles lifted over the tick labels; ticks beyond the view; mathtext log and
#: error labels; a patch per contact phase; the flight, fit and comparison lines at every
#: sample; the fit legend searching its place): this bench's best of 5 on it, AMD EPYC
#: (Zen 4, AVX-512), two cores shared with other sessions (load average 2.3 -> 0.8), just
#: before the same measurement of this code gave 102 / 130 / 160 / 206 / 127 / 120 / 55 ms
BASELINE_4ED9407 = {"run": 198.2, "flight": 220.3, "fit": 279.4, "comparison": 367.9,
                    "robustness": 206.2, "arm": 193.8, "wall force": 98.8}

Draw = Callable[[Path], object]


def inputs() -> dict[str, Draw]:
    """Per kind of figure, a function drawing it and saving it at a path (inputs built once)."""
    from ioext_pin.commands.identify import _CHANNEL_UNITS
    from ioext_pin.commands.identify import _plot as fit_figure
    from ioext_pin.commands.log import _plot as flight_figure
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.figure_style import save_figure
    from ioext_pin.flightlog.simulated import run_record
    from ioext_pin.flightlog.trajectory import flight_conditioning, state_trajectory
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.platforms.quadrotor import build_problem
    from ioext_pin.sim import load_scenario, simulate
    from ioext_pin.sim.manipulator import ArmSimulation
    from ioext_pin.sim.run_figure import plot_run
    from ioext_pin.studies.arm_wall import plot_wall_force
    from ioext_pin.studies.figures import plot_arm_run, plot_comparison, robustness_figure
    from ioext_pin.studies.paper import robustness_study

    wall = {c: simulate(load_scenario("scenario2"), controller=c) for c in ("quad", "quad-io")}
    free = simulate(load_scenario("scenario1", ["duration=12"]), controller="quad-io")
    platform = load_platform()
    problem = build_problem(platform)
    record = run_record(free, platform)
    X = state_trajectory(record, problem.state_names)
    cond = flight_conditioning(problem, Envelope.default(), record.t, X)
    assert free.v1 is not None
    logged = free.v1
    kernel = np.ones(25) / 25
    model = np.column_stack([np.convolve(c, kernel, mode="same") for c in logged.T])
    channels = tuple(_CHANNEL_UNITS)
    r2 = {c: 1.0 - float(np.var(logged[:, i] - model[:, i]) / np.var(logged[:, i]))
          for i, c in enumerate(channels)}
    study = robustness_study(load_scenario("scenario1", ["duration=10"]), runs=2, seed=1)
    arm = ArmSimulation(load_scenario("scenario1", [
        "platform=borinot_fa2_com", "noise=false", "ref_perturbation=false", "duration=4",
        "reference={kind='line', velocity=[0, 0, 0]}", "initial.velocity=[0, 0, 0]",
        "arm.line=[0.05, 0, 0.03]", "arm.line_start=0.1", "arm.line_duration=1.2"])).run()
    forces = {"nominal": [(c, 0, r) for c, r in wall.items()],
              "repeated": [(c, 1, r) for c, r in wall.items()]}
    return {
        "run": lambda path: plot_run(wall["quad-io"], path),
        "flight": lambda path: flight_figure(path, record, X, problem.state_names, cond),
        "fit": lambda path: fit_figure(path, free.t, logged, model, channels, r2),
        "comparison": lambda path: plot_comparison(list(wall.values()), path, "scenario2"),
        "robustness": lambda path: save_figure(robustness_figure(study, "mass"), path),
        "arm": lambda path: plot_arm_run(arm, path),
        "wall force": lambda path: plot_wall_force(forces, 20.0, path),
    }


@contextmanager
def old_layout() -> Iterator[None]:
    """Within the block every figure is laid out as before the fixed margins: its axes on
    matplotlib's default grid, laid out by ``tight_layout`` just before ``savefig`` (whose
    placeholder engine then makes ``savefig`` lay it out once more), titles lifted over the
    tick labels."""
    from matplotlib.figure import Figure

    from ioext_pin import figures
    from ioext_pin.figure_style import STYLE

    savefig, grid, titley = Figure.savefig, figures.axes_grid, STYLE["axes.titley"]

    def tight_then_save(self: Figure, *args: Any, **kwargs: Any) -> Any:
        self.tight_layout()
        return savefig(self, *args, **kwargs)

    def default_grid(fig: Figure, nrows: int, ncols: int, *, width_ratios: Any = None,
                     sharex: Any = False, sharey: Any = False, **margins: float) -> Any:
        return fig.subplots(nrows, ncols, squeeze=False, sharex=sharex, sharey=sharey,
                            gridspec_kw={"width_ratios": width_ratios})

    Figure.savefig = tight_then_save               # type: ignore[method-assign]
    figures.axes_grid = default_grid
    STYLE["axes.titley"] = None
    try:
        yield
    finally:
        Figure.savefig = savefig                    # type: ignore[method-assign]
        figures.axes_grid = grid
        STYLE["axes.titley"] = titley


def cpu_ms(draw: Draw, path: Path, repeats: int) -> list[float]:
    """Process CPU (ms) of ``repeats`` calls ``draw(path)``."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        draw(path)
        times.append(1000.0 * (time.process_time() - t0))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--save", type=Path, default=None)
    args = parser.parse_args()

    from ioext_pin.export.cost import cpu_model

    kinds = inputs()
    print(f"CPU: {cpu_model()}; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"process CPU per figure, best / median of {args.repeats}")
    print(f"{'figure':<12}{'fixed margins':>22}{'old layout':>22}{'4ed9407':>10}"
          f"{'ratio':>8}{'PNG KB':>13}")
    with tempfile.TemporaryDirectory() as tmp:
        root = args.save or Path(tmp)
        for name, draw in kinds.items():
            new, old = root / "new", root / "old"
            new.mkdir(parents=True, exist_ok=True)
            old.mkdir(parents=True, exist_ok=True)
            stem = name.replace(" ", "_") + ".png"
            draw(new / stem)                                  # fonts, caches warmed once
            mine = cpu_ms(draw, new / stem, args.repeats)
            with old_layout():
                theirs = cpu_ms(draw, old / stem, args.repeats)
            base = BASELINE_4ED9407[name]
            kb = [(folder / stem).stat().st_size / 1024 for folder in (new, old)]
            print(f"{name:<12}{min(mine):>10.1f} /{statistics.median(mine):>6.1f} ms"
                  f"{min(theirs):>10.1f} /{statistics.median(theirs):>6.1f} ms"
                  f"{base:>7.1f} ms{base / min(mine):>7.2f}x{kb[0]:>8.0f} /{kb[1]:>4.0f}",
                  flush=True)
    print("ratio: 4ed9407 / fixed margins (best); PNG KB: fixed margins / old layout")


if __name__ == "__main__":
    main()
