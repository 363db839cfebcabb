from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from frame_retrieval import vocab
from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.probes import (
    ProbeConfig,
    ProbeSet,
    add_objects,
    average_precision,
    build_inputs,
    cache_name,
    cache_status,
    ensure_cache,
    lazy_scores,
    probe_report,
    remove_objects,
)
from frame_retrieval.probes.model import REPORT_FILE, write_json_atomic

torch = pytest.importorskip("torch")
from frame_retrieval.probes import train as T  # noqa: E402

A = vocab.ATTRIBUTES


def random_probes(attrs: list[str], d: int, seed: int = 0, kind: str = "vis", h: tuple[int, int] = (16, 8)) -> ProbeSet:
    rng = np.random.default_rng(seed)
    k = len(attrs)
    p = {
        "W1": rng.normal(size=(k, d, h[0])) / np.sqrt(d),
        "b1": rng.normal(size=(k, h[0])) * 0.1,
        "W2": rng.normal(size=(k, h[0], h[1])) / np.sqrt(h[0]),
        "b2": rng.normal(size=(k, h[1])) * 0.1,
        "W3": rng.normal(size=(k, h[1], 1)),
        "b3": rng.normal(size=(k, 1)) * 0.1,
    }
    return ProbeSet(attributes=attrs, input_kind=kind, params=p)


def toy_problem(n: int = 300, d: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Labels for 3 attributes learnable from X; the rest all-negative (no probe)."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d)).astype(np.float32)
    Y = np.zeros((n, vocab.N_ATTRIBUTES), np.int8)
    Y[:, 0] = X[:, 0] > 0.3
    Y[:, 1] = X[:, 1] + X[:, 2] > 0.5
    Y[:, 2] = X[:, 3] < -0.2
    Y[:, :3][rng.random((n, 3)) < 0.15] = -1
    return X, Y


def make_scene(n: int, d_vis: int = 12, d_text: int = 6, seed: int = 0, prefix: str = "o") -> Scene:
    rng = np.random.default_rng(seed)
    objs = [ObjectNode(object_id=f"{prefix}{i}", asset_id=f"a{i}", category="Chair") for i in range(n)]
    return Scene(
        scene_id="s1",
        objects=objs,
        arrays={
            "visual": rng.normal(size=(n, d_vis)).astype(np.float32),
            "text": rng.normal(size=(n, d_text)).astype(np.float32),
        },
    )


FAST = ProbeConfig(hidden=(16, 8), epochs=3, batch_size=64, seed=3)


# ------------------------------------------------------------------ config and architecture
def test_config_defaults_are_the_papers() -> None:
    c = ProbeConfig()
    assert c.hidden == (256, 128) and c.dropout == (0.3, 0.2)
    assert (c.epochs, c.batch_size, c.lr, c.weight_decay, c.min_positives) == (80, 512, 1e-3, 1e-5, 30)
    assert ProbeConfig.from_dict(c.to_dict()) == c


@pytest.mark.parametrize(
    "kw", [{"hidden": (256,)}, {"dropout": (0.3, 1.0)}, {"epochs": 0}, {"batch_size": -1}, {"lr": 0.0}, {"seed": -1}]
)
def test_config_validation(kw: dict) -> None:
    with pytest.raises(ValueError, match="ProbeConfig"):
        ProbeConfig(**kw)


def test_architecture_shapes_and_default_layer_sizes() -> None:
    X, Y = toy_problem(n=120, d=10)
    Y[:, :3] = np.where(Y[:, :3] == -1, 0, Y[:, :3])
    ps = T.train_probes(X, Y, ProbeConfig(epochs=1, min_positives=5))
    k = len(ps.attributes)
    assert ps.params["W1"].shape == (k, 10, 256)
    assert ps.params["W2"].shape == (k, 256, 128)
    assert ps.params["W3"].shape == (k, 128, 1)
    assert ps.params["b3"].shape == (k, 1)
    assert ps.input_dim == 10


def test_dropout_mask_rate_and_scale() -> None:
    g = torch.Generator().manual_seed(0)
    m = T._dropout_mask((400, 500), 0.3, g).numpy()
    np.testing.assert_allclose(np.unique(m), [0.0, 1 / 0.7], rtol=1e-6)
    assert abs((m == 0).mean() - 0.3) < 0.01


def test_dropout_is_applied_in_training() -> None:
    X, Y = toy_problem()
    a = T.train_probes(X, Y, FAST)
    b = T.train_probes(X, Y, ProbeConfig(hidden=(16, 8), epochs=3, batch_size=64, seed=3, dropout=(0.0, 0.0)))
    assert a.attributes == b.attributes
    assert np.abs(a.params["W1"] - b.params["W1"]).max() > 1e-4


def test_pos_weight_is_n_neg_over_n_pos(monkeypatch: pytest.MonkeyPatch) -> None:
    X, Y = toy_problem()
    seen: list[np.ndarray] = []
    orig = torch.nn.functional.binary_cross_entropy_with_logits

    def spy(*args, **kw):  # type: ignore[no-untyped-def]
        seen.append(kw["pos_weight"].detach().numpy().ravel().copy())
        return orig(*args, **kw)

    monkeypatch.setattr(torch.nn.functional, "binary_cross_entropy_with_logits", spy)
    ps = T.train_probes(X, Y, ProbeConfig(hidden=(16, 8), epochs=1, batch_size=512))
    expected = [((Y[:, A.index(a)] == 0).sum() / (Y[:, A.index(a)] == 1).sum()) for a in ps.attributes]
    np.testing.assert_allclose(seen[0], expected, rtol=1e-6)
    assert ps.counts[A[0]] == {"n_pos": int((Y[:, 0] == 1).sum()), "n_neg": int((Y[:, 0] == 0).sum())}


def test_inclusion_threshold_29_vs_30() -> None:
    n = 200
    Y = np.zeros((n, vocab.N_ATTRIBUTES), np.int8)
    Y[:29, 0] = 1
    Y[:30, 1] = 1
    Y[:100, 2] = -1
    Y[100:130, 2] = 1  # 30 positives among known labels
    Y[:, 3] = -1
    Y[:40, 3] = 1  # 40 positives, no known negative
    elig, counts, skipped = T.eligible_attributes(Y, 30)
    assert A[0] not in elig and "29 positive" in skipped[A[0]]
    assert A[1] in elig and A[2] in elig
    assert A[3] not in elig
    assert counts[A[2]] == {"n_pos": 30, "n_neg": 70}
    X = np.random.default_rng(0).normal(size=(n, 5)).astype(np.float32)
    ps = T.train_probes(X, Y, ProbeConfig(hidden=(8, 4), epochs=1))
    assert ps.attributes == [A[1], A[2]]
    with pytest.raises(ValueError, match="No attribute"):
        T.train_probes(X, np.zeros_like(Y), ProbeConfig(hidden=(8, 4), epochs=1))


def test_unknown_labels_are_masked_out() -> None:
    """Changing the inputs of objects whose label is unknown must not change that probe at all."""
    X, Y = toy_problem()
    Y[:, 1:] = 0
    Y[:, 0] = np.where(np.arange(len(Y)) % 3 == 0, -1, Y[:, 0])
    X2 = X.copy()
    X2[Y[:, 0] == -1] = 100.0  # garbage where unknown
    a = T.train_probes(X, Y, ProbeConfig(hidden=(16, 8), epochs=2, batch_size=64, min_positives=5))
    b = T.train_probes(X2, Y, ProbeConfig(hidden=(16, 8), epochs=2, batch_size=64, min_positives=5))
    assert a.attributes == b.attributes == [A[0]]
    for k in a.params:
        np.testing.assert_allclose(a.params[k], b.params[k], atol=1e-6)


def test_bad_inputs_fail_clearly() -> None:
    X, Y = toy_problem()
    with pytest.raises(ValueError, match="1 \\(positive\\)"):
        T.train_probes(X, np.full_like(Y, 2), FAST)
    with pytest.raises(ValueError, match="NaN"):
        T.train_probes(np.full_like(X, np.nan), Y, FAST)
    with pytest.raises(ValueError, match="Y must be"):
        T.train_probes(X, Y[:, :10], FAST)


# ------------------------------------------------------------------ batched vs independent, numpy vs torch
def test_batched_equals_independent_training() -> None:
    X, Y = toy_problem()
    ps = T.train_probes(X, Y, FAST)
    S = ps.predict(X)
    assert len(ps.attributes) == 3
    for j, a in enumerate(ps.attributes):
        single = T.train_probe_single(X, Y[:, A.index(a)], a, FAST)
        np.testing.assert_allclose(single.params["W1"][0], ps.params["W1"][j], atol=1e-5)
        np.testing.assert_allclose(single.predict(X)[:, 0], S[:, j], atol=1e-5)


def test_probe_of_an_attribute_does_not_depend_on_the_others() -> None:
    X, Y = toy_problem()
    full = T.train_probes(X, Y, FAST)
    Y2 = Y.copy()
    Y2[:, 1:3] = 0  # only the first attribute left
    alone = T.train_probes(X, Y2, FAST)
    np.testing.assert_allclose(alone.predict(X)[:, 0], full.predict(X)[:, 0], atol=1e-5)


def test_numpy_inference_equals_torch() -> None:
    X, Y = toy_problem()
    ps = T.train_probes(X, Y, FAST)
    np.testing.assert_allclose(ps.predict(X), T.torch_predict(ps, X), atol=1e-6)
    sub = ps.predict(X, attributes=[ps.attributes[2], ps.attributes[0]])
    np.testing.assert_allclose(sub, ps.predict(X)[:, [2, 0]], atol=1e-6)


def test_query_path_imports_no_torch() -> None:
    code = "import sys, frame_retrieval.probes, frame_retrieval.retrieval, frame_retrieval.probes.cache; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


# ------------------------------------------------------------------ persistence
def test_save_load_round_trip_and_hash(tmp_path: Path) -> None:
    ps = random_probes([A[0], A[5], A[40]], d=7)
    ps.counts = {a: {"n_pos": 40, "n_neg": 60} for a in ps.attributes}
    ps.encoders = {"visual": "sim-siglip"}
    ps.save(tmp_path / "p")
    assert (tmp_path / "p" / "probes.safetensors").is_file()
    m = json.loads((tmp_path / "p" / "manifest.json").read_text())
    assert m["vocabulary"] == list(A) and m["input_dim"] == 7 and m["config"]["epochs"] == 80
    assert m["counts"][A[0]] == {"n_pos": 40, "n_neg": 60} and m["hash"] == ps.hash
    back = ProbeSet.load(tmp_path / "p")
    assert back.hash == ps.hash and back.attributes == ps.attributes and back.encoders == ps.encoders
    X = np.random.default_rng(1).normal(size=(5, 7)).astype(np.float32)
    np.testing.assert_array_equal(back.predict(X), ps.predict(X))
    other = random_probes([A[0], A[5], A[40]], d=7, seed=1)
    assert other.hash != ps.hash


def test_load_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ProbeSet.load(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"manifest\.json is missing"):
        ProbeSet.load(tmp_path / "empty")
    ps = random_probes([A[0]], d=4)
    ps.save(tmp_path / "p")
    mpath = tmp_path / "p" / "manifest.json"
    m = json.loads(mpath.read_text())
    m["input_kind"] = "vt"
    mpath.write_text(json.dumps(m))
    with pytest.raises(ValueError, match="do not match their manifest hash"):
        ProbeSet.load(tmp_path / "p")


def test_predict_checks_input_dim() -> None:
    ps = random_probes([A[0]], d=4)
    with pytest.raises(ValueError, match=r"\[n, 4\]"):
        ps.predict(np.zeros((3, 5), np.float32))


# ------------------------------------------------------------------ inputs
def test_build_inputs_kinds() -> None:
    s = make_scene(4)
    np.testing.assert_array_equal(build_inputs(s, "vis"), s.arrays["visual"])
    vt = build_inputs(s, "vt")
    assert vt.shape == (4, 18)
    np.testing.assert_allclose(np.linalg.norm(vt[:, :12], axis=1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(vt[:, 12:], axis=1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(build_inputs(s, "t"), axis=1), 1.0, rtol=1e-5)
    del s.arrays["visual"]
    with pytest.raises(KeyError, match="needs array"):
        build_inputs(s, "vis")
    with pytest.raises(ValueError, match="Unknown probe input kind"):
        build_inputs(s, "xyz")


# ------------------------------------------------------------------ report
def test_average_precision_matches_sklearn_with_ties() -> None:
    from sklearn.metrics import average_precision_score

    rng = np.random.default_rng(0)
    for _ in range(20):
        y = rng.random(60) < 0.3
        s = rng.integers(0, 6, size=60) / 5.0  # many ties
        if y.any():
            assert average_precision(y, s) == pytest.approx(average_precision_score(y, s), abs=1e-12)
    assert average_precision([1, 0, 1, 0], [0.9, 0.8, 0.7, 0.1]) == pytest.approx((1 + 2 / 3) / 2)
    assert average_precision([1, 0], [0.5, 0.5]) == pytest.approx(0.5)
    assert np.isnan(average_precision([0, 0], [0.1, 0.2]))


def test_probe_report_groups_and_paper_figures() -> None:
    attrs = [A[0], A[1], A[19], A[36]]  # cat_chair, cat_table, super_storage_furniture, mat_metal
    ps = random_probes(attrs, d=6)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(80, 6)).astype(np.float32)
    Y = (rng.random((80, vocab.N_ATTRIBUTES)) < 0.3).astype(np.int8)
    Y[:10, 36] = -1
    rep = probe_report(ps, X, Y)
    S = ps.predict(X)
    assert rep["attributes"]["mat_metal"]["ap"] == pytest.approx(
        average_precision(Y[10:, 36] == 1, S[10:, 3]), abs=1e-6
    )
    assert rep["attributes"]["mat_metal"]["n_pos_val"] == int((Y[:, 36] == 1).sum())
    assert rep["attributes"]["cat_chair"]["paper_ap"] == 0.991
    cat = [rep["attributes"][a]["ap"] for a in attrs[:3]]
    assert rep["groups"]["Category"]["ap"] == pytest.approx(np.mean(cat))
    assert rep["groups"]["Category"]["paper_ap"] == 0.909
    assert rep["families"]["fine_category"]["paper_ap"] == pytest.approx(0.883, abs=1e-3)
    assert rep["groups"]["Size"]["ap"] is None and rep["groups"]["Size"]["n_attributes"] == 0


def test_cli_probes_report(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from frame_retrieval.cli.main import app

    ps = random_probes([A[0], A[36]], d=6)
    ps.save(tmp_path)
    rng = np.random.default_rng(0)
    rep = probe_report(ps, rng.normal(size=(30, 6)), (rng.random((30, 47)) < 0.4).astype(np.int8))
    write_json_atomic(tmp_path / REPORT_FILE, rep)
    r = CliRunner().invoke(app, ["probes", "report", "--probes", str(tmp_path), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["attributes"]["cat_chair"]["paper_ap"] == 0.991
    r = CliRunner().invoke(app, ["probes", "report", "--probes", str(tmp_path)])
    assert r.exit_code == 0 and "mat_metal" in r.stdout and "Material" in r.stdout
    r = CliRunner().invoke(app, ["probes", "report", "--probes", str(tmp_path / "x")])
    assert r.exit_code != 0 and "not a probe directory" in r.output


# ------------------------------------------------------------------ score cache
def test_cache_is_keyed_by_probe_hash_and_stale_is_recomputed() -> None:
    s = make_scene(10)
    p1 = random_probes([A[0], A[1]], d=12, seed=1)
    p2 = random_probes([A[0], A[1]], d=12, seed=2)
    S1 = ensure_cache(s, p1)
    assert cache_name(p1) in s.arrays and s.meta["caches"][cache_name(p1)]["attributes"] == [A[0], A[1]]
    assert cache_status(s, p2) == "missing"
    S2 = ensure_cache(s, p2)
    assert not np.allclose(S1, S2)
    np.testing.assert_allclose(S2, p2.predict(s.arrays["visual"]))
    # corrupt p1's cache meta (other columns): must be recomputed, not used
    s.arrays[cache_name(p1)] = np.zeros_like(S1)
    s.meta["caches"][cache_name(p1)]["attributes"] = [A[1], A[0]]
    assert cache_status(s, p1) == "stale"
    np.testing.assert_allclose(ensure_cache(s, p1), S1)
    assert cache_status(s, p1) == "valid"


def test_incremental_update_equals_full_recompute(monkeypatch: pytest.MonkeyPatch) -> None:
    p = random_probes([A[0], A[3], A[40]], d=18, kind="vt")
    s = make_scene(8)
    ensure_cache(s, p)
    new = make_scene(3, seed=5, prefix="n")
    calls: list[int] = []
    orig = ProbeSet.predict

    def counting(self, X, attributes=None):  # type: ignore[no-untyped-def]
        calls.append(len(X))
        return orig(self, X, attributes)

    monkeypatch.setattr(ProbeSet, "predict", counting)
    add_objects(s, new.objects, new.arrays, probes=[p])
    assert calls == [3]  # only the new objects were scored
    remove_objects(s, ["o2", "n1"])
    assert cache_status(s, p) == "valid"
    fresh = Scene(
        scene_id="f", objects=list(s.objects), arrays={k: v for k, v in s.arrays.items() if not k.startswith("cache.")}
    )
    calls.clear()
    np.testing.assert_allclose(s.arrays[cache_name(p)], ensure_cache(fresh, p), atol=1e-6)
    assert calls == [len(s.objects)]


def test_outdated_cache_scores_only_new_objects(monkeypatch: pytest.MonkeyPatch) -> None:
    """Objects added without the cache helper (rows filled by hand): ensure_cache scores just those."""
    p = random_probes([A[0]], d=12)
    s = make_scene(6)
    ensure_cache(s, p)
    new = make_scene(2, seed=9, prefix="n")
    s.add_objects(new.objects, {**new.arrays, cache_name(p): np.full((2, 1), -1.0, np.float32)})
    assert cache_status(s, p) == "outdated"
    S = ensure_cache(s, p)
    np.testing.assert_allclose(S, p.predict(s.arrays["visual"]), atol=1e-6)


def test_lazy_equals_eager() -> None:
    p = random_probes([A[0], A[3], A[40], A[45]], d=12)
    s = make_scene(9)
    eager = ensure_cache(s, p)
    lazy = lazy_scores(s, p, [A[40], A[0]])
    np.testing.assert_allclose(lazy, eager[:, [2, 0]], atol=1e-6)
