"""`frame bench` with no data argument: reuse of the default world and protocol in $FRAME_HOME, and staleness."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from frame_retrieval.cli import bench_cmd


@pytest.fixture()
def home(tmp_path: Path, small_world: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("FRAME_HOME", str(tmp_path / "home"))
    world = tmp_path / "home" / "worlds" / "small-seed0"
    shutil.copytree(small_world, world)
    return tmp_path / "home"


def test_reuses_world_and_protocol(home: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Any] = []
    monkeypatch.setattr("frame_retrieval.world.build.build_world", lambda *a, **k: calls.append(a))
    proto = bench_cmd.ensure_default_protocol("small", 0, progress=False)
    assert calls == []  # the stored world is current: not rebuilt
    assert proto == home / "protocols" / "small-seed0" and (proto / "protocol.json").exists()
    before = (proto / "protocol.json").stat().st_mtime_ns
    assert bench_cmd.ensure_default_protocol("small", 0, progress=False) == proto
    assert (proto / "protocol.json").stat().st_mtime_ns == before  # the stored protocol is current too


def test_rebuilds_a_world_of_another_generator_version(home: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    world = home / "worlds" / "small-seed0"
    meta = json.loads((world / "world.json").read_text())
    meta["version"] = "0.0.0-old"
    (world / "world.json").write_text(json.dumps(meta))
    calls: list[Any] = []

    def fake_build(size: str, seed: int, out: Path, **kw: Any) -> Path:
        calls.append((size, seed, Path(out)))
        meta["version"] = __import__("frame_retrieval.world", fromlist=["x"]).GENERATOR_VERSION
        (Path(out) / "world.json").write_text(json.dumps(meta))
        return Path(out)

    monkeypatch.setattr("frame_retrieval.world.build.build_world", fake_build)
    bench_cmd.ensure_default_protocol("small", 0, progress=False)
    assert calls == [("small", 0, world)]


def test_rebuilds_a_protocol_built_on_an_older_memory(home: Path) -> None:
    proto = bench_cmd.ensure_default_protocol("small", 0, progress=False)
    doc = json.loads((proto / "protocol.json").read_text())
    doc["memory"]["content_hash"] = "0" * 64
    (proto / "protocol.json").write_text(json.dumps(doc))
    bench_cmd.ensure_default_protocol("small", 0, progress=False)
    assert json.loads((proto / "protocol.json").read_text())["memory"]["content_hash"] != "0" * 64
