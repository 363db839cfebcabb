"""The caption probes shipped with the package, their float16 storage, and `frame query` without ``--probes``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tests._fixtures import random_probe_set, require_encoders_extra
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.probes import ProbeSet, shipped
from frame_retrieval.probes.model import WEIGHTS_FILE


def test_half_precision_save_halves_the_file_and_keeps_the_scores(tmp_path: Path) -> None:
    ps = random_probe_set(["cat_chair", "mat_wood", "size_tall"], 32, seed=3)
    ps.save(tmp_path / "f32")
    ps.save(tmp_path / "f16", half=True)
    full, half = (tmp_path / "f32" / WEIGHTS_FILE).stat().st_size, (tmp_path / "f16" / WEIGHTS_FILE).stat().st_size
    assert half < 0.6 * full
    loaded = ProbeSet.load(tmp_path / "f16")
    assert loaded.hash == ps.half_precision().hash != ps.hash  # the files carry the rounded weights' hash
    assert all(v.dtype == np.float32 for v in loaded.params.values())
    X = np.random.default_rng(0).normal(size=(20, 32)).astype(np.float32)
    assert np.allclose(loaded.predict(X), ps.predict(X), atol=2e-2)
    assert np.array_equal(loaded.predict(X), ps.half_precision().predict(X))


def test_half_precision_refuses_weights_beyond_float16(tmp_path: Path) -> None:
    ps = random_probe_set(["cat_chair"], 4)
    ps.params["W1"][0, 0, 0] = 1e6
    with pytest.raises(ValueError, match="overflow float16"):
        ps.save(tmp_path / "p", half=True)
    assert not (tmp_path / "p").exists()


def _memory(root: Path, encoder: str, dim: int, with_text: bool = True) -> Path:
    """A one-scene memory: three objects whose 'text' rows are the hashing encoder on their captions (or random)."""
    from frame_retrieval.encoders import load_text_encoder

    caps = ["a wooden dining table", "a grey fabric armchair", "a tall metal floor lamp"]
    objs = [ObjectNode(object_id=f"o{i}", asset_id=f"a{i}", category=c.split()[-1], caption=c)
            for i, c in enumerate(caps)]
    arrays: dict[str, np.ndarray] = {}
    if with_text:
        arrays["text"] = (load_text_encoder(encoder).encode(caps) if encoder.startswith("hashing:")
                          else np.random.default_rng(0).normal(size=(3, dim)).astype(np.float32))
    scene = Scene("flat", objects=objs, arrays=arrays, meta={"text_encoder": encoder} if with_text else {})
    MemoryStore.create(root, meta={"source": "test"}).save(scene)
    return root


def _query(mem: Path, *args: str) -> tuple[int, str]:
    r = CliRunner().invoke(app, ["query", "--memory", str(mem), "--scene", "flat", *args])
    return r.exit_code, r.output


def test_query_without_probes_answers_with_zero_shot_caption_similarity(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The measured default (docs/probes.md): zero-shot caption similarity, and the output says so."""
    monkeypatch.setattr(shipped, "DEFAULT_WITHOUT_PROBES", "zero-shot")
    mem = _memory(tmp_path / "m", "hashing:64", 64)
    code, out = _query(mem, "a grey fabric armchair", "--top", "2")
    assert code == 0, out
    assert out.startswith("Method: zero-shot caption similarity") and "no --probes given" in out
    code, out = _query(mem, "a tall metal floor lamp", "--json")
    assert code == 0, out
    doc = json.loads(out)
    assert doc["answered_by"]["source"] == "zero-shot" and doc["decomposition"]["method"] == "zs-caption"
    assert doc["ranked"][0]["object_id"] == "o2"
    assert doc["ranked"][0]["score"] == pytest.approx(1.0, abs=1e-5)  # the query is that caption
    assert doc["ranked"][0]["score"] > doc["ranked"][1]["score"] >= doc["ranked"][2]["score"]


def test_query_without_probes_can_use_shipped_probes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The other branch of the default: probes from the package's data folder (here a stand-in), named in the output."""
    from frame_retrieval.vocab import ATTRIBUTES

    stand_in = random_probe_set([a for a in ATTRIBUTES if a.startswith(("cat_", "mat_"))], 64, seed=1)
    stand_in = ProbeSet(attributes=stand_in.attributes, input_kind="t", params=stand_in.params,
                        encoders={"text": "hashing:64"})
    stand_in.save(tmp_path / "data" / shipped.SHIPPED_NAME, half=True)
    monkeypatch.setattr(shipped, "DEFAULT_WITHOUT_PROBES", "probes")
    monkeypatch.setattr(shipped, "shipped_probes_dir", lambda: tmp_path / "data" / shipped.SHIPPED_NAME)
    shipped.shipped_probes.cache_clear()
    try:
        mem = _memory(tmp_path / "m", "hashing:64", 64)
        code, out = _query(mem, "a wooden table", "--json")
        assert code == 0, out
        doc = json.loads(out)
        assert doc["answered_by"]["source"] == "shipped"
        assert doc["answered_by"]["hash"] == stand_in.half_precision().hash
        assert doc["weights"] == {"cat_table": 1.0, "mat_wood": 1.0}
        assert sorted(o["object_id"] for o in doc["ranked"]) == ["o0", "o1", "o2"]
        code, out = _query(mem, "a wooden table")
        assert code == 0 and out.startswith("Method: shipped caption probes"), out
        # probes over another encoder than the memory's: refused, naming both and the fix
        other = _memory(tmp_path / "m2", "hashing:32", 32)
        code, out = _query(other, "a wooden table")
        assert code == 2 and "hashing:32 (d=32)" in out and "--probes DIR" in out, out
    finally:
        shipped.shipped_probes.cache_clear()


@pytest.mark.parametrize(("encoder", "dim", "with_text", "words"), [
    ("st:/somewhere/bge-large", 8, True, ["not known by name", "--text-encoder", "--probes DIR"]),
    ("", 0, False, ["no caption embeddings", "--probes DIR"]),
])
def test_query_without_probes_refuses_memories_it_cannot_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                              encoder: str, dim: int, with_text: bool,
                                                              words: list[str]) -> None:
    monkeypatch.setattr(shipped, "DEFAULT_WITHOUT_PROBES", "zero-shot")
    mem = _memory(tmp_path / "m", encoder, dim, with_text)
    code, out = _query(mem, "a wooden table")
    assert code == 2, out
    assert "Traceback" not in out and out.count("Error:") == 1
    for w in words:
        assert w in out, out


#: The shipped weights must stay small: they are installed with every copy of the package (12.1 MB today).
MAX_SHIPPED_BYTES = 16_000_000


def test_the_shipped_caption_probes() -> None:
    shipped.shipped_probes.cache_clear()
    ps = shipped.shipped_probes()
    assert shipped.DEFAULT_WITHOUT_PROBES == "probes"  # they beat zero-shot on hssd-mini (docs/probes.md)
    assert ps.input_kind == "t" and ps.input_dim == 384 and ps.n_attributes == 46
    assert ps.encoders["text"].startswith("minilm:all-MiniLM-L6-v2@")
    assert ps.extra["stored_dtype"] == "float16" and "/" not in ps.extra["protocol"]
    assert (shipped.shipped_probes_dir() / WEIGHTS_FILE).stat().st_size < MAX_SHIPPED_BYTES
    X = np.random.default_rng(0).normal(size=(5, 384)).astype(np.float32)
    S = ps.predict(X / np.linalg.norm(X, axis=1, keepdims=True))
    assert S.shape == (5, 46) and np.isfinite(S).all() and (S >= 0).all() and (S <= 1).all()


def test_query_an_imported_captioned_map_with_no_training(tmp_path: Path) -> None:
    """The issue's promise end to end: import a ConceptGraphs export with the bundled MiniLM, query it at once."""
    require_encoders_extra()
    from tests._import_fixtures import write_cg_json

    src = write_cg_json(tmp_path / "exp")
    r = CliRunner().invoke(app, ["import", "conceptgraphs", "--file", str(src), "--out", str(tmp_path / "m")])
    assert r.exit_code == 0, r.output
    shipped.shipped_probes.cache_clear()
    for query, best in (("a chair", "object_1"), ("a small wooden side table", "object_2")):
        r = CliRunner().invoke(app, ["query", "--memory", str(tmp_path / "m"), "--scene", "obj_json_r_mapping", query,
                                     "--json"])
        assert r.exit_code == 0, r.output
        doc = json.loads(r.output)
        assert doc["answered_by"]["source"] == "shipped"
        assert doc["ranked"][0]["object_id"] == best, (query, doc["ranked"])
