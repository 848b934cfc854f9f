"""Reading the user's text files (ioext_pin.inputs): each failure is one ConfigError line."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ioext_pin import inputs
from ioext_pin.errors import ConfigError
from ioext_pin.inputs import read_text_file, read_toml_file


def test_a_text_file_is_read():
    assert read_text_file(Path(__file__), "test") == Path(__file__).read_text(encoding="utf-8")


@pytest.mark.parametrize("content, needle", [
    (b"name = 'x'\n\xff\xfe garbage", r"not UTF-8 text \(invalid byte 0xff at offset 11\)"),
    (b"\x89PNG\r\n\x1a\n\x00\x00", r"binary data \(NUL byte at offset 8\)"),
])
def test_binary_garbage_is_one_line(tmp_path, content, needle):
    path = tmp_path / "scenario.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=f"scenario file {path}: {needle}") as info:
        read_text_file(path, "scenario file")
    assert "\n" not in str(info.value)


def test_missing_folder_and_under_a_file(tmp_path):
    with pytest.raises(ConfigError, match="missing.toml: no such file"):
        read_text_file(tmp_path / "missing.toml", "platform file")
    with pytest.raises(ConfigError, match="is a folder, not a file"):
        read_text_file(tmp_path, "platform file")
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="a parent of it is a file"):
        read_text_file(tmp_path / "f" / "x.toml", "envelope")


def test_an_unreadable_file(tmp_path, monkeypatch):
    path = tmp_path / "secret.toml"
    path.write_text("a = 1")
    path.chmod(0)
    if os.geteuid() == 0:      # root reads anything: raise what open() raises for other users
        real_open = open

        def denying_open(file, *args, **kwargs):
            if Path(file) == path:
                raise PermissionError(13, "Permission denied", str(file))
            return real_open(file, *args, **kwargs)
        monkeypatch.setattr(inputs, "open", denying_open, raising=False)
    with pytest.raises(ConfigError, match="secret.toml: permission denied"):
        read_text_file(path, "envelope")


def test_a_huge_input_is_refused_without_reading_it_whole():
    with pytest.raises(ConfigError, match="/dev/zero: larger than 1 MiB"):
        read_text_file("/dev/zero", "envelope", max_bytes=2**20)


def test_toml_errors_name_the_file_and_the_line(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("a = 1\nb = = 2\n")
    with pytest.raises(ConfigError, match=r"p.toml: invalid TOML: .*line 2"):
        read_toml_file(path, "platform file")
    path.write_text("a = 1\n[t]\nb = 'x'\n")
    assert read_toml_file(path, "platform file") == {"a": 1, "t": {"b": "x"}}
