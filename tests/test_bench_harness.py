"""The harness end to end on the small embedded world: fit, rank, result files, only-missing mode, report, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from frame_retrieval.bench.harness import BenchConfig, run_bench
from frame_retrieval.bench.metrics import summarize
from frame_retrieval.bench.report import render_report
from frame_retrieval.bench.results import load_results
from frame_retrieval.cli.main import app
from frame_retrieval.protocol import Protocol


@pytest.fixture(scope="module")
def bench_run(small_protocol: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench")
    cfg = BenchConfig(splits=("val", "test"), epochs=3, progress=False)
    run_bench(small_protocol, ["frame-vis", "frame-oracle-vis"], out, cfg)
    return out


def test_results_cover_every_pair(bench_run: Path, small_protocol: Path) -> None:
    protocol = Protocol.load(small_protocol)
    files = {(r.meta.method, r.meta.split): r for r in load_results(bench_run)}
    assert set(files) == {(m, s) for m in ("frame-vis", "frame-oracle-vis") for s in ("val", "test")}
    for (_, split), res in files.items():
        assert len(res.rows) == protocol.n_pairs(split)
        assert res.meta.synthetic is True
        assert res.meta.hashes["memory"] and res.meta.hashes["protocol"]
        for row in res.rows[:50]:
            assert row.target_ranks and all(1 <= r <= row.n_objects for r in row.target_ranks)
    # the oracle never misreads a query, so it is at least as good as the lexicon on val (same probes)
    vis = summarize(files[("frame-vis", "val")].rows)
    oracle = summarize(files[("frame-oracle-vis", "val")].rows)
    assert oracle["P@1"] >= vis["P@1"] - 5.0


def test_probes_are_shared_between_variants(bench_run: Path) -> None:
    dirs = sorted((bench_run / "probes").iterdir())
    assert len(dirs) == 1 and (dirs[0] / "report.json").exists()


def test_only_missing_mode_skips_up_to_date(bench_run: Path, small_protocol: Path) -> None:
    before = {p: p.stat().st_mtime_ns for p in bench_run.glob("*/*.json")}
    produced = run_bench(small_protocol, ["frame-vis"], bench_run, BenchConfig(splits=("val", "test"), epochs=3,
                                                                             progress=False))
    assert produced == []
    assert {p: p.stat().st_mtime_ns for p in bench_run.glob("*/*.json")} == before
    # another config (epochs) makes the stored result stale: it is recomputed
    produced = run_bench(small_protocol, ["frame-oracle-vis"], bench_run,
                         BenchConfig(splits=("test",), epochs=2, progress=False))
    assert [(r.meta.method, r.meta.split) for r in produced] == [("frame-oracle-vis", "test")]


def test_report_renders_from_results(bench_run: Path) -> None:
    rep = render_report(bench_run)
    assert set(rep["methods"]) >= {"frame-vis", "frame-oracle-vis"}
    fig = rep["methods"]["frame-vis"]
    assert 0.0 <= fig["P@1"] <= fig["Hit@5"] <= 100.0
    text = (bench_run / "report.md").read_text()
    assert "synthetic world" in text.lower()
    assert (bench_run / "per_scene_p1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_bench_report_and_unknown_method(bench_run: Path, small_protocol: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["bench", "report", "--results", str(bench_run), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert "frame-vis" in doc["methods"] and "per_class" in doc
    res = runner.invoke(app, ["bench", "--protocol", str(small_protocol), "--methods", "frame-vsi"])
    assert res.exit_code != 0
    assert "Did you mean 'frame-vis'" in res.output
    assert "Available:" in res.output


def test_cli_bench_json_shape(small_protocol: Path, tmp_path: Path) -> None:
    """`frame bench --json` prints the main table as one JSON object with the shape the issue fixes."""
    res = CliRunner().invoke(
        app,
        ["bench", "--protocol", str(small_protocol), "--methods", "frame-oracle-vis,zs-caption", "--epochs", "2",
         "--out", str(tmp_path / "r"), "--json"],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(doc["methods"]) == {"frame-oracle-vis", "zs-caption"}
    for fig in doc["methods"].values():
        assert {"P@1", "Hit@5", "MRR", "mAP", "latency_ms"} <= set(fig)
        assert 0.0 <= fig["P@1"] <= fig["Hit@5"] <= 100.0 and fig["latency_ms"] > 0
    assert set(doc["per_class"]["zs-caption"]) <= {"C1", "C2", "C3", "C4", "C5", "C6"}
    assert doc["synthetic"] is True


def test_cli_bench_on_a_database_world_equals_its_folder_export(small_world: Path, small_world_folder: Path,
                                                                tmp_path: Path) -> None:
    """`frame bench --world W` on the world as built (its memory in W/memory.db) gives the same figures as on the
    same memory exported to the folder format (the store under the benchmark does not change its results)."""
    import shutil

    folder_world = tmp_path / "folder-world"
    shutil.copytree(small_world_folder, folder_world)
    for name in ("world.json", "assets.json", "text_tower.safetensors"):
        shutil.copy(small_world / name, folder_world / name)
    docs = []
    for world in (small_world, folder_world):
        res = CliRunner().invoke(
            app,
            ["bench", "--world", str(world), "--methods", "frame-oracle-vis,zs-caption", "--splits", "test",
             "--out", str(tmp_path / f"r-{world.name}"), "--json"],
        )
        assert res.exit_code == 0, res.output
        docs.append(json.loads(res.stdout.strip().splitlines()[-1]))
    a, b = docs
    figures = ("P@1", "Hit@5", "MRR", "mAP", "n_pairs")  # the accuracy figures (timings differ run to run)
    for m in ("frame-oracle-vis", "zs-caption"):
        assert {k: a["methods"][m][k] for k in figures} == {k: b["methods"][m][k] for k in figures}
