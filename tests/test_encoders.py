"""Tests of the encoders package: bundled MiniLM, sentence-transformers folders, SigLIP, the embedding cache."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from frame_retrieval.encoders import (
    EmbeddingCache,
    EncoderError,
    HashingTextEncoder,
    MiniLMEncoder,
    SentenceTransformerEncoder,
    SiglipEncoder,
    TextEncoder,
    cached_encode,
    folder_fingerprint,
    load_text_encoder,
    text_key,
)

torch = pytest.importorskip("torch")
pytest.importorskip("sentence_transformers")
pytest.importorskip("transformers")

WORDS = [
    "a",
    "an",
    "the",
    "wooden",
    "chair",
    "made",
    "of",
    "wood",
    "ceiling",
    "lamp",
    "red",
    "table",
    "metal",
    "sofa",
    "soft",
]


def _unit_rows(x: np.ndarray) -> bool:
    return bool(np.allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-5))


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def minilm() -> MiniLMEncoder:
    return MiniLMEncoder()


@pytest.fixture(scope="module")
def tiny_st_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny random BERT (hidden 16) saved as a sentence-transformers folder with CLS pooling."""
    from sentence_transformers import SentenceTransformer
    from transformers import BertConfig, BertModel, BertTokenizerFast

    try:
        from sentence_transformers.sentence_transformer.modules import Pooling, Transformer
    except ImportError:  # older sentence-transformers
        from sentence_transformers.models import Pooling, Transformer

    root = tmp_path_factory.mktemp("tiny_st")
    hf = root / "hf"
    hf.mkdir()
    (hf / "vocab.txt").write_text("\n".join(["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", *WORDS]) + "\n")
    tok = BertTokenizerFast(vocab_file=str(hf / "vocab.txt"))
    torch.manual_seed(0)
    bert = BertModel(
        BertConfig(
            vocab_size=5 + len(WORDS),
            hidden_size=16,
            num_hidden_layers=1,
            num_attention_heads=2,
            intermediate_size=32,
            max_position_embeddings=32,
        )
    )
    bert.save_pretrained(hf)
    tok.save_pretrained(hf)
    transformer = Transformer(str(hf), max_seq_length=32)
    pooling = Pooling(16, pooling_mode="cls")
    out = root / "tiny-bert-st"
    SentenceTransformer(modules=[transformer, pooling], device="cpu").save(str(out))
    return out


@pytest.fixture(scope="module")
def tiny_siglip_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny random SigLIP (hidden 16, 16x16 images) with a WordLevel tokenizer and an image processor."""
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import PreTrainedTokenizerFast, SiglipConfig, SiglipImageProcessor, SiglipModel

    vocab = {"<pad>": 0, "<unk>": 1, "</s>": 2}
    for w in WORDS:
        vocab.setdefault(w, len(vocab))
    tk = Tokenizer(models.WordLevel(vocab=vocab, unk_token="<unk>"))
    tk.pre_tokenizer = pre_tokenizers.Whitespace()
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=tk, unk_token="<unk>", pad_token="<pad>", eos_token="</s>", model_max_length=12
    )
    cfg = SiglipConfig(
        text_config={
            "vocab_size": len(vocab),
            "hidden_size": 16,
            "intermediate_size": 32,
            "num_hidden_layers": 1,
            "num_attention_heads": 2,
            "max_position_embeddings": 16,
            "projection_size": 16,
            "pad_token_id": 0,
            "bos_token_id": None,
            "eos_token_id": 2,
        },
        vision_config={
            "image_size": 16,
            "patch_size": 8,
            "hidden_size": 16,
            "intermediate_size": 32,
            "num_hidden_layers": 1,
            "num_attention_heads": 2,
        },
    )
    torch.manual_seed(0)
    model = SiglipModel(cfg).eval()
    out = tmp_path_factory.mktemp("tiny_siglip") / "tiny-siglip"
    model.save_pretrained(out)
    tokenizer.save_pretrained(out)
    SiglipImageProcessor(size={"height": 16, "width": 16}).save_pretrained(out)
    return out


class CountingEncoder:
    """Wraps an encoder and records what it was asked to encode."""

    def __init__(self, inner: TextEncoder) -> None:
        self.inner = inner
        self.name = inner.name
        self.dim = inner.dim
        self.calls: list[list[str]] = []

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        self.calls.append(list(texts))
        return self.inner.encode(texts, batch_size=batch_size, progress=progress)

    @property
    def n_encoded(self) -> int:
        return sum(len(c) for c in self.calls)


# --------------------------------------------------------------------------- import hygiene


def test_import_is_numpy_only() -> None:
    code = (
        "import sys, frame_retrieval.encoders as e; e.load_text_encoder('hashing:8').encode(['x']);"
        "print(sorted(m for m in ('torch', 'transformers', 'sentence_transformers') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# --------------------------------------------------------------------------- MiniLM


def test_minilm_shape_norm_and_name(minilm: MiniLMEncoder) -> None:
    assert minilm.dim == 384
    assert re.fullmatch(r"minilm:all-MiniLM-L6-v2@[0-9a-f]{8}", minilm.name)
    assert isinstance(minilm, TextEncoder)
    v = minilm.encode(["a wooden chair", "a ceiling lamp", "a soft red sofa"])
    assert v.shape == (3, 384)
    assert v.dtype == np.float32
    assert _unit_rows(v)
    assert minilm.encode([]).shape == (0, 384)


def test_minilm_semantics(minilm: MiniLMEncoder) -> None:
    triples = [
        ("a wooden chair", "a chair made of wood", "a ceiling lamp"),
        ("a metal table", "a table made of steel", "a potted plant"),
        ("a large sofa", "a big couch", "a small mirror"),
        ("a table lamp", "a lamp that stands on a desk", "a wardrobe"),
    ]
    for anchor, close, far in triples:
        a, c, f = minilm.encode([anchor, close, far])
        assert float(a @ c) > float(a @ f) + 0.1, (anchor, close, far)


def test_minilm_deterministic_and_batch_independent(minilm: MiniLMEncoder) -> None:
    texts = [f"a {w} {n}" for w in ("wooden", "metal", "glass", "leather") for n in ("chair", "table", "shelf lamp")]
    a = minilm.encode(texts)
    b = minilm.encode(texts)
    np.testing.assert_array_equal(a, b)
    c = minilm.encode(texts, batch_size=3)
    np.testing.assert_allclose(a, c, atol=1e-5)


def test_minilm_loaded_once(minilm: MiniLMEncoder) -> None:
    other = MiniLMEncoder()
    assert other._model is minilm._model
    assert other.name == minilm.name


def test_encode_rejects_bare_string(minilm: MiniLMEncoder) -> None:
    with pytest.raises(EncoderError, match="single string"):
        minilm.encode("a chair")  # type: ignore[arg-type]
    with pytest.raises(EncoderError, match="item 1"):
        minilm.encode(["a chair", 3])  # type: ignore[list-item]


# --------------------------------------------------------------------------- load_text_encoder


def test_load_text_encoder_default_is_minilm(minilm: MiniLMEncoder) -> None:
    for spec in (None, "minilm", "MiniLM"):
        enc = load_text_encoder(spec)
        assert isinstance(enc, MiniLMEncoder)
        assert enc.name == minilm.name


def test_load_text_encoder_path(tiny_st_dir: Path) -> None:
    enc = load_text_encoder(str(tiny_st_dir))
    assert isinstance(enc, SentenceTransformerEncoder)
    assert enc.dim == 16
    assert re.fullmatch(r"st:tiny-bert-st@[0-9a-f]{8}", enc.name)
    assert isinstance(load_text_encoder(tiny_st_dir), SentenceTransformerEncoder)


def test_load_text_encoder_hashing() -> None:
    enc = load_text_encoder("hashing:32")
    assert isinstance(enc, HashingTextEncoder)
    v = enc.encode(["wooden chair", "wooden chair", "ceiling lamp", ""])
    assert v.shape == (4, 32)
    np.testing.assert_array_equal(v[0], v[1])
    assert _unit_rows(v[:3])
    assert not v[3].any()


@pytest.mark.parametrize("spec", ["bge-large", "BAAI/bge-large-en-v1.5x", "siglip"])
def test_load_text_encoder_unknown_spec(spec: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(EncoderError) as err:
        load_text_encoder(spec)
    msg = str(err.value)
    if "/" in spec:  # looks like a path (or a hub id): reported as a missing folder, never fetched
        assert "does not exist" in msg and "--text-encoder /path" in msg and "not fetched" in msg
    else:
        assert f"Unknown text encoder '{spec}'" in msg
        assert "minilm" in msg and "sentence-transformers model folder" in msg and "hashing:DIM" in msg


def test_bad_paths(tmp_path: Path) -> None:
    with pytest.raises(EncoderError, match="does not exist"):
        load_text_encoder(str(tmp_path / "nope"))
    with pytest.raises(EncoderError) as err:
        SentenceTransformerEncoder(tmp_path / "nope")
    assert "Download it on a machine with internet" in str(err.value)
    assert "--text-encoder /path" in str(err.value)
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "weights.bin").write_bytes(b"x")
    with pytest.raises(EncoderError, match="not a sentence-transformers model folder"):
        SentenceTransformerEncoder(empty)
    a_file = tmp_path / "model.safetensors"
    a_file.write_bytes(b"x")
    with pytest.raises(EncoderError, match="is a file, not a model folder"):
        SentenceTransformerEncoder(a_file)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text("{not json")
    with pytest.raises(EncoderError, match="Could not load"):
        SentenceTransformerEncoder(broken)
    with pytest.raises(EncoderError, match="does not exist"):
        SiglipEncoder(tmp_path / "no-siglip")


# --------------------------------------------------------------------------- sentence-transformers path


def test_sentence_transformer_uses_folder_pooling(tiny_st_dir: Path) -> None:
    """The encoder follows the folder's own CLS pooling: equal to BERT's [CLS] hidden state, l2-normalised."""
    from transformers import AutoModel, AutoTokenizer

    enc = SentenceTransformerEncoder(tiny_st_dir)
    texts = ["a wooden chair", "a red metal table lamp", "sofa"]
    got = enc.encode(texts, batch_size=2)
    assert got.shape == (3, 16) and got.dtype == np.float32 and _unit_rows(got)
    tok = AutoTokenizer.from_pretrained(str(tiny_st_dir))
    bert = AutoModel.from_pretrained(str(tiny_st_dir)).eval()
    with torch.inference_mode():
        batch = tok(texts, padding=True, return_tensors="pt")
        cls = bert(**batch).last_hidden_state[:, 0].numpy()
    cls /= np.linalg.norm(cls, axis=1, keepdims=True)
    np.testing.assert_allclose(got, cls, atol=1e-5)
    np.testing.assert_array_equal(got, enc.encode(texts, batch_size=2))


def test_folder_fingerprint(tmp_path: Path) -> None:
    a = tmp_path / "a"
    (a / "1_Pooling").mkdir(parents=True)
    (a / "config.json").write_text('{"x": 1}')
    (a / "1_Pooling" / "config.json").write_text('{"pooling_mode_cls_token": true}')
    (a / "model.safetensors").write_bytes(bytes(range(256)) * 10_000)  # > 1 MiB: sampled
    fp = folder_fingerprint(a)
    assert re.fullmatch(r"[0-9a-f]{8}", fp)
    b = tmp_path / "b"
    shutil.copytree(a, b)
    (b / "README.md").write_text("ignored")
    assert folder_fingerprint(b) == fp  # location and README do not matter
    (b / "1_Pooling" / "config.json").write_text('{"pooling_mode_mean_tokens": true}')
    assert folder_fingerprint(b) != fp
    shutil.rmtree(b)
    shutil.copytree(a, b)
    data = bytearray((b / "model.safetensors").read_bytes())
    data[-1] ^= 0xFF  # last byte of the weights
    (b / "model.safetensors").write_bytes(bytes(data))
    assert folder_fingerprint(b) != fp


# --------------------------------------------------------------------------- SigLIP


def test_siglip_text_and_images(tiny_siglip_dir: Path) -> None:
    from PIL import Image
    from transformers import SiglipModel

    enc = SiglipEncoder(tiny_siglip_dir)
    assert enc.dim == 16
    assert re.fullmatch(r"siglip:tiny-siglip@[0-9a-f]{8}", enc.name)
    assert enc.max_length == 12
    texts = ["a wooden chair", "a red lamp", "a soft sofa made of wood"]
    t = enc.encode_text(texts, batch_size=2)
    assert t.shape == (3, 16) and t.dtype == np.float32 and _unit_rows(t)

    rng = np.random.default_rng(0)
    arrays = [rng.integers(0, 256, size=(20, 24, 3), dtype=np.uint8) for _ in range(3)]
    pil = Image.fromarray(arrays[1]).convert("RGBA")  # non-RGB mode is converted
    im = enc.encode_images([arrays[0], pil, arrays[2]], batch_size=2)
    assert im.shape == (3, 16) and _unit_rows(im)
    np.testing.assert_allclose(im[1], enc.encode_images([arrays[1]])[0], atol=1e-5)
    assert not np.allclose(im[0], im[2])

    # Same numbers as the model's own forward pass: cos * logit_scale + logit_bias == logits_per_text.
    model = SiglipModel.from_pretrained(str(tiny_siglip_dir)).eval()
    tok_ids = enc._tokenizer(texts, padding="max_length", max_length=12, truncation=True, return_tensors="pt")
    pixels = enc._image_processor(images=arrays, return_tensors="pt")["pixel_values"]
    with torch.inference_mode():
        out = model(input_ids=tok_ids["input_ids"], pixel_values=pixels)
    scale, bias = model.logit_scale.exp().item(), model.logit_bias.item()
    np.testing.assert_allclose(t @ im.T * scale + bias, out.logits_per_text.numpy(), atol=1e-4)


def test_siglip_text_encoder_view(tiny_siglip_dir: Path, tmp_path: Path) -> None:
    enc = SiglipEncoder(tiny_siglip_dir)
    view = enc.text_encoder()
    assert isinstance(view, TextEncoder)
    assert view.name == enc.name + "/text" and view.dim == enc.dim
    texts = ["a chair", "a table"]
    np.testing.assert_array_equal(view.encode(texts), enc.encode_text(texts))
    cache = EmbeddingCache(tmp_path / "cache")
    np.testing.assert_allclose(cached_encode(view, texts, cache), enc.encode_text(texts), atol=1e-6)


def test_siglip_bad_images(tiny_siglip_dir: Path) -> None:
    enc = SiglipEncoder(tiny_siglip_dir)
    with pytest.raises(EncoderError, match=r"\[H, W, 3\] uint8"):
        enc.encode_images([np.zeros((8, 8), dtype=np.uint8)])
    with pytest.raises(EncoderError, match=r"dtype float32"):
        enc.encode_images([np.zeros((8, 8, 3), dtype=np.float32)])
    with pytest.raises(EncoderError, match="PIL image"):
        enc.encode_images(["not an image"])
    assert enc.encode_images([]).shape == (0, 16)


# --------------------------------------------------------------------------- embedding cache


def test_cache_hit_and_miss(tmp_path: Path) -> None:
    enc = CountingEncoder(HashingTextEncoder(24))
    cache = EmbeddingCache(tmp_path / "emb")
    texts = ["a chair", "a table", "a chair", "a lamp"]
    first = cached_encode(enc, texts, cache)
    assert enc.calls == [["a chair", "a table", "a lamp"]]  # duplicates encoded once
    assert (cache.hits, cache.misses) == (0, 3)
    np.testing.assert_array_equal(first, enc.inner.encode(texts))

    again = cached_encode(enc, texts, cache)
    assert len(enc.calls) == 1  # nothing encoded
    assert (cache.hits, cache.misses) == (3, 3)
    np.testing.assert_array_equal(again, first)

    mixed = cached_encode(enc, ["a sofa", "a lamp", "a bed"], cache)
    assert enc.calls[-1] == ["a sofa", "a bed"]
    np.testing.assert_array_equal(mixed, enc.inner.encode(["a sofa", "a lamp", "a bed"]))

    # A fresh cache object over the same folder reads everything from disk.
    reopened = EmbeddingCache(tmp_path / "emb")
    assert reopened.count(enc.name) == 5 and reopened.dim(enc.name) == 24
    assert reopened.contains(enc.name, "a sofa") and not reopened.contains(enc.name, "a rug")
    enc2 = CountingEncoder(HashingTextEncoder(24))
    np.testing.assert_array_equal(cached_encode(enc2, texts, reopened), first)
    assert enc2.calls == []

    edir = cache.encoder_dir(enc.name)
    index = json.loads((edir / "index.json").read_text())
    assert index["encoder"] == enc.name and index["dim"] == 24 and len(index["shards"]) == 2
    assert text_key("a chair") in index["entries"]
    assert not [p for p in edir.iterdir() if p.name.endswith(".tmp")]


def test_cache_separates_encoders_and_empty(tmp_path: Path) -> None:
    cache = EmbeddingCache(tmp_path)
    a, b = CountingEncoder(HashingTextEncoder(8)), CountingEncoder(HashingTextEncoder(16))
    cached_encode(a, ["x y"], cache)
    out = cached_encode(b, ["x y"], cache)
    assert out.shape == (1, 16) and b.n_encoded == 1
    assert cache.encoder_dir(a.name) != cache.encoder_dir(b.name)
    assert cached_encode(a, [], cache).shape == (0, 8)
    assert cached_encode(a, ["p q", "p q"], None).shape == (2, 8)  # no cache: plain encode


def test_cache_minilm_matches_direct(minilm: MiniLMEncoder, tmp_path: Path) -> None:
    texts = ["a wooden chair", "a ceiling lamp"]
    cache = EmbeddingCache(tmp_path)
    np.testing.assert_allclose(cached_encode(minilm, texts, cache), minilm.encode(texts), atol=1e-6)
    np.testing.assert_allclose(
        cached_encode(minilm, texts[::-1], EmbeddingCache(tmp_path)), minilm.encode(texts[::-1]), atol=1e-6
    )


def test_cache_errors(tmp_path: Path) -> None:
    cache = EmbeddingCache(tmp_path / "c")
    with pytest.raises(EncoderError, match="NaN or infinite"):
        cache.put_many("enc", ["a"], np.array([[np.nan, 1.0]], dtype=np.float32))
    with pytest.raises(EncoderError, match=r"shape \[2, dim\]"):
        cache.put_many("enc", ["a", "b"], np.ones((1, 2), dtype=np.float32))
    assert cache.put_many("enc", ["a"], np.ones((1, 2), dtype=np.float32)) == 1
    assert cache.put_many("enc", ["a"], np.ones((1, 2), dtype=np.float32)) == 0  # already cached
    with pytest.raises(EncoderError, match="Two different encoders share a name"):
        cache.put_many("enc", ["b"], np.ones((1, 3), dtype=np.float32))

    impostor = CountingEncoder(HashingTextEncoder(8))
    impostor.name = "enc"  # same name, other dimension
    with pytest.raises(EncoderError, match="holds 2-d vectors under the name 'enc'"):
        cached_encode(impostor, ["a"], cache)

    (cache.encoder_dir("enc") / "index.json").write_text("{broken")
    with pytest.raises(EncoderError, match=r"unreadable.*Delete the folder"):
        EmbeddingCache(tmp_path / "c").count("enc")

    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(EncoderError, match="is a file"):
        EmbeddingCache(f)


def test_cache_missing_shard(tmp_path: Path) -> None:
    enc = HashingTextEncoder(8)
    cache = EmbeddingCache(tmp_path)
    cached_encode(enc, ["a b"], cache)
    for shard in cache.encoder_dir(enc.name).glob("shard-*.safetensors"):
        shard.unlink()
    with pytest.raises(EncoderError, match=r"missing or unreadable.*Delete the folder"):
        EmbeddingCache(tmp_path).get_many(enc.name, ["a b"])


def test_missing_package_gives_install_hint(tiny_st_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    copy = tmp_path / "copy-of-tiny"
    shutil.copytree(tiny_st_dir, copy)  # a folder not loaded yet, so the import is attempted
    monkeypatch.setitem(sys.modules, "sentence_transformers", None)  # makes `import sentence_transformers` fail
    with pytest.raises(ImportError, match=r"'sentence_transformers' is not installed.*pip install -e '\.\[encoders\]'"):
        SentenceTransformerEncoder(copy)


def test_hub_id_is_not_fetched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(EncoderError, match="looks like a Hugging Face Hub id; hub ids are not fetched"):
        load_text_encoder("BAAI/bge-large-en-v1.5")


def test_the_recorded_encoder_name_gives_the_spec_that_rebuilds_it() -> None:
    from frame_retrieval.encoders.loader import spec_of_recorded

    assert spec_of_recorded(None) is None and spec_of_recorded("") is None
    assert spec_of_recorded("minilm:all-MiniLM-L6-v2@e17c05db") is None
    assert spec_of_recorded("hashing:64@abc") == "hashing:64"
    assert spec_of_recorded("mpnet:all-mpnet-base-v2@bca7ae70") == "mpnet"
    with pytest.raises(EncoderError, match=r"not known by name.*--text-encoder /path"):
        spec_of_recorded("st:bge-large-en-v1.5@0123")
