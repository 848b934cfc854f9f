"""Results that cannot be lost or wrong (ioext_pin.outputs): strict JSON, atomic files, the
output-folder policy and file names built from file contents."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from ioext_pin import outputs
from ioext_pin.errors import ConfigError
from ioext_pin.outputs import (
    OUTPUT_MARKER,
    Missing,
    atomic_target,
    prepare_output_dir,
    safe_name,
    strict_json_dumps,
    strict_json_loads,
    write_atomic,
    write_json,
)

# --- strict JSON ---------------------------------------------------------------------------


def test_non_finite_numbers_become_null_with_a_reason():
    text = strict_json_dumps({"a": float("nan"), "b": np.float32("inf"), "c": -np.inf, "d": 1.5})
    assert strict_json_loads(text) == {
        "a": None, "a_reason": "not a number (NaN)", "b": None, "b_reason": "+infinity",
        "c": None, "c_reason": "-infinity", "d": 1.5}


def test_reasons_given_by_the_caller_win():
    data = {"sigma": np.nan, "cond": Missing("Gamma is singular"), "nested": [{"sigma": np.inf}]}
    parsed = strict_json_loads(strict_json_dumps(data, reasons={"sigma": "not sampled"}))
    assert parsed["sigma"] is None and parsed["sigma_reason"] == "not sampled"
    assert parsed["cond"] is None and parsed["cond_reason"] == "Gamma is singular"
    assert parsed["nested"] == [{"sigma": None, "sigma_reason": "not sampled"}]


def test_an_existing_reason_field_is_kept():
    parsed = strict_json_loads(strict_json_dumps({"x": np.nan, "x_reason": "diverged at 4.1 s"}))
    assert parsed == {"x": None, "x_reason": "diverged at 4.1 s"}


def test_numpy_scalars_and_arrays_become_plain_json():
    data = {"i": np.int64(3), "b": np.bool_(True), "v": np.array([1.0, np.nan, 2.0]),
            "m": np.eye(2, dtype=np.float32), "t": (1, 2), "p": Path("/x/y"), 4: "int key"}
    parsed = strict_json_loads(strict_json_dumps(data, indent=1))
    assert parsed["i"] == 3 and parsed["b"] is True and parsed["t"] == [1, 2]
    assert parsed["v"] == [1.0, None, 2.0]
    assert parsed["v_reason"] == "1 of 3 values are null: not a number (NaN)"
    assert parsed["m"] == [[1.0, 0.0], [0.0, 1.0]] and "m_reason" not in parsed
    assert parsed["p"] == "/x/y" and parsed["4"] == "int key"
    assert json.loads(strict_json_dumps(np.float64(2.5))) == 2.5


def test_values_without_a_json_form_are_a_type_error():
    with pytest.raises(TypeError, match="set"):
        strict_json_dumps({"s": {1, 2}})
    with pytest.raises(TypeError, match="dtype"):
        strict_json_dumps(np.array(["a"]))


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_the_strict_reader_refuses_non_standard_constants(literal):
    with pytest.raises(ValueError, match=literal):
        strict_json_loads(f'{{"x": {literal}}}')
    assert json.loads(f'{{"x": {literal}}}')   # what the lax standard reader would accept


def test_the_output_of_json_dumps_for_nan_is_what_the_strict_reader_refuses():
    """The defect this module removes: json.dumps writes NaN literals by default."""
    with pytest.raises(ValueError):
        strict_json_loads(json.dumps({"x": float("nan")}))
    assert strict_json_loads(strict_json_dumps({"x": float("nan")}))["x"] is None


# --- atomic files --------------------------------------------------------------------------


def test_write_atomic_replaces_the_whole_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text("old")
    write_atomic(target, "new ✓")
    assert target.read_text(encoding="utf-8") == "new ✓"
    write_atomic(target, b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_failed_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "run.npz"
    target.write_bytes(b"previous")
    with pytest.raises(RuntimeError):
        with atomic_target(target) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".npz"
            tmp.write_bytes(b"half")
            raise RuntimeError("the writer failed half-way")
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_atomic_target_keeps_the_suffix_that_numpy_needs(tmp_path):
    target = tmp_path / "run.npz"
    with atomic_target(target) as tmp:
        np.savez(tmp, x=np.arange(3))
    assert np.load(target)["x"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_write_json_is_strict(tmp_path):
    path = write_json(tmp_path / "r.json", {"x": np.nan})
    assert strict_json_loads(path.read_text()) == {"x": None, "x_reason": "not a number (NaN)"}


# --- the output-folder policy --------------------------------------------------------------


def test_a_new_folder_is_created_with_its_parents_and_marked(tmp_path):
    out = prepare_output_dir(tmp_path / "a" / "b")
    assert out.is_dir() and (out / OUTPUT_MARKER).is_file()
    (out / "result.json").write_text("{}")
    with pytest.raises(ConfigError, match=r"b: folder is not empty .*--force"):
        prepare_output_dir(out)


def test_force_replaces_the_results_of_an_ioext_folder(tmp_path):
    out = prepare_output_dir(tmp_path / "R")
    (out / "seed1.npz").write_bytes(b"old")
    (out / "sub").mkdir()
    (out / "sub" / "x.png").write_bytes(b"old")
    prepare_output_dir(out, force=True)
    assert sorted(p.name for p in out.iterdir()) == [OUTPUT_MARKER]


def test_force_never_empties_a_folder_ioext_did_not_write(tmp_path):
    (tmp_path / "thesis.tex").write_text("precious")
    with pytest.raises(ConfigError, match="not written by ioext .*even with --force"):
        prepare_output_dir(tmp_path, force=True)
    assert (tmp_path / "thesis.tex").read_text() == "precious"


def test_an_empty_folder_or_one_with_only_the_marker_is_reused(tmp_path):
    prepare_output_dir(tmp_path)
    assert prepare_output_dir(tmp_path) == tmp_path


def test_check_only_creates_nothing(tmp_path):
    prepare_output_dir(tmp_path / "later", create=False)
    assert not (tmp_path / "later").exists()


def test_an_output_path_that_is_a_file_or_under_a_file_is_refused(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ConfigError, match="file.txt: exists and is not a folder"):
        prepare_output_dir(f)
    with pytest.raises(ConfigError, match=r"file.txt/a/b: .*file.txt is a file, not a folder"):
        prepare_output_dir(f / "a" / "b", what="--out")
    assert f.read_text() == "x"


def test_an_unwritable_location_is_refused_before_any_work(tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    if os.geteuid() == 0:      # root ignores modes: report what a read-only mount reports
        real = os.access
        monkeypatch.setattr(outputs.os, "access",
                            lambda p, m, **k: False if Path(p) == locked else real(p, m, **k))
    try:
        with pytest.raises(ConfigError, match="locked is not writable"):
            prepare_output_dir(locked / "new", create=False)
    finally:
        locked.chmod(0o755)


# --- names from file contents --------------------------------------------------------------


@pytest.mark.parametrize("text, expected", [
    ("scenario1", "scenario1"),
    ("../../escaped", "escaped"),
    ("/etc/passwd", "etc_passwd"),
    ("..", "unnamed"),
    ("", "unnamed"),
    (".hidden", "hidden"),
    ("wall push (μ=0.3)", "wall_push_0.3"),
    ("a\\b\0c", "a_b_c"),
])
def test_safe_name(text, expected):
    assert safe_name(text) == expected


@pytest.mark.parametrize("text", ["../../escaped", "/abs/name", "..", "a/../../b", "~root",
                                  "C:\\Windows", "x" * 500, "\n", "-rf"])
def test_a_safe_name_always_stays_inside_the_folder(tmp_path, text):
    name = safe_name(text)
    path = (tmp_path / name).resolve()
    assert path.parent == tmp_path.resolve() and 0 < len(name) <= 80


def test_fresh_output_folders_are_named_marked_and_never_shared(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(outputs.RUNS_DIR_ENV, str(tmp_path / "base"))
    first = outputs.output_dir(None, "map", "quad_io")
    (first / "result.txt").write_text("x")
    second = outputs.output_dir(None, "map", "quad_io")           # the same second
    assert first != second and first.parent == second.parent == tmp_path / "base"
    assert first.name.startswith("map-quad_io-") and (first / OUTPUT_MARKER).is_file()
    assert list(second.iterdir()) == [second / OUTPUT_MARKER]
    err = capsys.readouterr().err
    assert f"ioext map: writing into {first} (no --out given)" in err
    assert outputs.fresh_output_dir("simulate", "../../x y").parent == tmp_path / "base"
    given = outputs.output_dir(tmp_path / "given", "map", "quad_io")
    assert given == tmp_path / "given" and capsys.readouterr().err == ""
    monkeypatch.setenv(outputs.RUNS_DIR_ENV, "")                  # unset: ./ioext-runs
    monkeypatch.chdir(tmp_path)
    assert outputs.fresh_output_dir("verify", "hexa_io").parent == Path(outputs.DEFAULT_RUNS_DIR)
    (tmp_path / "file").write_text("x")
    monkeypatch.setenv(outputs.RUNS_DIR_ENV, str(tmp_path / "file"))
    with pytest.raises(ConfigError, match="no --out given"):
        outputs.fresh_output_dir("map", "quad_io")


@pytest.mark.parametrize("argv", [
    ["map", "hexa_io", "--res", "20"],                              # --x/--y missing
    ["map", "--x", "phi", "--y", "nope", "--res", "20"],            # unknown state name
])
def test_bad_input_without_out_leaves_no_fresh_folder(argv, tmp_path, monkeypatch, capsys):
    """Without --out a command makes a fresh folder; when it then fails on bad input (exit 2),
    the folder, which holds nothing, is removed again."""
    from ioext_pin.cli import main
    from ioext_pin.outputs import RUNS_DIR_ENV

    monkeypatch.setenv(RUNS_DIR_ENV, str(tmp_path / "runs"))
    assert main(argv) == 2
    assert "ioext: error:" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_a_successful_command_keeps_its_fresh_folder(tmp_path, monkeypatch, capsys):
    from ioext_pin.cli import main
    from ioext_pin.outputs import RUNS_DIR_ENV

    monkeypatch.setenv(RUNS_DIR_ENV, str(tmp_path / "runs"))
    assert main(["map", "--x", "phi", "--y", "theta", "--res", "20", "--no-worst-case"]) == 0
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("map-quad_io-") and (folder / "gamma_phi_theta.png").is_file()
