"""Proofs of Condition 2 kept on disk: one proof per matrix functions, envelope and budget.

:func:`certify <ioext_pin.engine.certify.certify>` looks its two
:class:`~ioext_pin.engine.proof.ProofResult` up here before it proves (the proof is 0.5-5 CPU s
on the bundled platforms, plus ~0.05 s of sympy for the body-frame rewriting) and stores them
after. An entry is a strict-JSON file under :func:`ioext_pin.codegen.cache_directory` (the
compiled code's cache, read and written through its ownership checks and atomically:
:func:`~ioext_pin.codegen.read_cache_file`, :func:`~ioext_pin.codegen.write_cache_file`), named by
:func:`proof_key`: a SHA-256 of the serialized CasADi functions the proof reads (Γ, the internal
A and the inputs of the body-frame rewriting), the state names, the envelope box, the operating
points, the equilibration scales, the threshold, the budget, the versions of casadi, numpy,
scipy and sympy and :func:`code_version` (a digest of the proof's own source). Any change of
these misses the cache and proves again.

Nothing read is evaluated: the file is parsed with :func:`json.loads` refusing ``NaN`` and
``Infinity``, every field is checked for its type and range (:func:`_result`), and an entry that
does not validate, or was written for another key, is ignored, proven again and replaced. A
result read from here carries ``cached`` (its key), which the verdict line and the JSON show.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from functools import cache
from importlib.metadata import version
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.codegen import read_cache_file, write_cache_file
from ioext_pin.engine.proof import STATUSES, Counterexample, ProofBudget, ProofResult
from ioext_pin.outputs import finite_or_none

__all__ = ["proof_key", "lookup", "store", "code_version", "FORMAT"]

#: Version of the entry's layout (part of the key and of the entry).
FORMAT = 1
_SOURCES = ("proof.py", "interval.py", "certify.py", "frame.py", "symbolic.py", "operating.py",
            "proof_cache.py")


@cache
def code_version() -> str:
    """Digest of the proof's source files (read as text): a change of the method misses every
    cached proof."""
    digest = hashlib.sha256()
    for name in _SOURCES:
        digest.update(Path(__file__).with_name(name).read_bytes())
    return digest.hexdigest()[:16]


def _floats(values: Any) -> str:
    """Exact text of an array of floats (``float.hex``)."""
    return ",".join(float(v).hex() for v in np.asarray(values, float).ravel())


def proof_key(functions: Sequence[ca.Function], state_names: Sequence[str], lo: np.ndarray,
              hi: np.ndarray, points: Sequence[np.ndarray], scales: Sequence[np.ndarray],
              threshold: float, budget: ProofBudget) -> str:
    """32 hex digits naming a proof (module docstring): the ``functions`` it reads, the box
    ``lo <= x <= hi`` (SI), the operating ``points``, the equilibration ``scales``, the
    ``threshold`` and the ``budget``."""
    digest = hashlib.sha256()
    parts = [f.serialize() for f in functions] + [
        " ".join(state_names), _floats(lo), _floats(hi), *map(_floats, points),
        *map(_floats, scales), float(threshold).hex(),
        f"{budget.max_boxes} {budget.max_depth} {float(budget.seconds).hex()} {budget.batch}",
        f"format {FORMAT} code {code_version()} "
        + " ".join(f"{name} {version(name)}" for name in ("casadi", "numpy", "scipy", "sympy"))]
    for part in parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:32]


def _file(key: str) -> str:
    return f"proof-{key}.json"


_FIELDS = ("status", "bound", "threshold", "boxes", "depth", "seconds", "open_fraction",
           "depends_on", "counterexample", "message", "smallest_seen", "tight")


def _encode(result: ProofResult | None) -> dict[str, Any] | None:
    if result is None:
        return None
    ce = result.counterexample
    return {"status": result.status, "bound": finite_or_none(result.bound),
            "threshold": result.threshold, "boxes": result.boxes, "depth": result.depth,
            "seconds": result.seconds, "open_fraction": finite_or_none(result.open_fraction),
            "depends_on": list(result.depends_on),
            "counterexample": None if ce is None else {"state": ce.state,
                                                       "sigma_min": ce.sigma_min},
            "message": result.message, "smallest_seen": finite_or_none(result.smallest_seen),
            "tight": result.tight}


def _finite(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"not a finite number: {value!r:.40}")
    return float(value)


def _optional(value: Any) -> float | None:
    return None if value is None else _finite(value)


def _count(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"not a count: {value!r:.40}")
    return value


def _counterexample(data: Any, names: Sequence[str]) -> Counterexample | None:
    if data is None:
        return None
    if not isinstance(data, dict) or set(data) != {"state", "sigma_min"} \
            or not isinstance(data["state"], dict) or set(data["state"]) != set(names):
        raise ValueError("bad counterexample")
    return Counterexample({n: _finite(data["state"][n]) for n in names},
                          _finite(data["sigma_min"]))


def _result(data: Any, names: Sequence[str], key: str) -> ProofResult | None:
    """A :class:`ProofResult` from a decoded entry (``cached = key``); ValueError unless every
    field has its type and range."""
    if data is None:
        return None
    if not isinstance(data, dict) or set(data) != set(_FIELDS):
        raise ValueError("not a proof result")
    status, depends = data["status"], data["depends_on"]
    if status not in STATUSES:
        raise ValueError(f"unknown status {status!r:.40}")
    if not isinstance(depends, list) or not all(isinstance(n, str) and n in names
                                                for n in depends):
        raise ValueError("depends_on is not a list of state names")
    counterexample = _counterexample(data["counterexample"], names)
    bound, fraction = _optional(data["bound"]), _optional(data["open_fraction"])
    if (status == "violated") != (counterexample is not None) or (
            status == "proven" and bound is None) or (
            fraction is not None and not 0.0 <= fraction <= 1.0) \
            or not isinstance(data["tight"], bool) or not isinstance(data["message"], str):
        raise ValueError("inconsistent proof result")
    return ProofResult(status=status, bound=bound, threshold=_finite(data["threshold"]),
                       boxes=_count(data["boxes"]), depth=_count(data["depth"]),
                       seconds=_finite(data["seconds"]),
                       open_fraction=math.nan if fraction is None else fraction,
                       depends_on=tuple(depends), counterexample=counterexample,
                       message=data["message"], smallest_seen=_optional(data["smallest_seen"]),
                       tight=data["tight"], cached=key)


def _strict_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def lookup(key: str, names: Sequence[str], expected: Sequence[bool]
           ) -> tuple[ProofResult | None, ...] | None:
    """The cached proofs of ``key`` (one per matrix, None where none was run: ``expected``
    says which were), each marked ``cached``; None when there is no valid entry."""
    raw = read_cache_file(_file(key))
    if raw is None:
        return None
    try:
        data = json.loads(raw.decode("utf-8"), parse_constant=_strict_constant)
        if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("key") != key:
            return None
        results = data.get("results")
        if not isinstance(results, list) or len(results) != len(expected):
            return None
        out = tuple(_result(r, names, key) for r in results)
    except (ValueError, UnicodeDecodeError, KeyError, TypeError):
        return None                           # corrupt or foreign: proven again and replaced
    if [r is not None for r in out] != list(expected):
        return None
    return out


def store(key: str, results: Sequence[ProofResult | None]) -> None:
    """Keep ``results`` under ``key`` (atomically; a failure to write is ignored)."""
    entry = {"format": FORMAT, "key": key, "results": [_encode(r) for r in results]}
    try:
        text = json.dumps(entry, allow_nan=False)
    except ValueError:
        return                                # a non-finite value: not cached
    write_cache_file(_file(key), text.encode("utf-8"))
