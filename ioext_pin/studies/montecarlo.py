"""Monte-Carlo studies through one executor interface: local processes or a Dask cluster.

A study is a list of :class:`RunSpec` (scenario + controller + seed); every run is reduced in the
worker to a :class:`RunDigest` (status, summary statistics and the decimated absolute tracking
errors), so that only small arrays travel back. Executors:

- :class:`LocalExecutor` (default): a pool of local worker processes (``fork`` where available,
  so the compiled simulation folds built by the parent are inherited, not rebuilt); ``workers=1``
  runs in-process.
- :class:`DaskExecutor`: a ``distributed.Client`` connected to a scheduler address
  (``tcp://host:port``) or given directly (e.g. a ``LocalCluster``'s client); needs the ``dask``
  extra (``pip install ioext-pin[dask]``).

Progress is a tqdm bar on stderr.

Cost (``analysis/bench/bench_montecarlo.py``, 100 Scenario 2 runs on 2 workers): the workers
are forked once per study from a parent that built the compiled folds, so nothing is imported,
built or compiled per worker or per run; a run costs ~3 ms CPU beyond its simulation (spec and
digest pickling, the pool's queues), the whole command ~1 s beyond the simulations (start-up and
archive included).
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.limits import worker_count
from ioext_pin.sim.setup import Setup

__all__ = ["RunSpec", "RunDigest", "Executor", "LocalExecutor", "DaskExecutor", "make_executor",
           "run_digest", "run_study", "StudyInterrupted"]


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during :meth:`LocalExecutor.map`: queued work was cancelled and the workers
    terminated; ``finished`` holds the results in item order, None where a run did not finish."""

    def __init__(self, finished: list[Any]) -> None:
        super().__init__("interrupted")
        self.finished = finished


def _worker_signals() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle (it terminates the workers), and
    SIGTERM/SIGHUP end a worker at once (the default action: a forked worker inherits the
    parent's handler, whose exception the pool would catch and carry on with the next run)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_DFL)

@dataclass(frozen=True)
class RunSpec:
    """One run of a study: the scenario (mismatch already set), the controller and the seed;
    ``archive``: where the worker saves the run, decimated (:mod:`ioext_pin.studies.archive`;
    empty: not saved)."""

    scenario: Setup
    controller: str
    seed: int
    label: str = ""
    archive: str = ""


@dataclass(frozen=True)
class RunDigest:
    """What a worker returns for one run.

    Attributes
    ----------
    label, controller, seed, status : identify the run and how it ended.
    t : (M,) decimated sample times (s); ``abs_error`` (M, p) ``|y - yd|`` at those times
        (angles wrapped), NaN after a divergence so that every digest has the same length
        (in memory only: saved summaries use :func:`ioext_pin.studies.paper` statistics).
    summary : :meth:`SimResult.summary` of the full-rate run.
    mismatch : ``{"mass_mismatch", "inertia_mismatch", "delta_J"}`` used.
    """

    label: str
    controller: str
    seed: int
    status: str
    t: np.ndarray
    abs_error: np.ndarray
    summary: dict[str, Any] = field(default_factory=dict)
    mismatch: dict[str, Any] = field(default_factory=dict)
    output_names: tuple[str, ...] = ()


def run_digest(spec: RunSpec, decimate: int = 10) -> RunDigest:
    """Simulate ``spec`` and reduce it to a :class:`RunDigest` (every ``decimate``-th sample)."""
    from ioext_pin.sim.simulation import Simulator

    # workers keep every core busy: the inputs are finished in this thread (background=False)
    result = Simulator.for_scenario(spec.scenario, spec.controller).run(
        spec.scenario, seed=spec.seed, background=False)
    if spec.archive:
        from ioext_pin.studies.archive import save_decimated

        save_decimated(result, spec.archive)
    steps = spec.scenario.steps + 1
    t = np.arange(steps)[::decimate] * spec.scenario.dt
    kept = result.errors[::decimate]                # only the decimated samples are reduced
    err = np.full((len(t), kept.shape[1]), np.nan)
    np.abs(kept, out=err[:len(kept)])
    return RunDigest(label=spec.label, controller=spec.controller, seed=spec.seed,
                     status=result.status, t=t, abs_error=err,
                     summary=result.summary(),
                     mismatch={"mass_mismatch": spec.scenario.mass_mismatch,
                               "inertia_mismatch": spec.scenario.inertia_mismatch,
                               "delta_J": result.config["delta_J"]},
                     output_names=result.output_names)


class Executor(Protocol):
    """Runs a function over items, in any order, returning results in item order."""

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], *,
            progress: bool = False, desc: str = "") -> list[Any]: ...


def _bar(total: int, progress: bool, desc: str) -> Any:
    from tqdm import tqdm

    from ioext_pin.terminal import progress_enabled

    return tqdm(total=total, disable=not (progress and progress_enabled()), desc=desc,
                file=sys.stderr, unit="run", leave=False)


class LocalExecutor:
    """Local worker processes (``workers`` = None: all usable cores; 1: in this process), capped
    at the number of items and of usable cores (:func:`ioext_pin.limits.worker_count`).
    Ctrl-C (and SIGTERM/SIGHUP, raised as KeyboardInterrupt by :mod:`ioext_pin.cli`) cancels
    the queued items, terminates the workers and raises :class:`StudyInterrupted` with the
    finished results."""

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise ConfigError(f"--jobs must be >= 1, got {workers}")
        self.workers = workers

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], *,
            progress: bool = False, desc: str = "") -> list[Any]:
        items = list(items)
        out: list[Any] = [None] * len(items)
        workers = worker_count(self.workers, len(items))
        if workers == 1:
            with _bar(len(items), progress, desc) as bar:
                try:
                    for i, item in enumerate(items):
                        out[i] = fn(item)
                        bar.update()
                except KeyboardInterrupt:
                    raise StudyInterrupted(out) from None
            return out
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        pool = ProcessPoolExecutor(workers, mp_context=mp.get_context(method),
                                   initializer=_worker_signals)
        try:
            # the first submit forks every worker: before the bar starts its monitor thread
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            with _bar(len(items), progress, desc) as bar:
                for future in as_completed(futures):
                    out[futures[future]] = future.result()
                    bar.update()
        except KeyboardInterrupt:
            _terminate(pool)
            raise StudyInterrupted(out) from None
        pool.shutdown()
        return out


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued work of ``pool`` and stop its workers now (not after their runs)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # no public API (3.11)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=1.0)


class DaskExecutor:
    """A Dask ``distributed`` cluster: ``scheduler`` is an address or an existing Client;
    ``timeout`` (s) bounds the connection attempt."""

    def __init__(self, scheduler: Any, timeout: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--scheduler needs Dask: pip install 'ioext-pin[dask]'") from None
        if isinstance(scheduler, Client):
            self.client, self._owned = scheduler, False
        else:
            try:
                self.client, self._owned = Client(str(scheduler), timeout=f"{timeout}s"), True
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError(f"cannot reach Dask scheduler {scheduler}: {exc}") from None

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], *,
            progress: bool = False, desc: str = "") -> list[Any]:
        from distributed import as_completed as dask_completed

        items = list(items)
        futures = self.client.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(items)
        with _bar(len(items), progress, desc) as bar:
            for future in dask_completed(futures):
                out[index[future.key]] = future.result()
                bar.update()
        return out

    def close(self) -> None:
        """Close the client if this executor opened it."""
        if self._owned:
            self.client.close()


def make_executor(workers: int | None = None,
                  scheduler: Any = None) -> LocalExecutor | DaskExecutor:
    """Dask when a scheduler is given, else local processes."""
    return DaskExecutor(scheduler) if scheduler else LocalExecutor(workers)


def _warm(specs: Iterable[RunSpec]) -> None:
    """Build (and compile, concurrently) each distinct simulator once in this process (forked
    workers inherit them): :func:`~ioext_pin.sim.simulation.prepare_simulators` is keyed by
    value, so runs that differ only by mismatch or seed share one."""
    from ioext_pin.sim.simulation import prepare_simulators

    prepare_simulators((spec.scenario, spec.controller) for spec in specs)


def run_study(specs: Sequence[RunSpec], executor: Executor | None = None, *,
              decimate: int = 10, progress: bool = False, desc: str = "runs") -> list[RunDigest]:
    """Run every spec through ``executor`` (default: local processes) and return the digests."""
    from functools import partial

    executor = executor or LocalExecutor()
    if isinstance(executor, LocalExecutor):
        _warm(specs)
    return executor.map(partial(run_digest, decimate=decimate), list(specs), progress=progress,
                        desc=desc)
