"""Issue 23, "hostile inputs" and "exit 3 for user files": files and arguments someone else may
hand a user, each run through the CLI as the user would.

Every probe must end in exit code 2 with exactly one ``ioext: error:`` line on stderr (no
traceback, no internal error, stdout strict JSON or empty for ``--json`` commands) or, where the
input can be read despite the damage, in a normal result: crafted run NPZ files (``ioext
play``), study ``index.json`` files (``play DIR --run N / --worst``), corrupted ULogs (``log``
/ ``identify --json``), deeply nested TOML, out-of-range numbers, non-UTF-8 paths and
symbolic-link loops.
"""

from __future__ import annotations

import io
import json
import struct
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _runs import write_run

from ioext_pin.cli import main
from ioext_pin.outputs import strict_json_loads

REPO = Path(__file__).resolve().parents[1]
INTERNAL_MODEL = """format = "ioext-internal-controller/1"
[internal_controller]
mass = {mass}
inertia = {inertia}
[internal_controller.gains]
vx = [8.0, 12.0, 6.0]
vy = [8.0, 12.0, 6.0]
vz = [8.0, 12.0, 6.0]
psi = [4.0, 4.0]
"""
DIAGONAL = "[[0.0207, 0.0, 0.0], [0.0, 0.0207, 0.0], [0.0, 0.0, 0.0207]]"


def refused(capsys, argv: list[str], needle: str = "") -> str:
    """Run ``ioext ARGV``: exit 2, one ``ioext: error:`` line containing ``needle``, no
    traceback; stdout empty or one strict JSON document. Returns the error line."""
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    shown = f"ioext {argv}\n-> exit {code}\nstderr: {err}\nstdout: {out[:400]}"
    assert code == 2, shown
    assert err.startswith("ioext: error:") and err.count("\n") == 1, shown
    assert "Traceback" not in err and "internal error" not in err, shown
    assert needle in err, shown
    if out.strip():
        strict_json_loads(out)
    return err


# --------------------------------------------------------------------------- run files (NPZ)

@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    return write_run(tmp_path_factory.mktemp("good") / "run.npz", duration=1.0, rate=50.0)


def _arrays(good_run: Path) -> dict[str, np.ndarray]:
    with np.load(good_run) as data:
        return dict(data)


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _npy_header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    text = "{'descr': '%s', 'fortran_order': False, 'shape': %r, }" % (descr, shape)
    text += " " * ((64 - (10 + len(text) + 1) % 64) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text.encode()


def _changed(**changes):
    """A variant: arrays replaced (None: removed)."""
    def make(arrays, path):
        for name, value in changes.items():
            if value is None:
                arrays.pop(name)
            else:
                arrays[name] = value(arrays) if callable(value) else value
        np.savez(path, **arrays)
    return make


def _config(config: object):
    return _changed(config=np.array(json.dumps(config) if not isinstance(config, str)
                                    else config))


def _raw(make_bytes):
    def make(arrays, path):
        path.write_bytes(make_bytes(arrays))
    return make


def _huge_header(arrays, path):
    """``x.npy`` declares 10^12 x 18 floats and holds 64 bytes."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, value in arrays.items():
            data = _npy_header((10**12, 18)) + bytes(64) if name == "x" else _npy(value)
            archive.writestr(f"{name}.npy", data)


def _object_member(arrays, path):
    """``t.npy`` a pickled object array (np.save's default allow_pickle)."""
    np.savez(path, **{**arrays, "t": np.array([1.0, "a"], dtype=object)})


def _plain_npy(arrays, path):
    with open(path, "wb") as handle:
        np.save(handle, arrays["t"])


def _truncated(arrays, path):
    np.savez_compressed(path, **arrays)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


def _bad_crc(arrays, path):
    np.savez(path, **arrays)
    data = bytearray(path.read_bytes())
    at = data.find(b"\x93NUMPY", data.find(b"x.npy")) + 200
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))


def _not_npy_member(arrays, path):
    np.savez(path, **arrays)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr("notes.txt", "hello")


n_of = len   # readability of the lambdas below

NPZ_PROBES = {
    "t two-dimensional": (_changed(t=lambda a: a["t"].reshape(-1, 1)), "one-dimensional"),
    "t zero-dimensional": (_changed(t=np.array(1.0)), "one-dimensional"),
    "t complex": (_changed(t=lambda a: a["t"] + 1j), "complex128 data"),
    "t datetime": (_changed(t=lambda a: np.arange(n_of(a["t"])).astype("datetime64[s]")),
                   "datetime64"),
    "t text": (_changed(t=lambda a: np.array(["a"] * n_of(a["t"]))), "expected real numbers"),
    "t structured": (_changed(t=lambda a: np.zeros(n_of(a["t"]), [("a", float)])),
                     "expected real numbers"),
    "yd one-dimensional": (_changed(yd=lambda a: a["yd"][:, 0]), "yd must be two-dimensional"),
    "tip two columns": (_changed(tip_position=lambda a: a["tip_position"][:, :2]),
                        "tip_position has 2 columns"),
    "force one-dimensional": (_changed(contact_force=lambda a: a["contact_force"][:, 0]),
                              "contact_force must be two-dimensional"),
    "x missing": (_changed(x=None), "no array 'x'"),
    "status missing": (_changed(status=None), "no array 'status'"),
    "status numbers": (_changed(status=np.arange(3)), "'status' must be one text"),
    "names two-dimensional": (_changed(state_names=lambda a: a["state_names"].reshape(2, -1)),
                              "must be a list of names"),
    "rotor limits flat": (_changed(rotor_limits=np.zeros(12)), "rotor_limits must be"),
    "rotor limits nan": (_changed(rotor_limits=lambda a: a["rotor_limits"] * np.nan),
                         "rotor_limits must be"),
    "config not json": (_config("{nope"), "invalid JSON"),
    "config NaN": (_config('{"wall": {"normal": [NaN, 1, 0], "offset": 1}}'), "NaN"),
    "config a list": (_config([1, 2]), "not a JSON object"),
    "config nested": (_config("[" * 100_000 + "]" * 100_000), "nested deeper"),
    "wall a string": (_config({"wall": "x"}), "config 'wall' must be"),
    "wall zero normal": (_config({"wall": {"normal": [0, 0, 0], "offset": 1}}),
                         "config 'wall' must be"),
    "wall two numbers": (_config({"wall": {"normal": [0, 1], "offset": 1}}),
                         "config 'wall' must be"),
    "wall offset inf": (_config({"wall": {"normal": [0, 1, 0], "offset": 1e999}}),
                        "non-standard constant Infinity"),
    "wall offset a string": (_config({"wall": {"normal": [0, 1, 0], "offset": "x"}}),
                             "config 'wall' must be"),
    "platform a number": (_config({"platform": 5}), "config 'platform' must be a file name"),
    "object array": (_object_member, "Python objects"),
    "huge declared shape": (_huge_header, "declares shape (1000000000000, 18)"),
    "plain npy": (_plain_npy, "not a run file"),
    "empty file": (_raw(lambda a: b""), "not a run file"),
    "random bytes": (_raw(lambda a: np.random.default_rng(0).bytes(4096)), "not a run file"),
    "truncated": (_truncated, "not a run file"),
    "corrupt data (crc)": (_bad_crc, "not a run file"),
    "extra member": (_not_npy_member, "'notes.txt' is not one .npy array"),
    # kept as they are (exit 2 today): the same contract
    "x nan": (_changed(x=lambda a: a["x"] * np.nan), "non-finite"),
    "rows mismatch": (_changed(x=lambda a: a["x"][:-3]), "rows"),
    "no samples": (_changed(**{k: (lambda a, k=k: a[k][:0]) for k in (
        "t", "x", "y", "yd", "u", "contact_force", "tip_position", "aux_thrust",
        "rotor_thrust")}), "at least two samples"),
}


@pytest.mark.parametrize("case", sorted(NPZ_PROBES))
def test_crafted_run_file_is_one_line(case, good_run, tmp_path, capsys):
    make, needle = NPZ_PROBES[case]
    path = tmp_path / "run.npz"
    make(_arrays(good_run), path)
    err = refused(capsys, ["play", str(path), "--html", str(tmp_path / "p.html")], needle)
    assert str(path) in err
    assert not (tmp_path / "p.html").exists()


def test_zip_bomb_is_refused_before_decompressing(good_run, tmp_path, capsys, monkeypatch):
    """``t.npy`` holding 64 MiB of zeros (65 kB compressed) with the limit lowered to 16 MiB:
    the declared size is refused from the zip directory; no 64 MiB array is built."""
    monkeypatch.setattr("ioext_pin.inputs.MAX_NPZ_BYTES", 16 * 2**20)
    path = tmp_path / "bomb.npz"
    count = 8 * 2**20
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, value in _arrays(good_run).items():
            if name != "t":
                archive.writestr(f"{name}.npy", _npy(value))
        archive.writestr("t.npy", _npy_header((count,)) + bytes(8 * count))
    assert path.stat().st_size < 2**20
    loads = []
    monkeypatch.setattr("numpy.lib.format.read_array",
                        lambda *a, **k: loads.append(1) or pytest.fail("decompressed"))
    refused(capsys, ["play", str(path), "--html", str(tmp_path / "p.html")],
            "uncompressed, more than the 16777216 bytes accepted")
    assert loads == []


def test_a_huge_time_span_plays(good_run, tmp_path, capsys):
    """Finite, increasing times over 1e300 s: keyframes are the samples (no 1e301-long grid)."""
    arrays = _arrays(good_run)
    arrays["t"] = np.linspace(0.0, 1e300, len(arrays["t"]))
    path = tmp_path / "long.npz"
    np.savez(path, **arrays)
    code = main(["play", str(path), "--html", str(tmp_path / "p.html")])
    err = capsys.readouterr().err
    assert code in (0, 2) and "Traceback" not in err and "internal error" not in err, err
    if code == 0:          # drawn: no infinity reached the page (the reference's float32 cast)
        page = (tmp_path / "p.html").read_text()
        assert "Infinity" not in page and "NaN" not in page
    else:
        assert "beyond what the viewer can draw" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- study index.json

@pytest.fixture
def study(good_run, tmp_path) -> Path:
    folder = tmp_path / "study"
    (folder / "runs").mkdir(parents=True)
    (folder / "runs" / "run_000.npz").write_bytes(good_run.read_bytes())
    return folder


def _index(runs: object = None, worst: object = 0) -> str:
    runs = [{"run": 0, "file": "runs/run_000.npz", "status": "completed", "score": 1.0}] \
        if runs is None else runs
    return json.dumps({"format": "ioext-study-index/1", "rate_hz": 25, "worst": worst,
                       "runs": runs})


INDEX_PROBES = {
    "not json": ("{runs: [", ["--run", "0"], "invalid JSON"),
    "a list": ("[1, 2]", ["--run", "0"], "not a study index"),
    "runs a dict": ('{"runs": {"0": {"file": "runs/run_000.npz"}}}', ["--run", "0"],
                    "not a study index"),
    "runs of numbers": ('{"runs": [1, 2]}', ["--run", "0"], "not a study index"),
    "file a number": (_index([{"file": 5}]), ["--run", "0"], "has no file name"),
    "file absolute": (_index([{"file": "/etc/passwd"}]), ["--run", "0"], "outside the study"),
    "file escapes": (_index([{"file": "../../x.npz"}]), ["--run", "0"], "outside the study"),
    "file with NUL": (_index([{"file": "runs/\u0000.npz"}]), ["--run", "0"], "no file name"),
    "worst huge": (_index(worst=1e308), ["--worst"], "no run 1e+308"),
    "worst true": (_index(worst=True), ["--worst"], "no run True"),
    "worst a string": (_index(worst="0"), ["--worst"], "no run '0'"),
    "worst digits": ('{"worst": ' + "9" * 5000 + ', "runs": []}', ["--worst"], "invalid JSON"),
    "worst NaN": ('{"worst": NaN, "runs": []}', ["--worst"], "invalid JSON"),
    "nested": ('{"runs": ' + "[" * 50_000 + "]" * 50_000 + "}", ["--run", "0"],
               "nested deeper"),
    "run huge": (_index(), ["--run", "9" * 400], "no run 99999"),
    "missing runs": ('{"worst": 0}', ["--worst"], "not a study index"),
    "binary": ("\u0000\u0001", ["--run", "0"], "binary data"),
}


@pytest.mark.parametrize("case", sorted(INDEX_PROBES))
def test_crafted_study_index_is_one_line(case, study, capsys):
    text, which, needle = INDEX_PROBES[case]
    (study / "index.json").write_text(text)
    err = refused(capsys, ["play", str(study), *which, "--html", str(study / "p.html")], needle)
    assert "index.json" in err


def test_a_study_link_out_of_the_folder_is_refused(study, good_run, capsys):
    (study / "runs" / "run_000.npz").unlink()
    (study / "runs" / "run_000.npz").symlink_to(good_run)
    (study / "index.json").write_text(_index())
    refused(capsys, ["play", str(study), "--run", "0", "--html", str(study / "p.html")],
            "outside the study folder")


def test_a_valid_study_still_plays(study, capsys):
    (study / "index.json").write_text(_index())
    assert main(["play", str(study), "--worst", "--html", str(study / "p.html")]) == 0
    assert (study / "p.html").stat().st_size > 10_000


# --------------------------------------------------------------------------- ULogs

@pytest.fixture(scope="module")
def flight_topics():
    """The topics of a 3 s airborne flight (tool frames -> PX4), ready to be corrupted (short:
    `ioext identify` fits every sample)."""
    from test_flightlog_ulog import _record

    from ioext_pin.flightlog.ulog_format import Topic
    from ioext_pin.flightlog.ulog_io import _topics
    from ioext_pin.platforms.model import load_platform

    record = _record(load_platform(), seconds=3.0, dt=0.004, landed_until=0.5)
    return {name: Topic(name, fields, values["timestamp"], values)
            for name, (fields, values) in _topics(record).items()}


def _write_log(path: Path, topics: dict) -> Path:
    from ioext_pin.flightlog.ulog_format import write_ulog_file

    return write_ulog_file(path, list(topics.values()), info={"sys_name": "PX4"},
                           parameters={"MAV_TYPE": 2}, start_us=1_000_000)


def _with_values(topics, name, **values):
    from ioext_pin.flightlog.ulog_format import Topic

    topic = topics[name]
    changed = {**topic.values, **values}
    return {**topics, name: Topic(name, topic.fields, topic.timestamp, changed)}


class _StampedTopic:
    """A topic whose data messages carry ``stamps`` (file order unchanged): a clock that steps
    back or repeats."""

    def __init__(self, topic, stamps):
        self._topic, self._stamps = topic, np.asarray(stamps, np.uint64)

    def __getattr__(self, name):
        return getattr(self._topic, name)

    def data_messages(self, msg_id):
        rows = self._topic.data_messages(msg_id).copy()
        rows[:, 6:14] = self._stamps.astype("<u8").view(np.uint8).reshape(len(rows), 8)
        return rows


def _stamped(topics, name, make_stamps):
    topic = topics[name]
    return {**topics, name: _StampedTopic(topic, make_stamps(topic.timestamp.copy()))}


def _zero_quaternions(topics):
    q = topics["vehicle_attitude"].values["q"].copy()
    q[::3] = 0.0
    return _with_values(topics, "vehicle_attitude", q=q)


def _all_zero_quaternions(topics):
    q = np.zeros_like(topics["vehicle_attitude"].values["q"])
    return _with_values(topics, "vehicle_attitude", q=q)


def _repeated_times(stamps):
    stamps[1::2] = stamps[::2][:len(stamps[1::2])]
    return stamps


def _step_back(stamps):
    stamps[len(stamps) // 2:] -= np.uint64(500_000)
    return stamps


#: case -> (corruption of the topics, expected exit codes)
ULOG_PROBES = {
    "zero-norm quaternions": (_zero_quaternions, (0,)),
    "all quaternions zero": (_all_zero_quaternions, (2,)),
    "rates: repeated times": (lambda t: _stamped(t, "vehicle_angular_velocity",
                                                 _repeated_times), (0,)),
    "attitude: repeated times": (lambda t: _stamped(t, "vehicle_attitude", _repeated_times),
                                 (0,)),
    "rates: clock steps back": (lambda t: _stamped(t, "vehicle_angular_velocity", _step_back),
                                (0, 2)),
    "position: clock steps back": (lambda t: _stamped(t, "vehicle_local_position",
                                                      _step_back), (0, 2)),
}


def _run_json(capsys, argv: list[str], codes: tuple[int, ...]) -> tuple[int, object, str]:
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    shown = f"ioext {argv}\n-> exit {code}\nstderr: {err}\nstdout: {out[:400]}"
    assert code in codes, shown
    assert "Traceback" not in err and "internal error" not in err, shown
    data = json.loads(out) if out.strip() else None      # stdout: one JSON document only
    if code == 2:
        assert err.startswith("ioext: error:") and err.count("\n") == 1, shown
        assert data is None, shown
    else:
        assert isinstance(data, dict), shown
    return code, data, err


@pytest.mark.parametrize("command", ["log", "identify"])
@pytest.mark.parametrize("case", sorted(ULOG_PROBES))
def test_corrupted_ulog(case, command, flight_topics, tmp_path, capsys):
    corrupt, codes = ULOG_PROBES[case]
    path = _write_log(tmp_path / "f.ulg", corrupt(flight_topics))
    # identify may also find that the damaged flight fits no model (exit 1, its JSON) or lacks
    # what it needs (exit 2)
    codes = codes if command == "log" else tuple(sorted(set(codes) | {1, 2}))
    _run_json(capsys, [command, str(path), "--json", "--out", str(tmp_path / "o")], codes)


def test_zero_filled_tail_is_not_parsed_byte_by_byte(flight_topics, tmp_path, capsys):
    """10 MB of zeros after the data (a logger that died with preallocated space): read the
    flight in about the time of the flight alone (pyulog alone: ~30 s)."""
    path = _write_log(tmp_path / "f.ulg", flight_topics)
    clean = tmp_path / "clean.ulg"
    clean.write_bytes(path.read_bytes())
    with open(path, "ab") as handle:
        handle.write(bytes(10 * 2**20))
    start = time.perf_counter()
    _, data, _ = _run_json(capsys, ["log", str(path), "--json", "--out", str(tmp_path / "o")],
                           (0,))
    assert time.perf_counter() - start < 20.0
    assert any("bytes are zeros" in m for m in data["reader_messages"])
    _, reference, _ = _run_json(capsys, ["log", str(clean), "--json", "--out",
                                         str(tmp_path / "o2")], (0,))
    assert data["samples"] == reference["samples"]


@pytest.mark.parametrize("command", ["log", "identify"])
@pytest.mark.parametrize("cut", [0.3, 0.6, 0.97])
def test_truncated_ulog_keeps_stdout_one_json_document(command, cut, flight_topics, tmp_path,
                                                       capsys):
    """pyulog prints "File corruption detected ..." on a cut or damaged file: not on stdout."""
    path = _write_log(tmp_path / "f.ulg", flight_topics)
    data = bytearray(path.read_bytes())
    at = int(len(data) * cut)
    data[at:at + 64] = bytes(range(64))                 # a damaged block, then the cut
    path.write_bytes(bytes(data[:int(len(data) * (cut + 0.02))]))
    _run_json(capsys, [command, str(path), "--json", "--out", str(tmp_path / "o")],
              (0, 2) if command == "log" else (0, 1, 2))


class _MisroutedTopic(_StampedTopic):
    """A topic every tenth of whose data messages carries an unknown message id."""

    def __init__(self, topic):
        super().__init__(topic, topic.timestamp)

    def data_messages(self, msg_id):
        rows = self._topic.data_messages(msg_id).copy()
        rows[::10, 3:5] = np.frombuffer(struct.pack("<H", 999), np.uint8)
        return rows


def _newer_version(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[7] = 2                                    # ULog file version 2: pyulog warns
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("command", [                 # identify reads the log as `log` does
    "log", pytest.param("identify", marks=pytest.mark.slow)])
@pytest.mark.parametrize("case", ["unknown message ids", "newer file version"])
def test_pyulog_messages_stay_off_stdout(case, command, flight_topics, tmp_path, capsys):
    """pyulog prints its warnings ("no subscription found for message id ...", "unknown file
    version") with print(): ``--json`` must still print one JSON document."""
    topics = dict(flight_topics)
    if case == "unknown message ids":
        topics["vehicle_attitude"] = _MisroutedTopic(topics["vehicle_attitude"])
    path = _write_log(tmp_path / "f.ulg", topics)
    if case == "newer file version":
        _newer_version(path)
    codes = (0,) if command == "log" else (0, 1, 2)
    code, data, _ = _run_json(capsys, [command, str(path), "--json", "--out",
                                       str(tmp_path / "o")], codes)
    if command == "log":
        assert any("message id 999" in m or "file version" in m
                   for m in data["reader_messages"]), data["reader_messages"]


# --------------------------------------------------------------------------- nested TOML

DEEP = {"array": "a = " + "[" * 5000 + "]" * 5000 + "\n",
        "inline table": "a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n",
        "dotted keys": "a" + ".b" * 3000 + " = 1\n"}
TOML_COMMANDS = {
    "platform": lambda p, out: ["platform", p],
    "scenario": lambda p, out: ["simulate", p, "--out", out],
    "envelope": lambda p, out: ["check", "--envelope", p, "--samples", "10"],
    "internal model": lambda p, out: ["check", "--internal", p, "--samples", "10"],
    "gains": lambda p, out: ["export", "--gains", p, "--out", out],
}


@pytest.mark.parametrize("shape", sorted(DEEP))
@pytest.mark.parametrize("kind", sorted(TOML_COMMANDS))
def test_deeply_nested_toml_is_one_line(kind, shape, tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text(DEEP[shape])
    argv = TOML_COMMANDS[kind](str(path), str(tmp_path / "out"))
    err = refused(capsys, argv)
    if shape != "dotted keys":                  # dotted keys: the unknown key 'a' comes first
        assert "nested deeper than 32 levels" in err


def test_deeply_nested_set_value_is_one_line(capsys):
    refused(capsys, ["simulate", "scenario1", "--set", "duration=" + "[" * 5000 + "]" * 5000],
            "nested deeper")


# --------------------------------------------------------------------------- arguments

def test_denormal_range_span_is_refused_up_front(tmp_path, capsys):
    start = time.perf_counter()
    refused(capsys, ["map", "--x", "phi", "--y", "theta", "--range-x", "0:1e-320", "--res", "5",
                     "--out", str(tmp_path / "m")], "--range-x")
    assert time.perf_counter() - start < 10.0
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize("option", [["--fps", "1e308"], ["--fps", "1001"],
                                    ["--speed", "1e-308"], ["--speed", "1e308"]])
def test_playback_rates_out_of_range(option, good_run, tmp_path, capsys):
    refused(capsys, ["play", str(good_run), *option, "--html", str(tmp_path / "p.html")],
            option[0])


def test_many_keyframes_play_every_sample(good_run, tmp_path, capsys):
    from ioext_pin.viz.runs import frame_indices

    t = np.r_[0.0, 1e-9, np.linspace(1.0, 1e9, 50)]
    keys = frame_indices(t, 1000.0)                 # 1e12 frame times: never built
    assert keys[0] == 0 and keys[-1] == len(t) - 1 and len(keys) == len(t) - 1
    assert np.array_equal(frame_indices(np.arange(10.0), 1000.0), np.arange(10))
    assert main(["play", str(good_run), "--fps", "1000", "--html",
                 str(tmp_path / "p.html")]) == 0


@pytest.mark.parametrize("argv", [
    ["map", "--x", "phi", "--y", "theta", "--res", "5", "--json", "--out", "{tmp}/m\udcff"],
    ["simulate", "scenario1", "--set", "duration=0.1", "--json", "--out", "{tmp}/o\udcff"],
    ["play", "{run}", "--html", "{tmp}/p\udcff.html"],
    ["simulate", "scenario1", "--set", "name=\udcff"],
])
def test_non_utf8_arguments_are_one_line(argv, good_run, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)).replace("{run}", str(good_run)) for a in argv]
    refused(capsys, argv, "is not valid UTF-8 (byte 0xff")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("mass, inertia, needle", [
    ("1e-300", DIAGONAL, "mass must be > 0 kg and within"),
    ("1e300", DIAGONAL, "mass must be > 0 kg and within"),
    ("inf", DIAGONAL, "mass must be"),
    ("2.25", "[[inf, 0, 0], [0, 1, 0], [0, 0, 1]]", "finite numbers"),
    ("2.25", "[[1e-300, 0, 0], [0, 1, 0], [0, 0, 1]]", "principal moments"),
])
def test_internal_model_of_no_vehicle_is_one_line(mass, inertia, needle, tmp_path, capsys):
    path = tmp_path / "internal_controller.toml"
    path.write_text(INTERNAL_MODEL.format(mass=mass, inertia=inertia))
    refused(capsys, ["check", "--internal", str(path), "--samples", "10"], needle)


@pytest.mark.parametrize("value, needle", [("1e-300", "internal.mass must be > 0 kg"),
                                           ("1e300", "internal.mass must be > 0 kg")])
def test_scenario_internal_mass_of_no_vehicle(value, needle, capsys):
    refused(capsys, ["simulate", "scenario1", "--set", f"internal.mass={value}"], needle)


# --------------------------------------------------------------------------- symbolic-link loops

LOOP_COMMANDS = {
    "platform": lambda loop, tmp: ["platform", loop],
    "export platform": lambda loop, tmp: ["export", loop, "--out", f"{tmp}/e"],
    "map platform": lambda loop, tmp: ["map", loop, "--x", "phi", "--y", "theta", "--res", "5",
                                       "--out", f"{tmp}/m"],
    "scenario": lambda loop, tmp: ["simulate", loop],
    "envelope": lambda loop, tmp: ["check", "--envelope", loop, "--samples", "10"],
    "internal model": lambda loop, tmp: ["check", "--internal", loop, "--samples", "10"],
    "log": lambda loop, tmp: ["log", loop, "--json"],
    "identify": lambda loop, tmp: ["identify", loop, "--json"],
    "play": lambda loop, tmp: ["play", loop, "--html", f"{tmp}/p.html"],
    "play html": lambda loop, tmp: ["play", str(REPO / "tests" / "data" / "absent.npz"),
                                    "--html", loop],
    "report": lambda loop, tmp: ["report", loop],
    "out": lambda loop, tmp: ["simulate", "scenario1", "--set", "duration=0.1", "--out", loop],
}


@pytest.mark.parametrize("kind", sorted(LOOP_COMMANDS))
def test_symlink_loop_is_one_line(kind, tmp_path, capsys):
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    refused(capsys, LOOP_COMMANDS[kind](str(loop), str(tmp_path)))


@pytest.mark.parametrize("kind", ["platform", "export platform", "scenario", "envelope", "log",
                                  "play", "internal model"])
def test_symlink_loop_is_named(kind, tmp_path, capsys):
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    refused(capsys, LOOP_COMMANDS[kind](str(loop), str(tmp_path)), "symbolic-link loop")
