"""`frame bench`'s world and protocol (bench.inputs.resolve_protocol): reuse of the default world and protocol in
$FRAME_HOME, staleness, and the seed of a --world protocol."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from frame_retrieval.bench.inputs import resolve_protocol


@pytest.fixture()
def home(tmp_path: Path, small_world: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("FRAME_HOME", str(tmp_path / "home"))
    world = tmp_path / "home" / "worlds" / "small-seed0"
    shutil.copytree(small_world, world)
    return tmp_path / "home"


def test_reuses_world_and_protocol(home: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Any] = []
    monkeypatch.setattr("frame_retrieval.world.build.build_world", lambda *a, **k: calls.append(a))
    proto = resolve_protocol(quick=True, seed=0)
    assert calls == []  # the stored world is current: not rebuilt
    assert proto == home / "protocols" / "small-seed0" and (proto / "protocol.json").exists()
    before = (proto / "protocol.json").stat().st_mtime_ns
    assert resolve_protocol(quick=True, seed=0) == proto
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
    resolve_protocol(quick=True, seed=0)
    assert calls == [("small", 0, world)]


def test_rebuilds_a_protocol_built_on_an_older_memory(home: Path) -> None:
    proto = resolve_protocol(quick=True, seed=0)
    doc = json.loads((proto / "protocol.json").read_text())
    doc["memory"]["content_hash"] = "0" * 64
    (proto / "protocol.json").write_text(json.dumps(doc))
    resolve_protocol(quick=True, seed=0)
    assert json.loads((proto / "protocol.json").read_text())["memory"]["content_hash"] != "0" * 64


def test_world_protocol_of_another_seed_is_rebuilt(tmp_path: Path, small_world: Path) -> None:
    """`--world W --seed 1` after a seed-0 run: the stored protocol was built with seed 0, so it is rebuilt."""
    world = tmp_path / "w"
    shutil.copytree(small_world, world)
    proto = resolve_protocol(world=world, seed=0)
    assert proto == world / "protocol" and json.loads((proto / "protocol.json").read_text())["seed"] == 0
    before = (proto / "protocol.json").stat().st_mtime_ns
    assert resolve_protocol(world=world, seed=0) == proto
    assert (proto / "protocol.json").stat().st_mtime_ns == before  # current: reused
    resolve_protocol(world=world, seed=1)
    assert json.loads((proto / "protocol.json").read_text())["seed"] == 1


def test_resolve_protocol_rejects_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="either --world or --protocol"):
        resolve_protocol(world=tmp_path, protocol=tmp_path)
    with pytest.raises(ValueError, match="not a world or memory folder"):
        resolve_protocol(world=tmp_path)
    assert resolve_protocol(protocol=tmp_path / "p") == tmp_path / "p"  # used as it is


def test_bench_config_resolves_the_fit_settings_once() -> None:
    """`BenchConfig(quick=True)` means QUICK_EPOCHS in the library too; --epochs wins; bad values fail on
    construction (frozen, validated), not minutes later in a fit."""
    from dataclasses import FrozenInstanceError

    from frame_retrieval.bench.harness import BenchConfig
    from frame_retrieval.methods.settings import QUICK_EPOCHS, FitSettings

    assert BenchConfig(quick=True).fit_settings() == FitSettings(epochs=QUICK_EPOCHS, quick=True, progress=True)
    assert BenchConfig(quick=True, epochs=3).fit_settings().epochs == 3
    assert BenchConfig().fit_settings().epochs is None  # each method's paper default
    assert BenchConfig(quick=True, progress=False).fit_settings().record() == {
        "quick": True, "progress": False, "epochs": QUICK_EPOCHS}
    for bad in ({"epochs": 0}, {"splits": ("train",)}, {"splits": ()}, {"seed": -1}, {"max_scenes": 0}):
        with pytest.raises(ValueError):
            BenchConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(FrozenInstanceError):
        BenchConfig().epochs = 5  # type: ignore[misc]
    with pytest.raises(ValueError, match="Unknown FitSettings key"):
        FitSettings.from_mapping({"epoch": 2})
