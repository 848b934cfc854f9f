"""The proof cache (:mod:`ioext_pin.engine.proof_cache`): a cached proof equals the fresh one and
says so; a changed envelope or platform misses; a corrupt or foreign entry is proven again.

The fresh proof of quad_io_single's default envelope is certified once (fixture ``proven``);
each test starts from a copy of the cache folder that proof left."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from _platform_files import bundled_text

from ioext_pin.cli import main
from ioext_pin.engine.certify import certify
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.proof import ProofBudget
from ioext_pin.platforms.quadrotor import load_problem


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("IOEXT_CACHE", str(folder))
    return folder


def _entries(folder):
    return sorted(folder.glob("proof-*.json"))


@pytest.fixture(scope="module")
def proven(tmp_path_factory):
    """The fresh proof of the bundled quad_io_single over its default envelope, certified once
    into an empty cache folder, which then holds its one entry: ``(certificate, folder)``."""
    folder = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("IOEXT_CACHE", str(folder))
        problem = load_problem("quad_io_single")
        fresh = certify(problem, problem.default_envelope)
    assert fresh.status == "proven" and all(p.cached is None for p in _proofs(fresh))
    (entry,) = _entries(folder)
    return fresh, folder


@pytest.fixture
def fresh(cache, proven):
    """``cache`` as the fresh proof of :func:`proven` left its folder (a copy: modes, times
    and the one entry); that proof."""
    certificate, folder = proven
    shutil.copytree(folder, cache)
    return certificate


def _proofs(cert):
    return [c.proof for c in (cert.gamma, cert.internal)]


@pytest.mark.xdist_group("quad-io-single-proof")   # one proven fixture
def test_cached_proof_equals_the_fresh_one_and_says_so(cache, fresh, capsys):
    problem = load_problem("quad_io_single")
    assert fresh.status == "proven" and len(_entries(cache)) == 1
    again = certify(load_problem("quad_io_single"), problem.default_envelope)
    for a, b in zip(_proofs(fresh), _proofs(again)):
        assert a.cached is None and b.cached is not None
        assert (a.status, a.bound, a.boxes, a.depth, a.depends_on, a.tight) == \
               (b.status, b.bound, b.boxes, b.depth, b.depends_on, b.tight)
    assert main(["check", "quad_io_single", "--samples", "100", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == "proven" and data["cached"] is True
    assert data["condition2"]["proof"]["cached"] is True
    assert data["condition2"]["bound"] == fresh.gamma.proof.bound
    assert main(["check", "quad_io_single", "--samples", "100"]) == 0
    verdict = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("verdict:")]
    assert verdict[0].startswith("verdict: proven (cached proof ")


@pytest.mark.xdist_group("quad-io-single-proof")   # one proven fixture
def test_changed_envelope_or_platform_misses(cache, fresh, tmp_path):
    problem = load_problem("quad_io_single")
    text = open(str(Envelope.default().source)).read()
    narrow = tmp_path / "narrow.toml"
    narrow.write_text(text.replace('phi = { range = [-60.0, 60.0], unit = "deg" }',
                                   'phi = { range = [-50.0, 60.0], unit = "deg" }'))
    assert narrow.read_text() != text
    other = certify(problem, Envelope.load(narrow))
    assert all(p.cached is None for p in _proofs(other)) and len(_entries(cache)) == 2
    tilted = tmp_path / "tilted.toml"
    src = bundled_text("quad_io_single")
    tilted.write_text(src.replace("axis = [1.0, 0.0, 0.0]", "axis = [1.0, 0.0, 0.05]", 1))
    assert tilted.read_text() != src
    variant = load_problem(tilted)
    moved = certify(variant, variant.default_envelope)
    assert all(p.cached is None for p in _proofs(moved)) and len(_entries(cache)) == 3


@pytest.mark.parametrize("damage", [
    lambda raw: raw[: len(raw) // 2],                                        # cut short
    lambda raw: raw.replace(b'"proven"', b'"proved"', 1),                     # unknown status
    lambda raw: raw.replace(b'"bound": 0.', b'"bound": NaN, "x": 0.', 1),     # not strict JSON
    lambda raw: raw.replace(b'"tight": true', b'"tight": "yes"', 1),          # a wrong type
    lambda raw: b"__import__('os').system('false')",                          # not JSON at all
])
@pytest.mark.xdist_group("quad-io-single-proof")   # one proven fixture
def test_corrupt_entry_is_proven_again_and_replaced(cache, fresh, damage):
    problem = load_problem("quad_io_single")
    (entry,) = _entries(cache)
    raw = entry.read_bytes()
    damaged = damage(raw)
    assert damaged != raw
    entry.write_bytes(damaged)
    again = certify(problem, problem.default_envelope)
    assert all(p.cached is None for p in _proofs(again))            # recomputed
    assert again.gamma.proof.bound == pytest.approx(fresh.gamma.proof.bound, rel=1e-12)
    replaced = json.loads(entry.read_bytes())                        # and replaced
    assert replaced["key"] == json.loads(raw)["key"]
    assert [r["bound"] for r in replaced["results"]] == [p.bound for p in _proofs(again)]


@pytest.mark.xdist_group("quad-io-single-proof")   # one proven fixture
def test_foreign_entry_under_another_name_is_ignored(cache, fresh):
    """An entry copied to another key's name (its own key inside) is not taken for that key."""
    problem = load_problem("quad_io_single")
    (entry,) = _entries(cache)
    lo, hi = problem.default_envelope.bounds(problem)
    text = open(str(Envelope.default().source)).read()
    env_path = cache.parent / "wider.toml"
    env_path.write_text(text.replace('vx = [-5.0, 5.0]', 'vx = [-6.0, 6.0]'))
    wider = Envelope.load(env_path)
    assert not np.array_equal(wider.bounds(problem)[0], lo)
    first = certify(problem, wider)                       # a second entry, then overwrite it
    assert all(p.cached is None for p in _proofs(first))
    (other,) = [e for e in _entries(cache) if e != entry]
    other.write_bytes(entry.read_bytes())
    again = certify(problem, wider)
    assert all(p.cached is None for p in _proofs(again))


def test_a_violated_proof_is_cached_with_its_counterexample(cache, tmp_path):
    """f3 reaching 0 (the internal A singular there): the counterexample comes back from the
    cache as it was found (its open volume undefined: NaN, written as null). Γ's proof runs to
    its budget and is undecided (cached as such too) at 0.5 s of CPU as at 2 s; the internal
    A's counterexample is found long before."""
    text = open(str(Envelope.default().source)).read()
    env_path = tmp_path / "f3_to_zero.toml"
    env_path.write_text(text.replace('f3 = { range = [0.3, 2.0], unit = "weight" }',
                                     "f3 = [-1.0, 40.0]"))
    problem = load_problem("quad_io_single")
    budget = ProofBudget(seconds=0.5)
    fresh = certify(problem, Envelope.load(env_path), budget=budget)
    again = certify(problem, Envelope.load(env_path), budget=budget)
    assert fresh.status == again.status == "violated"
    for a, b in zip(_proofs(fresh), _proofs(again)):
        if a is None:
            assert b is None
            continue
        assert b.cached is not None and a.status == b.status
        if a.counterexample is not None:
            assert a.counterexample == b.counterexample
            assert abs(b.counterexample.state["f3"]) < 1.0
