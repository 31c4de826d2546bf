"""The one YAML reader of the configuration and the scenes: one line naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from robot.yaml_file import read_yaml


class Refused(ValueError):
    pass


def _write(tmp_path: Path, text: str | bytes) -> Path:
    p = tmp_path / "f.yaml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def test_a_mapping_reads_as_its_document_and_merge_keys_still_work(tmp_path):
    p = _write(tmp_path, "a: 1\nb: [2, 3]\nbase: &b {x: 1, y: 2}\nc:\n  <<: *b\n  y: 5\n")
    assert read_yaml(p, Refused) == {
        "a": 1,
        "b": [2, 3],
        "base": {"x": 1, "y": 2},
        "c": {"x": 1, "y": 5},
    }
    assert read_yaml(_write(tmp_path, ""), Refused) is None  # the caller decides about empty


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (b"a: 1\n\x00\x01", "f.yaml: a binary file, not YAML text"),
        ("name: caf\xe9\n".encode("latin-1"), "f.yaml: not UTF-8 text (byte 9)"),
        ("a: [1, 2\nb: 3\n", "f.yaml: not valid YAML at line 2: while parsing a flow sequence"),
        (
            "arm:\n  port: 1\n  host: x\n  port: 2\n",
            "f.yaml: not valid YAML at line 4: duplicate key 'port'",
        ),
        ("a: 1\na: 1\n", "f.yaml: not valid YAML at line 2: duplicate key 'a'"),
        ("[" * 1000 + "]" * 1000, "f.yaml: YAML nested too deeply"),
        ("a: !!python/object:os.system {}\n", "f.yaml: not valid YAML at line 1"),
    ],
    ids=["binary", "latin-1", "syntax", "duplicate-nested", "duplicate-same-value", "deep", "tag"],
)
def test_a_file_that_is_no_yaml_document_is_one_line_of_the_callers_error(tmp_path, text, message):
    with pytest.raises(Refused) as err:
        read_yaml(_write(tmp_path, text), Refused)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(err.value).startswith(str(tmp_path / "f.yaml"))


def test_the_caller_names_what_a_binary_file_should_have_been(tmp_path):
    with pytest.raises(Refused, match=r"f.yaml: a binary file, not a YAML scene$"):
        read_yaml(_write(tmp_path, b"\x00"), Refused, "a YAML scene")


def test_an_unreadable_path_says_why(tmp_path):
    with pytest.raises(Refused, match=r": cannot read: Is a directory$"):
        read_yaml(tmp_path, Refused)
