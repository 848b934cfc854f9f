"""Every run of a study, kept watchable: decimated run files and the study's index.

A Monte-Carlo or study run is saved by its worker as a run file (the NPZ of
:meth:`~ioext_pin.sim.result.SimResult.save`) decimated to :data:`ARCHIVE_RATE_HZ` samples per
second (Scenario 1, 40 s: about 0.33 MB per run, 100 runs 33 MB; the full-rate
statistics are computed by the worker before decimation). The study folder holds
``index.json`` (:data:`INDEX_NAME`)::

    {"format": "ioext-study-index/1", "rate_hz": 25, "worst": 7,
     "runs": [{"run": 0, "file": "runs/run_000.npz", "controller": "quad-io", "seed": 0,
               "label": "mass/integral", "status": "completed", "score": 0.12}, ...]}

``score`` is the run's badness (larger is worse: ``inf``-free; a run that did not complete
scores above every completed one); ``worst`` is the index of the largest. ``ioext play DIR
--run N`` / ``--worst`` resolve through :func:`select_runs`.
"""

from __future__ import annotations

import dataclasses
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.inputs import missing_path_problem, parse_json, read_text_file
from ioext_pin.outputs import write_json
from ioext_pin.sim.result import SimResult

__all__ = ["ARCHIVE_RATE_HZ", "INDEX_NAME", "decimated", "save_decimated", "write_index",
           "select_runs", "run_file_name"]

#: samples per second of archived study runs (each a playback keyframe)
ARCHIVE_RATE_HZ = 25.0
INDEX_NAME = "index.json"
FORMAT = "ioext-study-index/1"


def decimated(result: SimResult, rate_hz: float = ARCHIVE_RATE_HZ) -> SimResult:
    """``result`` keeping every sample at ``rate_hz`` (Hz) and the last one (every per-sample
    array field is decimated alike; status and configuration unchanged)."""
    n = len(result.t)
    if n < 2:
        return result
    dt = float(result.t[1] - result.t[0])
    step = max(1, int(round(1.0 / (rate_hz * dt))))
    keep = np.unique(np.r_[np.arange(0, n, step), n - 1])
    changes = {f.name: getattr(result, f.name)[keep] for f in dataclasses.fields(result)
               if isinstance(getattr(result, f.name), np.ndarray)
               and getattr(result, f.name).shape[:1] == (n,) and f.name != "rotor_limits"}
    config = dict(result.config, archive_rate_hz=rate_hz, archive_step=step)
    return dataclasses.replace(result, **changes, config=config)


def run_file_name(index: int) -> str:
    """Relative path of run ``index`` in a study folder."""
    return f"runs/run_{index:03d}.npz"


def save_decimated(result: SimResult, path: str | Path,
                   rate_hz: float = ARCHIVE_RATE_HZ) -> Path:
    """Write ``result`` decimated to ``rate_hz`` as a run file."""
    return decimated(result, rate_hz).save(path)


def write_index(folder: str | Path, entries: Sequence[dict[str, Any]],
                rate_hz: float = ARCHIVE_RATE_HZ) -> Path:
    """Write ``index.json`` of a study folder; ``entries`` carry ``file`` (relative), ``status``,
    ``score`` and any identifying keys (``controller``, ``seed``, ``label``)."""
    folder = Path(folder)
    runs = [{"run": i, **e} for i, e in enumerate(entries)]
    worst = max(range(len(runs)), key=lambda i: runs[i]["score"]) if runs else None
    path = folder / INDEX_NAME
    return write_json(path, {"format": FORMAT, "rate_hz": rate_hz, "worst": worst, "runs": runs})


def _index_of(target: Path) -> Path | None:
    if target.is_dir():
        return target / INDEX_NAME if (target / INDEX_NAME).is_file() else None
    if target.suffix == ".json":
        return target
    sibling = target.parent / INDEX_NAME
    return sibling if sibling.is_file() else None


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _read_index(index: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """A study index and its ``runs`` (one line naming the file on any problem: unreadable,
    not strict JSON, too deeply nested, not ``{"runs": [{...}, ...]}``)."""
    data = parse_json(read_text_file(index, "study index"), f"study index {index}")
    runs = data.get("runs") if isinstance(data, dict) else None
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        raise ConfigError(f"{index}: not a study index (expected an object with a list 'runs' "
                          "of objects)")
    return data, runs


def _run_path(index: Path, runs: list[dict[str, Any]], chosen: object) -> Path:
    """The file of run ``chosen`` of ``index``: a relative name inside the study folder (links
    resolved) or a one-line error."""
    if isinstance(chosen, bool) or not isinstance(chosen, int) or not 0 <= chosen < len(runs):
        raise ConfigError(f"{index}: no run {_shown(chosen)} (runs 0..{len(runs) - 1})")
    name = runs[chosen].get("file")
    if not isinstance(name, str) or not name or "\0" in name:
        raise ConfigError(f"{index}: run {chosen} has no file name (got {_shown(name)})")
    folder = os.path.realpath(index.parent)
    resolved = os.path.realpath(index.parent / name)
    if os.path.isabs(name) or os.path.commonpath([folder, resolved]) != folder:
        raise ConfigError(f"{index}: run {chosen}'s file {_shown(name)} is outside the study "
                          f"folder {index.parent}")
    return index.parent / name


def select_runs(target: str | Path, run: int | None = None, worst: bool = False) -> list[Path]:
    """The run files to play for ``target``: a run file (as is), a study folder or its
    ``index.json`` with ``run`` (index) or ``worst``.

    Raises
    ------
    ConfigError
        A study folder without ``--run``/``--worst``, an unknown run index, a folder without
        an index, a study data file (e.g. ``scenario1_robustness.npz``) passed as a run, an
        index that is not a study index or names a file outside its folder.
    """
    target = Path(target)
    if not target.exists():
        problem = missing_path_problem(target).replace("no such file", "no such file or folder")
        raise ConfigError(f"{target}: {problem}")
    is_run = target.suffix == ".npz" and _is_run_file(target)
    if is_run and run is None and not worst:
        return [target]
    index = _index_of(target)
    if index is None:
        if target.suffix == ".npz" and target.is_file() and not zipfile.is_zipfile(target):
            return [target]          # the run-file reader names what is wrong with it
        raise ConfigError(f"{target}: not a run file (no t and state_names arrays) and no "
                          f"{INDEX_NAME} beside it (pass a run file or a study folder written "
                          f"by `ioext simulate --study/--mc`)")
    data, runs = _read_index(index)
    if run is None and not worst:
        raise ConfigError(f"{target} is a study ({len(runs)} runs): pass --run N (0.."
                          f"{len(runs) - 1}) or --worst (run {_shown(data.get('worst'))})")
    return [_run_path(index, runs, data.get("worst") if worst else run)]


def _is_run_file(path: Path) -> bool:
    """Whether ``path`` is a zip archive with the ``t`` and ``state_names`` members of a run
    file (its table of contents only; :meth:`SimResult.load` checks the rest)."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return False
    return {"t.npy", "state_names.npy"} <= names
