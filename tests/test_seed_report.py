"""Mean ± std over runs and the near-miss analysis (issues 8 and 13), on two small-world runs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from frame_retrieval.bench.harness import BenchConfig, run_bench
from frame_retrieval.bench.metrics import summarize
from frame_retrieval.bench.results import load_results
from frame_retrieval.bench.seeds import near_miss_table, spread_table
from frame_retrieval.protocol import Protocol

METHODS = ["frame-vis", "frame-calgeo-vis"]


@pytest.fixture(scope="module")
def two_runs(small_protocol: Path, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = []
    for seed in (0, 1):
        d = tmp_path_factory.mktemp(f"seed{seed}")
        run_bench(small_protocol, METHODS, d, BenchConfig(splits=("test",), epochs=2, seed=seed, progress=False,
                                                           max_scenes=2))
        out.append(d)
    return out


def test_spread_is_mean_and_sample_std_over_runs(two_runs: list[Path]) -> None:
    table = spread_table(two_runs)
    assert set(table["methods"]) == set(METHODS)
    assert table["seeds"] == [0, 1] and table["synthetic"] is True
    p1 = [summarize(next(f for f in load_results(d) if f.meta.method == "frame-vis").rows)["P@1"] for d in two_runs]
    fig = table["methods"]["frame-vis"]
    assert fig["P@1"] == pytest.approx(np.mean(p1))
    assert fig["std"]["P@1"] == pytest.approx(np.std(p1, ddof=1))
    assert fig["n_folds"] == 2  # two units


def test_near_misses_are_counted_from_the_protocol(two_runs: list[Path], small_protocol: Path) -> None:
    runs = [(d, small_protocol) for d in two_runs]
    near = near_miss_table(runs, ["frame-vis"])
    proto = Protocol.load(small_protocol)
    pairs = {(p.scene_id, p.composition): p for p in proto.pairs("test")}
    wrong = near_n = 0
    for d in two_runs:
        rows = next(f for f in load_results(d) if f.meta.method == "frame-vis").rows
        for r in rows:
            if r.cls == "C5" and r.target_ranks[0] != 1:
                wrong += 1
                near_n += r.top_ids[0] in pairs[(r.scene_id, r.composition)].near_misses
    c5 = near["frame-vis"]["per_class"].get("C5")
    if wrong:
        assert c5 is not None and c5["wrong"] == wrong and c5["near_miss"] == near_n
        assert c5["pooled"] == pytest.approx(100.0 * near_n / wrong)
    assert "C1" not in near["frame-vis"]["missing_family"]
    assert sum(near["frame-vis"]["missing_family"].values()) == sum(
        c["near_miss"] for c in near["frame-vis"]["per_class"].values())


def test_seed_report_script(two_runs: list[Path], small_protocol: Path, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        import seed_report
    finally:
        sys.path.pop(0)
    out = tmp_path / "r.json"
    args = [a for d in two_runs for a in ("--run", f"{d}={small_protocol}")]
    assert seed_report.main([*args, "--control", "frame-vis", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Synthetic (embedded world)" in text and "`frame-calgeo-vis`" in text and "Default check" in text
    doc = json.loads(out.read_text())
    chk = doc["default_check"]["frame-calgeo-vis"]
    t = doc["table"]["methods"]
    assert chk["delta_p1"] == pytest.approx(t["frame-calgeo-vis"]["P@1"] - t["frame-vis"]["P@1"])
