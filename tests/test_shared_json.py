"""dreamplan.io.read_json(shared=True): one read while a file stays the same, a new read
as soon as it changes, and no keeping of a file changed just now (its times may not show
a second change)."""

import os

import pytest

import dreamplan.io as dio
from dreamplan.errors import DreamplanError


@pytest.fixture(autouse=True)
def fresh(monkeypatch):
    monkeypatch.setattr(dio, "_SHARED_JSON", {})


def test_an_unchanged_file_is_read_once_and_its_value_given_again(tmp_path, monkeypatch):
    monkeypatch.setattr(dio, "SHARED_SETTLED_NS", -(10**12))  # as if written long ago
    path = tmp_path / "m.json"
    path.write_text('{"a": [1, 2]}')
    first = dio.read_json(path, DreamplanError, shared=True)
    assert dio.read_json(path, DreamplanError, shared=True) is first
    assert dio.read_json(path, DreamplanError) is not first  # without shared: read and parsed each time


def test_a_file_just_written_is_not_kept_and_one_rewritten_to_the_same_size_is_read_again(tmp_path):
    path = tmp_path / "m.json"
    path.write_text('{"a": 1}')
    before = os.stat(path)
    assert dio.read_json(path, DreamplanError, shared=True) == {"a": 1}
    assert not dio._SHARED_JSON  # changed within SHARED_SETTLED_NS: a second change might not show
    path.write_text('{"a": 2}')
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns))  # even with its old modification time
    assert dio.read_json(path, DreamplanError, shared=True) == {"a": 2}


def test_a_file_replaced_by_another_is_read_again_and_a_removed_one_is_an_error(tmp_path):
    path = tmp_path / "m.json"
    path.write_text('{"a": 1}')
    assert dio.read_json(path, DreamplanError, shared=True) == {"a": 1}
    other = tmp_path / "n.json"
    other.write_text('{"b": 1}')
    other.replace(path)
    assert dio.read_json(path, DreamplanError, shared=True) == {"b": 1}
    path.unlink()
    with pytest.raises(DreamplanError, match="does not exist"):
        dio.read_json(path, DreamplanError, shared=True)
