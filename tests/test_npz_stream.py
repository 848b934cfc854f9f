"""The streamed NPZ (ioext_pin.npz_stream) and the run file a simulation streams into it."""

from __future__ import annotations

import subprocess
import zipfile

import numpy as np
import pytest

from ioext_pin.npz_stream import StreamedNpz
from ioext_pin.outputs import strict_json_dumps
from ioext_pin.sim import load_scenario, simulate
from ioext_pin.sim.result import SimResult


def _written(path, blocks=(0, 7, 300, 301, 1000)):
    """A streamed archive of three reserved arrays (one without columns) in uneven blocks and
    three small ones; returns the arrays written."""
    rng = np.random.default_rng(5)
    wide = rng.standard_normal((1000, 20))
    arrays = {"t": np.arange(1000.0), "x": wide[:, 3:10], "none": np.zeros((1000, 0)),
              "counts": rng.integers(0, 9, (1000, 2))}
    npz = StreamedNpz(path)
    for key, value in arrays.items():
        npz.reserve(key, value.shape, value.dtype)
    for start, stop in zip(blocks[:-1], blocks[1:]):
        for key, value in arrays.items():
            npz.write_rows(key, start, value[start:stop])       # strided views, as the sim's
    mapped = npz.mapped()
    small = {"names": np.array(["vx", "theta"]), "status": np.array("completed"),
             "config": np.array('{"seed": 3}'), "limits": np.ones((2, 2))}
    npz.close(small)
    return arrays | small, mapped


def test_a_streamed_archive_reads_like_savez(tmp_path):
    path = tmp_path / "run.npz"
    arrays, mapped = _written(path)
    with zipfile.ZipFile(path) as archive:
        assert archive.testzip() is None                       # every member's CRC
        assert all(i.compress_type == zipfile.ZIP_STORED for i in archive.infolist())
    np.savez(tmp_path / "reference.npz", **arrays)
    with np.load(path) as got, np.load(tmp_path / "reference.npz") as want:
        assert got.files == want.files == list(arrays)
        for key in want.files:
            assert got[key].dtype == want[key].dtype and got[key].shape == want[key].shape
            assert np.array_equal(got[key], want[key])         # the same bytes
    for key in ("t", "x", "none", "counts"):
        assert np.array_equal(mapped[key], arrays[key])
        assert mapped[key].ctypes.data % 64 == 0 and mapped[key].flags.aligned
    mapped["x"][0, 0] = 1e9                                    # copy-on-write: not the file
    with np.load(path) as again:
        assert again["x"][0, 0] == arrays["x"][0, 0]
    unzip = subprocess.run(["unzip", "-tq", str(path)], capture_output=True, text=True)
    if unzip.returncode != 127:                               # Info-ZIP agrees, where present
        assert "No errors detected" in unzip.stdout, unzip.stdout + unzip.stderr


def test_rows_come_in_order_with_the_reserved_shape(tmp_path):
    npz = StreamedNpz(tmp_path / "a.npz")
    npz.reserve("x", (10, 3))
    with pytest.raises(ValueError, match="expected row 0, got 5"):
        npz.write_rows("x", 5, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        npz.write_rows("x", 0, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="beyond"):
        npz.write_rows("x", 0, np.zeros((11, 3)))
    npz.write_rows("x", 0, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="rows missing from x"):
        npz.close()
    npz.abort()
    with pytest.raises(FileExistsError):                      # never over an existing file
        StreamedNpz(tmp_path / "a.npz")


def _same_run(a: SimResult, b: SimResult) -> None:
    for name in ("t", "x", "y", "yd", "u", "contact_force", "tip_position", "aux_thrust",
                 "rotor_thrust", "v1", "internal_reference"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.status == b.status
    assert strict_json_dumps(a.config) == strict_json_dumps(b.config)   # tuples load as lists


@pytest.mark.parametrize("settings", [["duration=3"], ["duration=6", "limits.max_speed=1.0"]],
                         ids=["completed", "stopped early"])
def test_a_streamed_run_file_holds_the_run_as_save_writes_it(tmp_path, settings):
    """The run streamed to its file while it flies: the same result as a run kept in memory
    (the same compiled folds on the same inputs), and a file with the same arrays, bytes and
    keys as SimResult.save's; a run stopped early is rewritten at its length."""
    scenario = load_scenario("scenario1", settings)
    kept = simulate(scenario, controller="quad-io")
    streamed = simulate(scenario, controller="quad-io", run_file=tmp_path / "streamed.npz")
    _same_run(kept, streamed)
    assert len(kept.t) < 6001 if "limits.max_speed=1.0" in settings else kept.completed
    kept.save(tmp_path / "saved.npz")
    with np.load(tmp_path / "streamed.npz") as got, np.load(tmp_path / "saved.npz") as want:
        assert got.files == want.files
        for key in want.files:
            assert got[key].dtype == want[key].dtype
            assert np.array_equal(got[key], want[key]), key
    _same_run(SimResult.load(tmp_path / "streamed.npz"), kept)


def test_simulate_streams_its_run_file_and_compresses_on_request(tmp_path, capsys):
    """``ioext simulate``: the run file stored (streamed) by default, deflated with
    ``--compress``; the same keys and arrays either way, and no temporary file left."""
    from ioext_pin.cli import main

    for folder, extra in (("plain", []), ("packed", ["--compress"])):
        assert main(["simulate", "scenario1", "--set", "duration=1.5", "--set",
                     "controller=quad-io", "--out", str(tmp_path / folder), *extra]) == 0
    capsys.readouterr()
    plain, packed = (tmp_path / f / "scenario1_quad-io.npz" for f in ("plain", "packed"))
    with zipfile.ZipFile(plain) as a, zipfile.ZipFile(packed) as b:
        assert {i.compress_type for i in a.infolist()} == {zipfile.ZIP_STORED}
        assert {i.compress_type for i in b.infolist()} == {zipfile.ZIP_DEFLATED}
    with np.load(plain) as a, np.load(packed) as b:
        assert a.files == b.files and "x" in a.files and "config" in a.files
        for key in a.files:
            assert np.array_equal(a[key], b[key]), key
    assert not [p for p in tmp_path.rglob("*") if ".tmp" in p.name]
