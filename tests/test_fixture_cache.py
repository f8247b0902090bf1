"""Fixture values kept between runs (tests/fixture_cache.py): read back only under the same key, computed
again when a name, a source file, Python or a distribution changes, when turned off, or when unreadable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests import fixture_cache


class _Cache:
    def __init__(self, root: Path):
        self.root = root

    def mkdir(self, name: str) -> Path:
        (self.root / name).mkdir(parents=True, exist_ok=True)
        return self.root / name


class _Config:
    def __init__(self, root: Path):
        self.cache = _Cache(root)


@pytest.fixture
def counted():
    calls = []

    def compute(tag="a"):
        calls.append(tag)
        return {"tag": tag, "x": np.arange(5.0) / 3.0}

    return calls, compute


def test_a_value_is_computed_once_and_read_back_the_same(tmp_path, counted, monkeypatch):
    monkeypatch.delenv("OPTCAL_TEST_CACHE", raising=False)
    calls, compute = counted
    config = _Config(tmp_path)
    first = fixture_cache.cached(config, "one", compute)
    again = fixture_cache.cached(config, "one", compute)
    assert calls == ["a"] and again is not first
    assert again["tag"] == "a" and again["x"].tobytes() == first["x"].tobytes()  # bit for bit
    fixture_cache.cached(config, "two", lambda: compute("b"))  # another name: computed
    assert calls == ["a", "b"]
    monkeypatch.setattr(fixture_cache, "source_key", lambda: "another tree")  # a source changed: computed
    fixture_cache.cached(config, "one", compute)
    assert calls == ["a", "b", "a"]


def test_off_no_cache_or_an_unreadable_value_is_computed(tmp_path, counted, monkeypatch):
    calls, compute = counted
    config = _Config(tmp_path)
    monkeypatch.setenv("OPTCAL_TEST_CACHE", "off")
    fixture_cache.cached(config, "one", compute)
    fixture_cache.cached(config, "one", compute)
    assert calls == ["a", "a"] and not list(tmp_path.rglob("*.pickle"))
    fixture_cache.cached(object(), "one", compute)  # -p no:cacheprovider: no config.cache
    monkeypatch.delenv("OPTCAL_TEST_CACHE")
    fixture_cache.cached(config, "one", compute)
    (kept,) = tmp_path.rglob("*.pickle")
    kept.write_bytes(kept.read_bytes()[:20])  # cut short: computed again and written whole
    assert fixture_cache.cached(config, "one", compute)["tag"] == "a"
    assert calls == ["a"] * 5 and fixture_cache.cached(config, "one", compute)["tag"] == "a" and len(calls) == 5


def test_the_newest_values_are_kept(tmp_path, monkeypatch):
    monkeypatch.delenv("OPTCAL_TEST_CACHE", raising=False)
    monkeypatch.setattr(fixture_cache, "KEEP", 3)
    config = _Config(tmp_path)
    for k in range(5):
        fixture_cache.cached(config, f"v{k}", lambda k=k: k)
    assert len(list(tmp_path.rglob("*.pickle"))) == 3
    assert fixture_cache.cached(config, "v4", lambda: -1) == 4  # the newest is still there


def test_the_key_changes_with_every_source_file_but_not_with_bytecode(tmp_path):
    for folder in fixture_cache.FOLDERS:
        (tmp_path / folder / "__pycache__").mkdir(parents=True)
        (tmp_path / folder / "m.py").write_text("x = 1\n")
    digest = fixture_cache.tree_digest(tmp_path)
    (tmp_path / "optcal" / "__pycache__" / "m.pyc").write_bytes(b"\0")
    assert fixture_cache.tree_digest(tmp_path) == digest
    seen = {digest}
    for folder in fixture_cache.FOLDERS:  # an edit in any folder (the examples, the tests) is a new key
        (tmp_path / folder / "m.py").write_text("x = 2\n")
        seen.add(fixture_cache.tree_digest(tmp_path))
    (tmp_path / "examples" / "new.csv").write_text("")  # so is a new file
    seen.add(fixture_cache.tree_digest(tmp_path))
    assert len(seen) == len(fixture_cache.FOLDERS) + 2
    assert fixture_cache.source_key() == fixture_cache.tree_digest(fixture_cache.ROOT)


def test_a_folder_is_built_once_and_written_back_file_for_file(tmp_path, monkeypatch):
    monkeypatch.delenv("OPTCAL_TEST_CACHE", raising=False)
    config, builds = _Config(tmp_path / "cache"), []

    def build(folder):
        builds.append(folder)
        (folder / "plan").mkdir()
        (folder / "plan" / "plan.csv").write_bytes(b"pose,q1\n1,0.5\n")
        (folder / ".manifest").write_text("plan.csv\n")

    first = fixture_cache.cached_folder(config, "f", build, tmp_path / "a")
    again = fixture_cache.cached_folder(config, "f", build, tmp_path / "b")
    assert builds == [tmp_path / "a"] and again == tmp_path / "b"
    files = {str(p.relative_to(again)): p.read_bytes() for p in again.rglob("*") if p.is_file()}
    assert files == {str(p.relative_to(first)): p.read_bytes() for p in first.rglob("*") if p.is_file()}
    assert files == {"plan/plan.csv": b"pose,q1\n1,0.5\n", ".manifest": b"plan.csv\n"}
