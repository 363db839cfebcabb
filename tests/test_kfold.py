"""Tests of the k-fold protocol by house and the k-fold bench, on real hssd-mini houses (skipped without the data)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.importers.hssd_mini import import_hssd_mini
from frame_retrieval.memory.db import open_reader
from frame_retrieval.protocol import Protocol, ProtocolError
from frame_retrieval.protocol.kfold import (
    KFoldProtocol,
    assign_folds,
    build_kfold_protocol,
    composition_table,
    fold_splits,
    is_kfold_protocol,
)
from frame_retrieval.vocab import ATTRIBUTE_INDEX, COMPOSITION_BY_NAME
from shared_data import SHARED_DATA

DATA = SHARED_DATA / "hssd-mini"
#: Four small houses (each training house has a few attributes with >= 30 positives, as the probes need): 2 folds of 2 test houses, 1 validation and 1 training house each.
HOUSES = ("102344193", "103997424_171030444", "103997970_171031287", "104348463_171513588")
MIN_POS = 5  # one training house cannot reach the paper's 30; the rule is the same

needs_data = pytest.mark.skipif(not (DATA / "asset_captions.json").is_file(), reason=f"hssd-mini not at {DATA}")


# ---- pure rules ---------------------------------------------------------------------------------------------------


def test_assign_folds_partitions_and_is_deterministic() -> None:
    ids = [f"h{i}" for i in range(10)]
    groups = assign_folds(ids, 5, seed=0)
    assert [len(g) for g in groups] == [2] * 5
    flat = [s for g in groups for s in g]
    assert sorted(flat) == sorted(ids) and len(set(flat)) == 10
    assert assign_folds(reversed(ids), 5, seed=0) == groups
    assert assign_folds(ids, 5, seed=1) != groups
    assert [len(g) for g in assign_folds([f"h{i}" for i in range(11)], 5, 0)] == [3, 2, 2, 2, 2]
    with pytest.raises(ProtocolError, match="too few"):
        assign_folds(ids[:6], 5, 0)
    with pytest.raises(ProtocolError, match=">= 2"):
        assign_folds(ids, 1, 0)


def test_fold_splits_rotate_validation() -> None:
    groups = assign_folds([f"h{i}" for i in range(10)], 5, 0)
    vals = []
    for k in range(5):
        sp = fold_splits(groups, k, val_scenes=1)
        assert sp["test"] == sorted(groups[k])
        assert len(sp["val"]) == 1 and len(sp["train"]) == 7
        assert not set(sp["train"]) & set(sp["val"]) and not (set(sp["train"]) | set(sp["val"])) & set(sp["test"])
        assert sp["val"][0] in groups[(k + 1) % 5]
        vals += sp["val"]
    assert len(set(vals)) == 5
    with pytest.raises(ProtocolError, match="val_scenes"):
        fold_splits(groups, 0, val_scenes=8)


def test_composition_tables() -> None:
    assert composition_table(COMPOSITION_BY_NAME["chair"]) == "headline"
    assert composition_table(COMPOSITION_BY_NAME["wide_table"]) == "headline"
    assert composition_table(COMPOSITION_BY_NAME["metal_chair"]) == "material"
    assert composition_table(COMPOSITION_BY_NAME["fabric_chair"]) == "material"
    others = [c for c in COMPOSITION_BY_NAME.values() if composition_table(c) == "other"]
    assert others and all({"roughness_matte", "roughness_glossy", "metallic", "articulatable"} & set(c.attributes)
                          for c in others)


# ---- on real houses -----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kfold(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("kfold")
    mem = root / "memory"
    import_hssd_mini(DATA / "scenes", DATA / "asset_captions.json", mem, text_encoder="hashing:64", scene_ids=HOUSES)
    proto = build_kfold_protocol(mem, root / "kfold", folds=2, seed=0, min_positives=MIN_POS)
    return mem, proto


@needs_data
def test_kfold_files_and_loading(kfold: tuple[Path, Path]) -> None:
    mem, proto = kfold
    assert is_kfold_protocol(proto) and not is_kfold_protocol(mem)
    kp = KFoldProtocol.load(proto)
    assert kp.n_folds == 2 and kp.meta["kind"] == "kfold" and kp.memory_root == mem.resolve()
    assert kp.meta["memory"]["content_hash"] == open_reader(mem).content_hash()
    for k in range(2):
        p = Protocol.load(proto / f"fold{k}")
        assert p.meta["kind"] == "fixed_split" and p.meta["kfold"]["fold"] == k
        assert p.unseen_compositions == []  # every composition is trained on and evaluated
    with pytest.raises(ProtocolError, match="k-fold protocol"):
        Protocol.load(proto)


@needs_data
def test_test_houses_disjoint_and_cover_all(kfold: tuple[Path, Path]) -> None:
    kp = KFoldProtocol.load(kfold[1])
    tests = [kp.fold(k).splits["test"] for k in range(kp.n_folds)]
    flat = [s for t in tests for s in t]
    assert sorted(flat) == sorted(HOUSES) and len(set(flat)) == len(HOUSES)
    for k in range(kp.n_folds):
        sp = kp.fold(k).splits
        assert sorted(sp["train"] + sp["val"] + sp["test"]) == sorted(HOUSES)


@needs_data
def test_training_pool_is_asset_disjoint(kfold: tuple[Path, Path]) -> None:
    mem, proto = kfold
    store = open_reader(mem)
    kp = KFoldProtocol.load(proto)
    for k in range(kp.n_folds):
        p = kp.fold(k)
        eval_assets = {o.asset_id for s in p.splits["val"] + p.splits["test"] for o in store.load(s).objects}
        n_pool = 0
        for sid, ids in p.train_pool.items():
            assert sid in p.splits["train"]
            by_id = {o.object_id: o for o in store.load(sid).objects}
            assert all(by_id[o].asset_id not in eval_assets for o in ids)
            dropped = [o for o in by_id.values() if o.asset_id in eval_assets]
            assert len(ids) + len(dropped) == len(by_id)
            n_pool += len(ids)
        assert n_pool == p.meta["counts"]["train_pool_objects"] > 0
        for pair in p.pairs("train"):
            assert set(pair.targets) <= set(p.train_pool[pair.scene_id])


@needs_data
def test_dropped_attributes_listed_and_respected(kfold: tuple[Path, Path]) -> None:
    mem, proto = kfold
    store = open_reader(mem)
    kp = KFoldProtocol.load(proto)
    for k in range(kp.n_folds):
        p = kp.fold(k)
        pos = np.zeros(len(ATTRIBUTE_INDEX), dtype=int)
        for sid, ids in p.train_pool.items():
            sc = store.load(sid)
            rows = [sc.index_of(o) for o in ids]
            pos += (sc.label_matrix()[rows] == 1).sum(axis=0)
        want = {a: int(pos[i]) for a, i in ATTRIBUTE_INDEX.items() if pos[i] < MIN_POS}
        info = kp.meta["per_fold"][k]
        assert info["dropped_attributes"] == want == p.meta["kfold"]["dropped_attributes"]
        assert "articulatable" in want and "metallic" in want  # never labelled on hssd-mini
        kept = {c["name"] for c in p.compositions}
        for c in p.compositions:
            assert not set(c["attributes"]) & set(want)
        for name, why in info["dropped_compositions"].items():
            assert name not in kept or "no answerable pair" in why
        tested = {pair.composition for pair in p.pairs("test")}
        assert tested == set(p.meta["kfold"]["evaluated_compositions"]) and tested <= kept
        ev = info["evaluated_compositions"]
        assert sorted(ev["headline"] + ev["material"] + ev["other"]) == sorted(tested)
        assert all(len(pair.query_ids) == 10 and pair.targets for pair in p.pairs("test"))


@needs_data
def test_material_pairs_mark_unknown_objects(kfold: tuple[Path, Path]) -> None:
    mem, proto = kfold
    store = open_reader(mem)
    kp = KFoldProtocol.load(proto)
    mats = [pair for k in range(kp.n_folds) for pair in kp.fold(k).pairs("test")
            if composition_table(COMPOSITION_BY_NAME[pair.composition]) == "material"]
    assert mats, "metal/wood compositions are answerable in these houses"
    for pair in mats:
        sc = store.load(pair.scene_id)
        comp = COMPOSITION_BY_NAME[pair.composition]
        mat = next(a for a in comp.attributes if a.startswith("mat_"))
        for oid in pair.unknown:  # of the right kind, material unknown: excluded from the ranking
            o = sc.objects[sc.index_of(oid)]
            assert mat not in o.labels and all(o.labels.get(a) for a in comp.attributes if a != mat)
        for oid in pair.targets:
            assert sc.objects[sc.index_of(oid)].labels[mat] is True


@needs_data
def test_cli_protocol_build_folds(kfold: tuple[Path, Path], tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["protocol", "build", "--memory", str(kfold[0]), "--folds", "2",
                                 "--out", str(tmp_path / "p")])
    assert r.exit_code == 0, r.output
    assert "k-fold protocol written" in r.output and "fold 1: test" in r.output and "attributes dropped" in r.output
    kp = KFoldProtocol.load(tmp_path / "p")
    assert kp.meta["min_positives"] == 30
    r = CliRunner().invoke(app, ["protocol", "build", "--memory", str(kfold[0]), "--folds", "5",
                                 "--out", str(tmp_path / "q")])
    assert r.exit_code != 0 and "too few" in r.output


@needs_data
def test_end_to_end_kfold_bench(kfold: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "results"
    r = CliRunner().invoke(app, ["bench", "--protocol", str(kfold[1]), "--out", str(out), "--epochs", "1",
                                 "--methods", "frame-t,frame-oracle-t,frame-vis", "--json"])
    assert r.exit_code == 0, r.output
    doc: dict[str, Any] = json.loads(next(line for line in r.output.splitlines() if line.startswith("{")))
    assert set(doc["methods"]) == {"frame-t", "frame-oracle-t"}
    assert "visual" in doc["skipped"]["frame-vis"]
    for fig in doc["methods"].values():
        for key in ("P@1", "Hit@5", "MRR", "mAP"):
            assert 0.0 <= fig[key] <= 100.0
            assert key in fig["std"]  # two folds: a sample std beside every mean
        assert fig["n_folds"] == 2
    assert doc["per_class"]["frame-t"]
    assert doc["material"] is not None and set(doc["material"]["methods"]) == {"frame-t", "frame-oracle-t"}
    assert doc["n_folds"] == 2 and len(doc["folds"]) == 2
    for k in range(2):
        assert (out / "frame-t" / f"test.fold{k}.json").is_file()
    assert (out / "report.md").is_file() and (out / "tables" / "material" / "report.json").is_file()
    head = json.loads((out / "tables" / "headline" / "report.json").read_text())
    assert head["n_folds"] == 2
    # the headline table scores the headline compositions' rows only, the material table the material ones only
    rows = [r for f in (out / "frame-t").glob("test.fold*.json") for r in json.loads(f.read_text())["rows"]]
    tables = [composition_table(COMPOSITION_BY_NAME[r["composition"]]) for r in rows]
    assert doc["methods"]["frame-t"]["n_pairs"] == tables.count("headline") > 0
    assert doc["material"]["methods"]["frame-t"]["n_pairs"] == tables.count("material") > 0
    assert set(tables) <= {"headline", "material"}
