"""Result files (round trip, atomic layout, only-missing mode) and the report rendered from fake result files."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import pytest

from frame_retrieval.bench.metrics import pair_metrics
from frame_retrieval.bench.report import render_report
from frame_retrieval.bench.results import (
    FORMAT,
    PairRow,
    ResultFile,
    ResultMeta,
    config_hash,
    load_result,
    load_results,
    make_row,
    missing,
    result_path,
    save_result,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
HASHES = {"world": "w1", "protocol": "p1", "probes": "h1", "config": "c1"}
S1 = ["o1", "o2", "o3", "o4"]
S2 = ["p1", "p2", "p3", "p4", "p5", "p6"]


def _rows_a() -> list[PairRow]:
    """Four pairs whose metrics are computed by hand in the comments (P@1, Hit@5, RR, AP)."""
    return [
        make_row("s1", "chair", "C1", "chair/0", S1, {"o1"}, 1.0, 0.1, query="a chair"),  # 1, 1, 1, 1
        make_row("s1", "fabric_chair", "C2", "fabric_chair/0", ["o2", "o1", "o3", "o4"], {"o1", "o3"}, 2.0, 0.2),
        # ^ 0, 1, 1/2, (1/2)(1/2 + 2/3) = 7/12
        make_row("s2", "chair", "C1", "chair/1", S2, {"p6"}, 3.0, 0.3),  # 0, 0, 1/6, 1/6
        make_row("s2", "fabric_chair", "C2", "fabric_chair/1", S2, {"p1", "p2"}, 4.0, 0.4),  # 1, 1, 1, 1
    ]


def _rows_b() -> list[PairRow]:
    return [
        make_row("s1", "chair", "C1", "chair/0", S1[::-1], {"o1"}, 0.5, 0.5),  # rank 4: 0, 1, 1/4, 1/4
        make_row("s1", "fabric_chair", "C2", "fabric_chair/0", S1, {"o1", "o3"}, 0.5, 0.5),  # 1, 1, 1, (1 + 2/3)/2
        make_row("s2", "chair", "C1", "chair/1", S2[::-1], {"p6"}, 0.5, 1.5),  # 1, 1, 1, 1
        make_row("s2", "fabric_chair", "C2", "fabric_chair/1", S2[::-1], {"p1", "p2"}, 0.5, 1.5),
        # ^ ranks 5, 6: 0, 1, 1/5, (1/5 + 2/6)/2
    ]


def _meta(method: str, split: str = "test", fold: int | None = None, **kw: object) -> ResultMeta:
    kw.setdefault("synthetic", True)
    return ResultMeta(method=method, split=split, hashes=dict(HASHES), config={"epochs": 2}, fold=fold, **kw)  # type: ignore[arg-type]


def test_make_row_ranks_and_errors() -> None:
    r = make_row("s", "c", "C2", "q", ["x", "y", "z"], {"z", "x"}, 1.0, 2.0, top=2)
    assert pair_metrics(r) == pytest.approx({"P@1": 1.0, "Hit@5": 1.0, "RR": 1.0, "AP": (1 + 2 / 3) / 2})
    assert r.target_ranks == [1, 3] and r.n_targets == 2 and r.n_objects == 3 and r.top_ids == ["x", "y"]
    assert r.latency_ms == 3.0
    with pytest.raises(ValueError, match="not in the ranking"):
        make_row("s", "c", "C2", "q", ["x", "y"], {"w"}, 0.0, 0.0)
    with pytest.raises(ValueError, match="no targets"):
        make_row("s", "c", "C2", "q", ["x", "y"], set(), 0.0, 0.0)


def test_round_trip_and_layout(tmp_path: Path) -> None:
    res = ResultFile(_meta("frame-vis", group="Attribute-compositional", paper_name="FRAME-Vis"), _rows_a())
    p = save_result(res, tmp_path)
    assert p == tmp_path / "frame-vis" / "test.json" == result_path(tmp_path, "frame-vis", "test")
    assert not list(p.parent.glob("*.tmp"))  # atomic write leaves no temp file
    back = load_result(p)
    assert back.rows == res.rows
    assert back.meta.hashes == HASHES and back.meta.synthetic and back.meta.fold is None
    assert back.meta.paper_name == "FRAME-Vis" and back.meta.machine.get("cpu_count")
    doc = json.loads(p.read_text())
    assert doc["meta"]["format"] == FORMAT and doc["meta"]["n_pairs"] == 4
    assert doc["rows"][1]["class"] == "C2" and doc["rows"][1]["target_ranks"] == [2, 3]
    fold = save_result(ResultFile(_meta("frame-vis", fold=3), _rows_a()), tmp_path)
    assert fold.name == "test.fold3.json"
    assert [(r.meta.method, r.meta.fold) for r in load_results(tmp_path)] == [("frame-vis", None), ("frame-vis", 3)]


def test_load_fails_clearly(tmp_path: Path) -> None:
    p = save_result(ResultFile(_meta("m1"), _rows_a()), tmp_path)
    doc = json.loads(p.read_text())
    doc["rows"][0]["target_ranks"] = [9]
    p.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"row 0: target_ranks must be .*n_objects=4; got \[9\]"):
        load_result(p)
    del doc["meta"]["hashes"]
    p.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"missing metadata field\(s\) \['hashes'\]"):
        load_result(p)
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_result(p)
    moved = tmp_path / "other" / "test.json"
    moved.parent.mkdir()
    save_result(ResultFile(_meta("m2"), _rows_a()), tmp_path).replace(moved)
    p.unlink()
    with pytest.raises(ValueError, match="does not match its path"):
        load_results(tmp_path)


def test_missing_mode(tmp_path: Path) -> None:
    save_result(ResultFile(_meta("frame-vis"), _rows_a()), tmp_path)
    save_result(ResultFile(_meta("zs-visual"), _rows_b()), tmp_path)
    (tmp_path / "zs-visual" / "val.json").parent.mkdir(exist_ok=True)
    (tmp_path / "zs-visual" / "val.json").write_text("{broken")
    got = missing(["frame-vis", "zs-visual", "biencoder"], ["test", "val"], tmp_path, HASHES)
    assert [(m.method, m.split) for m in got] == [
        ("frame-vis", "val"),
        ("zs-visual", "val"),
        ("biencoder", "test"),
        ("biencoder", "val"),
    ]
    assert got[0].reason == "no result file" and got[1].reason.startswith("unreadable")
    # A changed probe hash makes frame-vis stale; a method without probes ignores it (None = not applicable).
    now = dict(HASHES, probes="h2")
    got = missing(
        ["frame-vis", "zs-visual"],
        ["test"],
        tmp_path,
        lambda m: now if m.startswith("frame") else dict(now, probes=None),
    )
    assert [(m.method, m.reason) for m in got] == [("frame-vis", "probes hash differs (stored h1, now h2)")]
    assert missing(["frame-vis"], ["test"], tmp_path, HASHES) == []
    assert [m.fold for m in missing(["frame-vis"], ["test"], tmp_path, HASHES, folds=[0, 1])] == [0, 1]
    assert config_hash({"a": 1, "b": [1, 2]}) == config_hash({"b": [1, 2], "a": 1}) != config_hash({"a": 2})


def test_report_from_fake_results(tmp_path: Path) -> None:
    res_dir = tmp_path / "results"
    save_result(ResultFile(_meta("frame-vis"), _rows_a()), res_dir)
    save_result(ResultFile(_meta("zs-visual"), _rows_b()), res_dir)
    save_result(ResultFile(_meta("frame-vis", split="val"), _rows_b()), res_dir)
    save_result(ResultFile(_meta("frame-vt", skipped="no visual array in a text-only memory"), []), res_dir)
    probe_doc = {"input": "vis", "per_attribute": {"cat_chair": 0.9, "super_decor": 0.7, "mat_wood": {"ap": 0.5}}}
    out = tmp_path / "report"
    rep = render_report(res_dir, out, probe_reports=[_write(tmp_path / "probes" / "report.json", probe_doc)])

    a = rep["methods"]["frame-vis"]
    assert a["P@1"] == pytest.approx(100 * (1 + 0 + 0 + 1) / 4)
    assert a["Hit@5"] == pytest.approx(100 * (1 + 1 + 0 + 1) / 4)
    assert a["MRR"] == pytest.approx(100 * (1 + 1 / 2 + 1 / 6 + 1) / 4)
    assert a["mAP"] == pytest.approx(100 * (1 + 7 / 12 + 1 / 6 + 1) / 4)
    assert a["latency_ms"] == pytest.approx((2.2 + 3.3) / 2)  # median of 1.1, 2.2, 3.3, 4.4
    assert a["decompose_ms"] == pytest.approx(2.5) and a["score_ms"] == pytest.approx(0.25)
    assert a["n_pairs"] == 4 and "std" not in a
    b = rep["methods"]["zs-visual"]
    assert b["P@1"] == pytest.approx(50.0)
    assert b["Hit@5"] == pytest.approx(100.0)
    assert b["MRR"] == pytest.approx(100 * (1 / 4 + 1 + 1 + 1 / 5) / 4)
    assert b["mAP"] == pytest.approx(100 * (1 / 4 + (1 + 2 / 3) / 2 + 1 + (1 / 5 + 2 / 6) / 2) / 4)
    assert b["latency_ms"] == pytest.approx(1.5)

    assert rep["per_class"]["frame-vis"] == pytest.approx({"C1": 50.0, "C2": 50.0})
    assert rep["per_class"]["zs-visual"] == pytest.approx({"C1": 50.0, "C2": 50.0})
    ps = rep["per_scene"]["zs-visual"]
    assert ps["scenes"] == pytest.approx({"s1": 50.0, "s2": 50.0}) and ps["iqr"] == 0.0
    assert rep["per_scene"]["frame-vis"]["scenes"] == pytest.approx({"s1": 50.0, "s2": 50.0})

    # Grouped like the paper's table 3, zero-shot first; skipped methods listed with their reason.
    assert list(rep["methods"]) == ["zs-visual", "frame-vis"]
    assert rep["groups"] == {"Zero-shot embedding retrieval": ["zs-visual"], "Attribute-compositional": ["frame-vis"]}
    assert rep["skipped"] == {"frame-vt": "no visual array in a text-only memory"}
    assert rep["other_splits"]["val"]["methods"]["frame-vis"]["P@1"] == pytest.approx(50.0)
    assert rep["paper"]["main"]["frame-vis"]["P@1"] == 77.82
    assert rep["probes"]["vis"]["families"] == pytest.approx({"Category": 0.8, "Material": 0.5})
    assert rep["probes"]["vis"]["paper"]["Category"] == 0.909

    # The JSON file holds the same figures; the PNGs are real PNGs; the header says synthetic world.
    on_disk = json.loads((out / "report.json").read_text())
    assert on_disk["methods"] == rep["methods"] and on_disk["per_class"] == rep["per_class"]
    for name in ("per_scene_p1.png", "per_class_p1.png"):
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 1000
    import matplotlib.image

    assert matplotlib.image.imread(out / "per_scene_p1.png").ndim == 3
    md = (out / "report.md").read_text()
    assert md.splitlines()[0] == "# FRAME benchmark report — synthetic world"
    assert "| Zero-shot embedding retrieval | ZS-Visual | 50.00 | 46.40 |" in md
    assert "CG-LLM (not run)" in md
    assert "frame-vt" in md and "no visual array" in md
    assert "Probe validation AP" in md


def test_report_aggregates_folds(tmp_path: Path) -> None:
    save_result(ResultFile(_meta("frame-t", fold=0, synthetic=False), _rows_a()), tmp_path)
    save_result(ResultFile(_meta("frame-t", fold=1, synthetic=False), _rows_b()), tmp_path)
    rep = render_report(tmp_path, make_plots=False)
    f = rep["methods"]["frame-t"]
    mrr = [100 * (1 + 1 / 2 + 1 / 6 + 1) / 4, 100 * (1 / 4 + 1 + 1 + 1 / 5) / 4]
    assert f["MRR"] == pytest.approx(sum(mrr) / 2)
    assert f["std"]["MRR"] == pytest.approx(abs(mrr[0] - mrr[1]) / 2**0.5)  # sample std of two values
    assert f["P@1"] == pytest.approx(50.0) and f["std"]["P@1"] == pytest.approx(0.0)
    assert f["n_folds"] == 2 and f["n_pairs"] == 8 and rep["n_folds"] == 2
    assert rep["per_class"]["frame-t"]["std"]["C1"] == pytest.approx(0.0)
    # Scene ids repeat across the two folds here, so per-scene keys carry the fold.
    assert set(rep["per_scene"]["frame-t"]["scenes"]) == {"s1@fold0", "s1@fold1", "s2@fold0", "s2@fold1"}
    assert rep["title"].endswith("real data") and not rep["synthetic"]
    assert "synthetic world" not in (tmp_path / "report.md").read_text()


def test_report_needs_results(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="frame bench"):
        render_report(tmp_path / "nope")
    save_result(ResultFile(_meta("frame-vis", split="val"), _rows_a()), tmp_path)
    with pytest.raises(ValueError, match=r"No results for split 'test'.*val"):
        render_report(tmp_path)


def _write(path: Path, doc: Mapping[str, object]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path


def test_probe_table_reads_the_probe_report_shape(tmp_path: Path) -> None:
    """The shape `frame probes report --json` writes (probes.report.probe_report); None AP is left out."""
    save_result(ResultFile(_meta("frame-vis"), _rows_a()), tmp_path)
    vt = {
        "input_kind": "vt",
        "attributes": {
            "cat_chair": {"family": "fine_category", "ap": 0.9, "n_pos_val": 10},
            "size_large": {"family": "size", "ap": 0.6},
            "size_small": {"family": "size", "ap": 0.8},
            "metallic": {"family": "metallicity", "ap": None},
        },
        "groups": {"Category": {"ap": 0.1}},  # ignored: recomputed from the per-attribute AP
    }
    only_groups = {"input_kind": "t", "groups": {"Material": {"ap": 0.4, "paper_ap": None}}}
    rep = render_report(tmp_path, make_plots=False, probe_reports={"vt": vt, "t": only_groups})
    assert rep["probes"]["vt"]["families"] == pytest.approx({"Category": 0.9, "Size": 0.7})
    assert rep["probes"]["vt"]["paper"]["Material"] == 0.465
    assert rep["probes"]["t"] == {"families": {"Material": 0.4}, "paper": {}, "per_attribute": {}}
    md = (tmp_path / "report.md").read_text()
    assert "| Size | 0.700 / 0.863 | — / — |" in md
