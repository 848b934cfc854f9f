"""The closed forms of det Γ and det A as cached data, evaluated with numpy (no sympy import).

:func:`summary` returns :func:`ioext_pin.gamma.closed_form.summary_data` of a platform: derived by
sympy once (about a second, plus sympy's import), then kept as JSON under
:func:`ioext_pin.codegen.cache_directory` (the compiled code's cache, read and written through
its ownership checks: :func:`ioext_pin.codegen.read_cache_file`), keyed by a hash of the
platform's parameters and the derivation's version. Its expressions come as trees of
:data:`TREE_OPERATIONS` on state names and exact numbers, which :func:`evaluate` interprets with
numpy on broadcast arrays (a map's two grid axes), so a map with a warm cache never imports
sympy.

Nothing read from the cache is evaluated as code (issue 23: a cached ``eval`` of numpy code was
a way to run anything): a tree is data, its operations come from a fixed table, its leaves are
state names and numbers, and a cached summary whose trees do not validate
(:func:`evaluate_tree`) is derived again and replaced.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.gamma.closed_form_parameters import parameters
from ioext_pin.platforms.model import Platform
from ioext_pin.platforms.quadrotor import STATE_NAMES

__all__ = ["summary", "evaluate", "evaluate_tree", "TREE_OPERATIONS"]

#: Operations of an expression tree (``[name, *operands]``) and their numpy functions; the
#: leaves are ``["sym", state name]``, ``["int", n]``, ``["rat", p, q]`` and ``["float", x]``.
TREE_OPERATIONS: dict[str, tuple[int | None, Callable[..., Any]]] = {
    "add": (None, lambda *a: functools.reduce(np.add, a)),
    "mul": (None, lambda *a: functools.reduce(np.multiply, a)),
    "pow": (2, np.power), "cos": (1, np.cos), "sin": (1, np.sin), "tan": (1, np.tan),
    "abs": (1, np.abs),
}



@cache
def derivation_id() -> str:
    """Digest of the derivation's own source (``closed_form.py``, read as text: no sympy import)
    and of this module's: part of the on-disk cache key, so that a change of either (of the
    derivation or of the summary's content) invalidates the cached summaries."""
    digest = hashlib.sha256()
    for name in ("closed_form.py", "closed_form_parameters.py", "closed_form_summary.py"):
        digest.update(Path(__file__).with_name(name).read_bytes())
    return digest.hexdigest()[:16]


def _number(node: list[Any]) -> float:
    """The value of a number leaf; ValueError unless it is one."""
    kind, *values = node
    if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                             for v in values):
        raise ValueError(f"bad number {node!r:.80}")
    if kind == "int" and len(values) == 1 and isinstance(values[0], int):
        return float(values[0])
    if kind == "rat" and len(values) == 2 and all(isinstance(v, int) for v in values) \
            and values[1] > 0:
        return values[0] / values[1]
    if kind == "float" and len(values) == 1 and math.isfinite(values[0]):
        return float(values[0])
    raise ValueError(f"bad number {node!r:.80}")


def evaluate_tree(node: Any, values: Mapping[str, np.ndarray]) -> Any:
    """The expression tree ``node`` (module docstring) at ``values`` (state name -> array);
    ValueError for anything that is not a well-formed tree of :data:`TREE_OPERATIONS`."""
    if not isinstance(node, list) or not node or not isinstance(node[0], str):
        raise ValueError(f"not an expression tree: {node!r:.80}")
    kind, *operands = node
    if kind == "sym":
        if len(operands) != 1 or operands[0] not in STATE_NAMES:
            raise ValueError(f"unknown symbol in {node!r:.80}")
        return values[operands[0]]
    if kind in ("int", "rat", "float"):
        return _number(node)
    if kind not in TREE_OPERATIONS:
        raise ValueError(f"unknown operation {kind!r:.40}")
    arity, function = TREE_OPERATIONS[kind]
    if not operands or (arity is not None and len(operands) != arity):
        raise ValueError(f"{kind} with {len(operands)} operands")
    return function(*(evaluate_tree(o, values) for o in operands))


def _valid(data: Any, platform: Platform) -> bool:
    """A cached summary of ``platform`` whose trees are well formed (evaluated at one state)."""
    if not isinstance(data, dict) or data.get("platform") != str(platform.name):
        return False
    trees = data.get("trees")
    expressions = [data.get("det_gamma"), data.get("det_A"), *data.get("gamma_factors", []),
                   *data.get("A_factors", [])]
    if not isinstance(trees, dict) or not all(isinstance(e, str) and e in trees
                                              for e in expressions):
        return False
    ones = {name: np.ones(1) for name in STATE_NAMES}
    try:
        with np.errstate(all="ignore"):
            for tree in trees.values():
                evaluate_tree(tree, ones)
    except (ValueError, TypeError, RecursionError, OverflowError):
        return False
    return True


def summary(platform: Platform) -> dict[str, Any]:
    """:func:`ioext_pin.gamma.closed_form.summary_data`, cached on disk by parameter hash
    (:func:`ioext_pin.codegen.write_cache_file`: atomic); a cached entry that is not a valid
    summary of this platform is derived again."""
    from ioext_pin.codegen import read_cache_file, write_cache_file

    key = hashlib.sha256(repr((derivation_id(), parameters(platform))).encode()).hexdigest()[:20]
    name = f"closed_form_{key}.json"
    cached = read_cache_file(name)
    if cached is not None:
        try:
            data = json.loads(cached)
        except (ValueError, RecursionError):
            data = None
        if _valid(data, platform):
            return data
    from ioext_pin.gamma.closed_form import summary_data

    data = summary_data(platform)
    write_cache_file(name, json.dumps(data, indent=1).encode())
    return data


def evaluate(data: Mapping[str, Any], expression: str,
             values: Mapping[str, float | np.ndarray]) -> np.ndarray:
    """``expression`` (one of ``data``'s, e.g. ``data["det_gamma"]``) at the states given by
    ``values`` (state name -> number or array; arrays broadcast, e.g. a grid's x axis (1, nx)
    and y axis (ny, 1)); inf/NaN where the expression has a pole. Interprets the expression's
    tree (:func:`evaluate_tree`), never its text."""
    tree = data["trees"][expression]
    namespace = {name: np.asarray(values[name], float) for name in STATE_NAMES}
    shape = np.broadcast_shapes(*(v.shape for v in namespace.values()))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        result = evaluate_tree(tree, namespace)
    return np.broadcast_to(np.asarray(result, float), shape).copy()
