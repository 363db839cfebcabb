"""Malformed inputs at every boundary (store files, probe folders, imported JSON and pickles, CLI arguments, HTTP
bodies): each gets a non-zero exit code or a 4xx status with a message that names the problem, never a traceback,
and leaves an existing memory and probe folder byte-identical (every file hashed before and after).

The memory (2 scenes, a 6-d "visual" array) and the probes (random numpy weights) are tiny and built in the test;
the pickles that ask for huge allocations are refused by the limits before anything is allocated, and the gzip
bomb uses a lowered limit, so the suite stays fast.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import pickle
import shutil
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests._fixtures import random_probe_set
from tests._import_fixtures import edit_glb_json
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.limits import InputLimits, LimitSettingError, json_depth
from frame_retrieval.memory.db import open_reader
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.probes import ProbeSet

ENC = "hashing:64"
D_VIS = 6
ATTRS = ["cat_table", "cat_chair", "mat_wood", "mat_metal"]


# ---------------------------------------------------------------------------------------------- fixtures
def _probes() -> ProbeSet:
    return random_probe_set(ATTRS, D_VIS)


def _scene(scene_id: str, n: int, seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    cats = ["Table", "Chair", "Cabinet"]
    return Scene(
        scene_id=scene_id,
        objects=[
            ObjectNode(object_id=f"o{i}", asset_id=f"a{i}", category=cats[i % 3], room="r0",
                       center=(float(i), 0.0, 0.5), size=(1.0, 1.0, 1.0), caption=f"a {cats[i % 3].lower()}")
            for i in range(n)
        ],
        arrays={"visual": rng.normal(size=(n, D_VIS)).astype(np.float32)},
        rooms=[Room("r0", "living_room")],
    )


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("bad-inputs-base")
    _probes().save(root / "probes")
    store = MemoryStore.create(root / "mem", {"source": "test"})
    store.save_many([_scene("house_000", 5, 1), _scene("house_001", 3, 2)])
    return root


@pytest.fixture
def env(base: Path, tmp_path: Path) -> dict[str, Path]:
    """Fresh copies of the memory and probes, and a folder for the bad inputs (all hashed by the tests)."""
    shutil.copytree(base / "mem", tmp_path / "mem")
    shutil.copytree(base / "probes", tmp_path / "probes")
    (tmp_path / "bad").mkdir()
    return {"mem": tmp_path / "mem", "probes": tmp_path / "probes", "bad": tmp_path / "bad", "tmp": tmp_path}


def tree_hash(root: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``root`` (folders listed as ``"dir"``), or {} when absent."""
    if not root.exists():
        return {}
    if root.is_file():
        return {".": hashlib.sha256(root.read_bytes()).hexdigest()}
    out = {}
    for p in sorted(root.rglob("*")):
        out[str(p.relative_to(root))] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _snapshot(env: dict[str, Path]) -> dict[str, dict[str, str]]:
    return {k: tree_hash(env[k]) for k in ("mem", "probes", "bad")}


def _run(args: list[str], env_vars: dict[str, str] | None = None) -> Any:
    return CliRunner().invoke(app, args, env=env_vars)


def _assert_refused(r: Any, words: list[str], code: int = 2) -> None:
    out = r.output
    assert r.exit_code == code, f"exit {r.exit_code}, output:\n{out}\nexception: {r.exception!r}"
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in out
    assert sum(line.startswith("Error:") for line in out.splitlines()) == 1, out
    for w in words:
        assert w in out, f"{w!r} not in:\n{out}"


# ---------------------------------------------------------------------------------------------- builders
def _copy_mem(env: dict[str, Path]) -> Path:
    m = env["bad"] / "mem"
    shutil.copytree(env["mem"], m)
    return m


def _mem_edit(edit: Callable[[Path], Any]) -> Callable[[dict[str, Path]], Path]:
    def build(env: dict[str, Path]) -> Path:
        m = _copy_mem(env)
        edit(m)
        return m

    return build


def _json_edit(rel: str, change: Callable[[Any], Any]) -> Callable[[Path], None]:
    def edit(m: Path) -> None:
        p = m / rel
        p.write_text(json.dumps(change(json.loads(p.read_text()))))

    return edit


def _set(doc: Any, path: list[Any], value: Any) -> Any:
    d = doc
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return doc


def _raw(rel: str, data: bytes) -> Callable[[Path], None]:
    def edit(m: Path) -> None:
        (m / rel).write_bytes(data)

    return edit


def _to_dir(rel: str) -> Callable[[Path], None]:
    def edit(m: Path) -> None:
        (m / rel).unlink()
        (m / rel).mkdir()

    return edit


def _truncate(rel: str, keep: int) -> Callable[[Path], None]:
    def edit(m: Path) -> None:
        p = m / rel
        p.write_bytes(p.read_bytes()[:keep])

    return edit


S0 = "scenes/house_000.json"
DEEP = b"[" * 100_000 + b"]" * 100_000

# memory folder mutations -> words of the message (the command: `frame probes cache`, which writes on success)
STORE_CASES: dict[str, tuple[Callable[[dict[str, Path]], Path], list[str]]] = {
    "memory.json is a folder": (_mem_edit(_to_dir("memory.json")), ["memory.json", "is a folder, not a file"]),
    "memory.json not UTF-8": (_mem_edit(_raw("memory.json", b'{"format": "\xff\xfe"}')), ["not UTF-8", "0xff"]),
    "memory.json not JSON": (_mem_edit(_raw("memory.json", b"{format: frame")), ["memory.json", "not valid JSON"]),
    "memory.json 100k deep": (_mem_edit(_raw("memory.json", DEEP)), ["nested too deep (100,000 levels", "FRAME_MAX_JSON_DEPTH=N"]),
    "memory.json a list": (_mem_edit(_raw("memory.json", b"[]")), ["memory index must be a JSON object"]),
    "index meta a string": (_mem_edit(_json_edit("memory.json", lambda d: _set(d, ["meta"], "x"))),
                            ["meta", "must be a JSON object"]),
    "index scenes a string": (_mem_edit(_json_edit("memory.json", lambda d: _set(d, ["scenes"], "house_000"))),
                              ["scenes", "must be a list"]),
    "index n_objects a string": (_mem_edit(_json_edit("memory.json", lambda d: _set(d, ["scenes", 0, "n_objects"], "5"))),
                                 ["scenes[0].n_objects", "non-negative integer"]),
    "index sha256 a number": (_mem_edit(_json_edit("memory.json", lambda d: _set(d, ["scenes", 0, "sha256"], 7))),
                              ["scenes[0].sha256", "sha256 hex string"]),
    "memory root is a file": (lambda env: _raw_file(env, "mem.json", b"{}"), ["is a file, not a memory root"]),
    "memory root missing": (lambda env: env["bad"] / "nowhere", ["does not exist"]),
    "scene JSON not UTF-8": (_mem_edit(_raw(S0, b"\x80abc")), ["house_000.json", "not UTF-8"]),
    "scene JSON is a folder": (_mem_edit(_to_dir(S0)), ["house_000.json", "is a folder"]),
    "scene JSON deep meta": (_mem_edit(_json_edit(S0, lambda d: _set(d, ["meta"], json.loads("[" * 200 + "]" * 200)))),
                             ["nested too deep (201 levels"]),
    "scene objects a string": (_mem_edit(_json_edit(S0, lambda d: _set(d, ["objects"], "o0"))),
                               ["objects", "must be a list"]),
    "scene array manifest a string": (_mem_edit(_json_edit(S0, lambda d: _set(d, ["arrays"], "visual"))),
                                      ["arrays", "must be a JSON object name -> {shape, dtype}"]),
    "manifest shape a string": (_mem_edit(_json_edit(S0, lambda d: _set(d, ["arrays", "visual", "shape"], "5x6"))),
                                ["shape", "list of non-negative integers"]),
    "object labels a list": (_mem_edit(_json_edit(S0, lambda d: _set(d, ["objects", 0, "labels"], ["mat_wood"]))),
                             ["labels", "must be a JSON object attribute -> true/false"]),
    "centre 10**400": (_mem_edit(lambda m: (m / S0).write_text((m / S0).read_text().replace(
        '"center": [0.0, 0.0, 0.5]', '"center": [1' + "0" * 400 + ', 0.0, 0.5]'))),
        ["center", "401-digit integer", "out-of-range"]),
    "scene safetensors truncated": (_mem_edit(_truncate("scenes/house_000.safetensors", 40)),
                                    ["house_000.safetensors", "does not match arrays_sha256"]),
    "scene safetensors missing": (_mem_edit(lambda m: (m / "scenes/house_000.safetensors").unlink()),
                                  ["arrays file missing"]),
}


def _raw_file(env: dict[str, Path], name: str, data: bytes) -> Path:
    p = env["bad"] / name
    p.write_bytes(data)
    return p


@pytest.mark.parametrize("case", list(STORE_CASES))
def test_broken_memory_is_refused_and_nothing_changes(env: dict[str, Path], case: str) -> None:
    build, words = STORE_CASES[case]
    mem = build(env)
    before = _snapshot(env)
    r = _run(["probes", "cache", "--memory", str(mem), "--probes", str(env["probes"])])
    _assert_refused(r, words)
    assert _snapshot(env) == before


# ---------------------------------------------------------------------------------------------- probe folders
def _probes_edit(edit: Callable[[Path], None]) -> Callable[[dict[str, Path]], Path]:
    def build(env: dict[str, Path]) -> Path:
        p = env["bad"] / "probes"
        shutil.copytree(env["probes"], p)
        edit(p)
        return p

    return build


def _non_finite(value: float) -> Callable[[Path], None]:
    """Weights with one NaN/inf and a manifest whose hash matches them (as a careless tool would write)."""

    def edit(p: Path) -> None:
        from safetensors.numpy import save_file

        ps = _probes()
        ps.params["W2"][0, 0, 0] = value
        manifest = ps.manifest()
        manifest["hash"] = ps.hash  # consistent: only the finiteness check can catch it
        save_file(dict(ps.params), str(p / "probes.safetensors"), metadata={"format": "frame-probes"})
        (p / "manifest.json").write_text(json.dumps(manifest))

    return edit


M = "manifest.json"
W = "probes.safetensors"
PROBE_CASES: dict[str, tuple[Callable[[dict[str, Path]], Path], list[str]]] = {
    "probes folder is a file": (lambda env: _raw_file(env, "probes.bin", b"x"), ["is a file, not a probe directory"]),
    "probes folder missing": (lambda env: env["bad"] / "none", ["does not exist"]),
    "weights truncated": (_probes_edit(_truncate(W, 100)), ["probes.safetensors", "not a readable safetensors file"]),
    "weights random bytes": (_probes_edit(_raw(W, bytes(np.random.default_rng(1).integers(0, 256, 4096, np.uint8)))),
                             ["not a readable safetensors file"]),
    "weights empty": (_probes_edit(_raw(W, b"")), ["not a readable safetensors file"]),
    "weights a folder": (_probes_edit(_to_dir(W)), ["weights file is a folder"]),
    "NaN weight, consistent hash": (_probes_edit(_non_finite(float("nan"))), ["W2", "NaN/inf", "retrain"]),
    "+inf weight, consistent hash": (_probes_edit(_non_finite(float("inf"))), ["W2", "NaN/inf"]),
    "manifest not UTF-8": (_probes_edit(_raw(M, b'{"format": "frame-probes\xe9"}')), ["manifest", "not UTF-8"]),
    "manifest not JSON": (_probes_edit(_raw(M, b"{")), ["not valid JSON"]),
    "manifest 100k deep": (_probes_edit(_raw(M, DEEP)), ["nested too deep (100,000 levels"]),
    "manifest a folder": (_probes_edit(_to_dir(M)), ["probe manifest is a folder"]),
    "manifest counts a string": (_probes_edit(_json_edit(M, lambda d: _set(d, ["counts"], "many"))),
                                 ["field 'counts' must be", "n_pos"]),
    "manifest attributes a string": (_probes_edit(_json_edit(M, lambda d: _set(d, ["attributes"], "cat_table"))),
                                     ["field 'attributes' must be a list"]),
    "manifest input_dim a string": (_probes_edit(_json_edit(M, lambda d: _set(d, ["input_dim"], "6"))),
                                    ["field 'input_dim' must be a positive integer"]),
    "manifest config a list": (_probes_edit(_json_edit(M, lambda d: _set(d, ["config"], [1]))),
                               ["field 'config' must be a JSON object"]),
    "manifest skipped a list": (_probes_edit(_json_edit(M, lambda d: _set(d, ["skipped"], ["mat_leather"]))),
                                ["field 'skipped' must be"]),
    "manifest without hash": (_probes_edit(_json_edit(M, lambda d: {k: v for k, v in d.items() if k != "hash"})),
                              ["lacks field(s) ['hash']"]),
    "manifest unknown config key": (_probes_edit(_json_edit(M, lambda d: _set(d, ["config", "epoch"], 3))),
                                    ["Unknown ProbeConfig field(s) ['epoch']"]),
}


@pytest.mark.parametrize("case", list(PROBE_CASES))
def test_broken_probes_are_refused_and_nothing_changes(env: dict[str, Path], case: str) -> None:
    build, words = PROBE_CASES[case]
    probes = build(env)
    before = _snapshot(env)
    r = _run(["probes", "cache", "--memory", str(env["mem"]), "--probes", str(probes)])
    _assert_refused(r, words)
    assert _snapshot(env) == before


def test_probes_with_non_finite_weights_are_not_saved(tmp_path: Path) -> None:
    ps = _probes()
    ps.params["W1"][0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN/inf weights in \\['W1'\\]"):
        ps.save(tmp_path / "p")
    assert not (tmp_path / "p").exists()


# ---------------------------------------------------------------------------------------------- other files read
def _protocol_dir(env: dict[str, Path], protocol_json: bytes) -> Path:
    from frame_retrieval.protocol.model import PROTOCOL_FILES

    d = env["bad"] / "protocol"
    d.mkdir()
    for f in PROTOCOL_FILES:
        (d / f).write_text("{}")
    (d / "protocol.json").write_bytes(protocol_json)
    return d


def _report_probes(env: dict[str, Path], report: bytes) -> Path:
    p = env["bad"] / "probes"
    shutil.copytree(env["probes"], p)
    (p / "report.json").write_bytes(report)
    return p


def _hssd(env: dict[str, Path], captions: bytes, scene: bytes) -> list[str]:
    scenes = env["bad"] / "scenes"
    scenes.mkdir()
    (scenes / "101.json").write_bytes(scene)
    caps = _raw_file(env, "captions.json", captions)
    return ["import", "hssd-mini", "--scenes", str(scenes), "--captions", str(caps), "--out", str(env["mem"]),
            "--force", "--text-encoder", ENC]


OTHER_CASES: dict[str, tuple[Callable[[dict[str, Path]], list[str]], list[str]]] = {
    "protocol path is a file": (lambda env: ["protocol", "stats", "--protocol", str(_raw_file(env, "p.json", b"{}"))],
                                ["is a file, not a protocol directory"]),
    "protocol.json not UTF-8": (lambda env: ["protocol", "stats", "--protocol", str(_protocol_dir(env, b"\xfe{}"))],
                                ["protocol.json: not UTF-8 text", "0xfe"]),
    "protocol.json 100k deep": (lambda env: ["protocol", "stats", "--protocol", str(_protocol_dir(env, DEEP))],
                                ["nested too deep (100,000 levels"]),
    "probes train on a file as protocol": (
        lambda env: ["probes", "train", "--protocol", str(_raw_file(env, "p.json", b"{}")), "--out", str(env["bad"] / "o")],
        ["is a file, not a protocol directory"]),
    "report.json not UTF-8": (lambda env: ["probes", "report", "--probes", str(_report_probes(env, b"\xff"))],
                              ["validation report is not UTF-8"]),
    "report.json a list": (lambda env: ["probes", "report", "--probes", str(_report_probes(env, b"[]"))],
                           ["must hold a JSON object; got list"]),
    "hssd-mini captions not UTF-8": (lambda env: _hssd(env, b'{"a": "ch\xe4ir"}', b'{"detections": []}'),
                                     ["captions file is not UTF-8"]),
    "hssd-mini scene 100k deep": (lambda env: _hssd(env, b"{}", DEEP), ["hssd-mini scene file", "nested too deep"]),
    "decompose --file not UTF-8": (lambda env: ["decompose", "--file", str(_raw_file(env, "q.txt", b"a ch\xe4ir"))],
                                   ["is not UTF-8 text", "0xe4"]),
}


@pytest.mark.parametrize("case", list(OTHER_CASES))
def test_other_unreadable_files_are_refused(env: dict[str, Path], case: str) -> None:
    args, words = OTHER_CASES[case]
    cli = args(env)
    before = _snapshot(env)
    _assert_refused(_run(cli), words)
    assert _snapshot(env) == before


# ---------------------------------------------------------------------------------------------- frame import json
def _good_doc() -> dict[str, Any]:
    return {"scenes": [{"scene_id": "flat", "objects": [
        {"object_id": "t", "category": "table", "center": [0, 0, 0.4], "size": [1.2, 0.8, 0.75], "caption": "a table"}]}]}


def _doc_file(env: dict[str, Path], change: Callable[[dict[str, Any]], Any], name: str = "s.json") -> Path:
    return _raw_file(env, name, json.dumps(change(_good_doc())).encode())


_OBJ = ["scenes", 0, "objects", 0]
JSON_CASES: dict[str, tuple[Callable[[dict[str, Path]], Path], list[str], list[str]]] = {
    # name: (build the --file, words, extra CLI args)
    "100k-deep nesting": (lambda env: _raw_file(env, "s.json", DEEP), ["nested too deep (100,000 levels", "--max-json-depth"], []),
    "deep extra over a lowered limit": (
        lambda env: _doc_file(env, lambda d: _set(d, [*_OBJ, "extra"], {"a": {"b": {"c": 1}}})),
        ["(8 levels, over the limit of 5"], ["--max-json-depth", "5"]),
    "centre 10**400": (lambda env: _raw_file(env, "s.json", json.dumps(_good_doc()).replace(
        '"center": [0, 0, 0.4]', '"center": [1' + "0" * 400 + ', 0, 0.4]').encode()),
        ["object_id 't').center", "401-digit integer"], []),
    "size -10**400": (lambda env: _raw_file(env, "s.json", json.dumps(_good_doc()).replace(
        '"size": [1.2, 0.8, 0.75]', '"size": [-1' + "0" * 400 + ', 0.8, 0.75]').encode()),
        ["object_id 't').size", "out-of-range"], []),
    "centre 1e400 (inf)": (lambda env: _raw_file(env, "s.json", json.dumps(_good_doc()).replace(
        '"center": [0, 0, 0.4]', '"center": [1e400, 0, 0.4]').encode()), ["center", "non-finite"], []),
    "visual with 10**400": (lambda env: _raw_file(env, "s.json", json.dumps(
        _set(_good_doc(), [*_OBJ, "visual"], [0.5, 7])).replace("7]", "1" + "0" * 400 + "]").encode()),
        ["visual", "finite numbers"], []),
    "not UTF-8": (lambda env: _raw_file(env, "s.json", b'{"scenes": ["\xff"]}'), ["not UTF-8 text", "0xff"], []),
    "UTF-16 file": (lambda env: _raw_file(env, "s.json", json.dumps(_good_doc()).encode("utf-16")),
                    ["not UTF-8", "save the file as UTF-8"], []),
    "objects a string": (lambda env: _doc_file(env, lambda d: _set(d, ["scenes", 0, "objects"], "t")),
                         ["objects: must be a list of object dicts, got str"], []),
    "objects a dict": (lambda env: _doc_file(env, lambda d: _set(d, ["scenes", 0, "objects"], {"t": {}})),
                       ["must be a list of object dicts, got dict"], []),
    "scenes a dict": (lambda env: _doc_file(env, lambda d: _set(d, ["scenes"], {"flat": {}})),
                      ["scenes: must be a list of scene objects"], []),
    "top level a list": (lambda env: _raw_file(env, "s.json", b"[1, 2]"), ["must be a JSON object, got list"], []),
    "syntax error": (lambda env: _raw_file(env, "s.json", b'{"scenes": [}'), ["not valid JSON", "line 1"], []),
    "empty file": (lambda env: _raw_file(env, "s.json", b""), ["not valid JSON"], []),
    "NaN constant": (lambda env: _raw_file(env, "s.json", json.dumps(_good_doc()).replace("0.4", "NaN").encode()),
                     ["NaN"], []),
    "no objects at all": (lambda env: _doc_file(env, lambda d: _set(d, ["scenes", 0, "objects"], [])),
                          ["hold no objects", "nothing to import"], []),
    "too many objects for a lowered limit": (
        lambda env: _doc_file(env, lambda d: _set(d, ["scenes", 0, "objects"], d["scenes"][0]["objects"] * 3)),
        ["lists too many objects", "FRAME_MAX_ELEMENTS"], ["--max-elements", "2"]),
    "file over a lowered size limit": (lambda env: _doc_file(env, lambda d: d), ["too large", "FRAME_MAX_INPUT_BYTES"],
                                       ["--max-input-bytes", "10"]),
    "file is missing": (lambda env: env["bad"] / "nope.json", ["does not exist"], []),
    "folder without json files": (lambda env: env["bad"], ["No *.json files"], []),
    "jsonl with a bad line": (lambda env: _raw_file(env, "s.jsonl", b'{"scene_id": "a", "objects": []}\n{oops\n'),
                              ["line 2", "not valid JSON"], []),
    "bad --max-json-depth": (lambda env: _doc_file(env, lambda d: d), ["--max-json-depth", "positive integer"],
                             ["--max-json-depth", "0"]),
}


@pytest.mark.parametrize("mode", ["--force", "--append"])
@pytest.mark.parametrize("case", list(JSON_CASES))
def test_bad_json_import_is_refused_and_the_memory_is_untouched(env: dict[str, Path], case: str, mode: str) -> None:
    build, words, extra = JSON_CASES[case]
    src = build(env)
    before = _snapshot(env)
    r = _run(["import", "json", "--file", str(src), "--out", str(env["mem"]), mode, "--text-encoder", ENC, *extra])
    _assert_refused(r, words)
    assert _snapshot(env) == before


def test_bad_limit_variable_is_refused(env: dict[str, Path]) -> None:
    src = _doc_file(env, lambda d: d)
    before = _snapshot(env)
    r = _run(["import", "json", "--file", str(src), "--out", str(env["mem"]), "--force", "--text-encoder", ENC],
             env_vars={"FRAME_MAX_JSON_DEPTH": "deep"})
    _assert_refused(r, ["FRAME_MAX_JSON_DEPTH='deep'", "positive integer"])
    assert _snapshot(env) == before


def test_bad_limit_variable_on_a_command_that_reads_stored_files(env: dict[str, Path]) -> None:
    before = _snapshot(env)
    r = _run(["probes", "cache", "--memory", str(env["mem"]), "--probes", str(env["probes"])],
             env_vars={"FRAME_MAX_JSON_DEPTH": "0"})
    _assert_refused(r, ["FRAME_MAX_JSON_DEPTH='0'", "positive integer", "unset it"])
    assert _snapshot(env) == before


# ---------------------------------------------------------------------------------------------- conceptgraphs
def _reduce(func: Any, *args: Any) -> Any:
    """An object that pickles as ``func(*args)`` (a REDUCE opcode)."""

    class R:
        def __reduce__(self) -> Any:
            return (func, args)

    return R()


def _pkl(env: dict[str, Path], obj: Any, gz: bool = True, protocol: int = 4) -> Path:
    data = pickle.dumps(obj, protocol=protocol)
    return _raw_file(env, "map.pkl.gz" if gz else "map.pkl", gzip.compress(data) if gz else data)


def _corners() -> np.ndarray:
    return np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)


def _one_object(**extra: Any) -> dict[str, Any]:
    return {"class_name": ["chair"], "bbox_np": _corners(), **extra}


def _recon() -> Any:
    from numpy._core import multiarray

    return multiarray._reconstruct


def _range_list_pickle(env: dict[str, Path]) -> Path:
    p = _pkl(env, {"objects": _reduce(list, range(3 * 10**7))}, gz=False)
    assert p.stat().st_size < 100  # the 74-byte pickle of the issue
    return p


def _bytearray8(env: dict[str, Path]) -> Path:
    return _raw_file(env, "map.pkl", b"\x80\x05\x96" + struct.pack("<Q", 100 * 10**9) + b"xx.")


def _gzip_bomb(env: dict[str, Path]) -> Path:
    payload = pickle.dumps({"objects": [_one_object()], "pad": bytes(3_000_000)}, protocol=4)
    return _raw_file(env, "map.pkl.gz", gzip.compress(payload))


def _os_system(env: dict[str, Path]) -> Path:
    return _pkl(env, {"objects": [_reduce(os.system, "true")]})


CG_CASES: dict[str, tuple[Callable[[dict[str, Path]], Path], list[str], list[str], dict[str, str] | None]] = {
    "list(range(3*10**7)) in 74 bytes": (_range_list_pickle, ["builtins.list", "30,000,000", "FRAME_MAX_ELEMENTS"],
                                         [], None),
    "set(range(...)) over a lowered limit": (
        lambda env: _pkl(env, {"objects": [_one_object(s=_reduce(set, range(1000)))]}), ["builtins.set", "limit of 10"],
        ["--max-elements", "10"], None),
    "bytearray(100 GB)": (lambda env: _pkl(env, {"objects": _reduce(bytearray, 100 * 10**9)}),
                          ["builtins.bytearray", "100,000,000,000", "FRAME_MAX_ARRAY_BYTES"], [], None),
    "bytes(100 GB)": (lambda env: _pkl(env, {"objects": _reduce(bytes, 100 * 10**9)}), ["builtins.bytes"], [], None),
    "BYTEARRAY8 opcode claiming 100 GB": (_bytearray8, ["BYTEARRAY8 claims 100,000,000,000 bytes"], [], None),
    "ndarray(8 TB)": (lambda env: _pkl(env, {"objects": _reduce(np.ndarray, (10**12,), "f8")}),
                      ["numpy.ndarray", "8,000,000,000,000", "--max-array-bytes"], [], None),
    "_reconstruct 8 TB": (lambda env: _pkl(env, {"objects": _reduce(_recon(), np.ndarray, (10**12,), "f8")}),
                          ["numpy to allocate an array", "8,000,000,000,000"], [], None),
    "array state of 8 TB (object dtype)": (
        lambda env: _raw_file(env, "map.pkl", _object_array_state_pickle()), ["numpy to fill an array"], [], None),
    "gzip expanding past a lowered limit": (_gzip_bomb, ["expands to more than 1,000,000 bytes", "--max-input-bytes"],
                                            ["--max-input-bytes", "1000000"], None),
    "gzip bomb, limit from the environment": (_gzip_bomb, ["expands to more than 1,000,000 bytes"], [],
                                              {"FRAME_MAX_INPUT_BYTES": "1000000"}),
    "truncated gzip": (lambda env: _raw_file(env, "map.pkl.gz", gzip.compress(pickle.dumps({"objects": []}))[:-12]),
                       ["not a readable gzip stream"], [], None),
    "random bytes": (lambda env: _raw_file(env, "map.pkl", bytes(range(256)) * 4), ["not a readable pickle"], [], None),
    "os.system": (_os_system, ["refusing to load", "system"], [], None),
    "_codecs.encode with zlib": (lambda env: _pkl(env, {"objects": _reduce(__import__("_codecs").encode, b"x" * 10, "zlib")}),
                                 ["refusing _codecs.encode", "zlib"], [], None),
    "objects a string": (lambda env: _pkl(env, {"objects": "chairs"}), ["no 'objects' list ('objects' is a str"], [],
                         None),
    "objects a dict": (lambda env: _pkl(env, {"objects": {"0": _one_object()}}), ["'objects' is a dict, not a list"], [],
                       None),
    "no objects key": (lambda env: _pkl(env, {"things": []}), ["has no 'objects' key", "things"], [], None),
    "a list of ints": (lambda env: _pkl(env, list(range(5))), ["no object could be imported", "not a dict: 5"], [], None),
    "empty objects": (lambda env: _pkl(env, {"objects": []}), ["no object could be imported", "the list is empty"], [],
                      None),
    "objects without geometry": (lambda env: _pkl(env, {"objects": [{"class_name": ["chair"]}] * 3}),
                                 ["no object could be imported", "no usable bbox_np or pcd_np: 3"], [], None),
    "bbox with 10**400": (lambda env: _pkl(env, {"objects": [{"class_name": ["x"], "bbox_np": [[10**400, 0, 0]] * 8}]}),
                          ["no object could be imported"], [], None),
    "pickle is a folder": (lambda env: env["bad"], ["is a folder"], [], None),
    "captions not UTF-8": (lambda env: _pkl(env, {"objects": [_one_object()]}), ["captions file is not UTF-8"],
                           ["--captions", "CAPTIONS"], None),
}


def _object_array_state_pickle() -> bytes:
    """``_reconstruct(ndarray, (0,), b'b')`` then a BUILD whose state asks for an 8 TB object-dtype array."""

    class R:
        def __reduce__(self) -> Any:
            return (_recon(), (np.ndarray, (0,), b"b"), (1, (10**12,), np.dtype(object), False, []))

    return pickle.dumps({"objects": R()}, protocol=2)


@pytest.mark.parametrize("case", list(CG_CASES))
def test_bad_conceptgraphs_import_is_refused_and_the_memory_is_untouched(env: dict[str, Path], case: str) -> None:
    build, words, extra, env_vars = CG_CASES[case]
    pkl = build(env)
    extra = [str(_raw_file(env, "caps.json", b'{"0": "a ch\xe4ir"}')) if a == "CAPTIONS" else a for a in extra]
    before = _snapshot(env)
    r = _run(["import", "conceptgraphs", "--pkl", str(pkl), "--scene-id", "room0", "--out", str(env["mem"]),
              "--append", "--text-encoder", ENC, *extra], env_vars)
    _assert_refused(r, words)
    assert _snapshot(env) == before


def test_a_genuine_map_still_imports_within_the_limits(env: dict[str, Path]) -> None:
    """The limits leave real data alone: a small map imports (exit 0) and is appended to the memory."""
    pkl = _pkl(env, {"objects": [_one_object(clip_ft=np.ones(D_VIS, np.float32), mask=[np.zeros((4, 4), bool)])] * 2})
    r = _run(["import", "conceptgraphs", "--pkl", str(pkl), "--scene-id", "room0", "--out", str(env["mem"]),
              "--append", "--text-encoder", ENC])
    assert r.exit_code == 0, r.output
    assert open_reader(env["mem"]).scene_ids() == ["house_000", "house_001", "room0"]


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_genuine_pickles_load_under_the_checked_unpickler(protocol: int) -> None:
    """Every protocol, numpy arrays (also object arrays), sets, bytes, bytearrays; gzip with several members."""
    from collections import OrderedDict

    from frame_retrieval.importers import _restricted_pickle

    data: dict[str, Any] = {"a": np.arange(12.0).reshape(3, 4), "o": np.array([1, "x"], dtype=object), "s": {1, 2},
            "f": frozenset([3]), "b": b"\x00\x01", "ba": bytearray(b"ab"), "od": OrderedDict(k=1), "t": (1, 2.5)}
    raw = pickle.dumps(data, protocol=protocol)
    for blob in (raw, gzip.compress(raw), gzip.compress(raw[:7]) + gzip.compress(raw[7:])):
        got = _restricted_pickle.loads(blob)
        assert np.array_equal(got["a"], data["a"]) and list(got["o"]) == [1, "x"]
        assert {k: v for k, v in got.items() if k not in ("a", "o")} == {k: v for k, v in data.items() if k not in ("a", "o")}


# ---------------------------------------------------------------------------------------------- CLI arguments
def _serve(env: dict[str, Path], monkeypatch: pytest.MonkeyPatch, *extra: str) -> Any:
    import uvicorn

    seen: list[Any] = []
    monkeypatch.setattr(uvicorn.Server, "run", lambda self, *a, **k: seen.append(self.config))
    r = _run(["serve", "--memory", str(env["mem"]), "--probes", str(env["probes"]), *extra])
    assert not seen, "the server must not start"
    return r


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--host", ""], ["--host must be an address", "got ''"]),
        (["--host", "   "], ["--host must be an address"]),
        (["--host", "http://localhost"], ["is not an address or host name"]),
        (["--host", "localhost:8000"], ["Give the port with --port"]),
        (["--host", "my host"], ["no spaces"]),
        (["--max-body-bytes", "0"], ["--max-body-bytes", "positive integer"]),
    ],
    ids=["empty host", "blank host", "URL host", "host with port", "host with space", "zero body limit"],
)
def test_serve_refuses_bad_arguments(
    env: dict[str, Path], monkeypatch: pytest.MonkeyPatch, extra: list[str], words: list[str]
) -> None:
    pytest.importorskip("fastapi")
    before = _snapshot(env)
    _assert_refused(_serve(env, monkeypatch, *extra), words)
    assert _snapshot(env) == before


def _file_in_the_way(env: dict[str, Path]) -> str:
    return str(_raw_file(env, "afile", b"x") / "sub")


OUT_CASES: dict[str, tuple[Callable[[dict[str, Path], str], list[str]], list[str]]] = {
    "world build --out under a file": (
        lambda env, out: ["world", "build", "--size", "small", "--out", out], ["afile is a file, so no folder"]),
    "protocol build --out under a file": (
        lambda env, out: ["protocol", "build", "--world", str(env["mem"]), "--out", out], ["afile is a file"]),
    "import json --out under a file": (
        lambda env, out: ["import", "json", "--file", str(_doc_file(env, lambda d: d)), "--out", out,
                          "--text-encoder", ENC], ["--out", "afile is a file"]),
    "import conceptgraphs --out under a file": (
        lambda env, out: ["import", "conceptgraphs", "--pkl", str(_pkl(env, {"objects": [_one_object()]})),
                          "--scene-id", "r", "--out", out, "--text-encoder", ENC], ["afile is a file"]),
    "probes train --out under a file": (
        lambda env, out: ["probes", "train", "--protocol", str(env["bad"]), "--out", out], ["afile is a file"]),
    "bench --out under a file": (
        lambda env, out: ["bench", "--world", str(env["mem"]), "--out", out], ["afile is a file"]),
}


@pytest.mark.parametrize("case", list(OUT_CASES))
def test_out_under_a_file_is_refused_before_any_work(env: dict[str, Path], case: str) -> None:
    args, words = OUT_CASES[case]
    out = _file_in_the_way(env)
    cli = args(env, out)
    before = _snapshot(env)
    _assert_refused(_run(cli), words)
    assert _snapshot(env) == before


def test_out_in_an_unwritable_place_is_refused(env: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    locked = env["tmp"] / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.access(locked, os.W_OK):  # root ignores permission bits: ask the check as an ordinary user would
        from frame_retrieval.cli import _checks

        real = os.access
        monkeypatch.setattr(_checks.os, "access", lambda p, m: False if Path(p) == locked else real(p, m))
    src = _doc_file(env, lambda d: d)
    before = _snapshot(env)
    r = _run(["import", "json", "--file", str(src), "--out", str(locked / "mem"), "--text-encoder", ENC])
    _assert_refused(r, ["--out", "is not writable by you (permission denied)"])
    assert not (locked / "mem").exists()
    assert _snapshot(env) == before


# ---------------------------------------------------------------------------------------------- HTTP bodies
@pytest.fixture(scope="module")
def client(base: Path) -> Any:
    pytest.importorskip("fastapi")
    pytest.importorskip("httpx")
    from fastapi.testclient import TestClient

    from frame_retrieval.service import create_app

    return TestClient(create_app(base / "mem", base / "probes"), raise_server_exceptions=False)


OK = '{"scene_id": "house_000", "query": "a wooden table"}'
HTTP_CASES: dict[str, tuple[str, bytes, int, list[str]]] = {
    # name: (path, raw body, status, words in the JSON answer)
    "lone high surrogate in query": ("/query", b'{"scene_id": "house_000", "query": "a \\ud800 table"}', 422,
                                     ["lone UTF-16 surrogate", '"query"']),
    "lone low surrogate in scene_id": ("/query", b'{"scene_id": "\\udc00", "query": "a table"}', 422,
                                       ["lone UTF-16 surrogate", '"scene_id"']),
    "lone surrogate in a key": ("/decompose", b'{"query": "x", "\\ud800": 1}', 422, ["lone UTF-16 surrogate"]),
    "lone surrogate, query too long": ("/decompose", b'{"query": "' + b"\\ud800" * 3000 + b'"}', 422, ["surrogate"]),
    "not UTF-8": ("/query", b'{"scene_id": "house_000", "query": "caf\xe9"}', 400, ["not UTF-8", "0xe9"]),
    "UTF-16 body": ("/decompose", '{"query": "a table"}'.encode("utf-16"), 400, ["not UTF-8"]),
    "10k-deep body": ("/query", b"[" * 10_000 + b"]" * 10_000, 400, ["nested 10,000 levels", "FRAME_MAX_JSON_DEPTH"]),
    "100k-deep body (over the size limit first)": ("/query", DEEP, 413, ["200,000 bytes", "limit is 65,536"]),
    "65-deep object": ("/decompose", b'{"query": "x", "extra": ' + b"[" * 64 + b"]" * 64 + b"}", 400,
                       ["nested 65 levels", "limit is 64"]),
    "invalid JSON": ("/query", b'{"scene_id": "house_000", "query": }', 400, ["not valid JSON", "column"]),
    "truncated JSON": ("/decompose", b'{"query": "a tab', 400, ["not valid JSON"]),
    "body over the size limit": ("/decompose", b'{"query": "' + b"a" * 70_000 + b'"}', 413,
                                 ["limit is 65,536 bytes", "FRAME_MAX_BODY_BYTES"]),
    "JSON string body": ("/query", b'"a wooden table"', 422, ["valid dictionary"]),
    "JSON array body": ("/decompose", b"[1, 2]", 422, ["valid dictionary"]),
    "empty body": ("/query", b"", 422, ["Field required"]),
    "null query": ("/query", b'{"scene_id": "house_000", "query": null}', 422, ["query"]),
    "top_k 10**400": ("/query", OK[:-1].encode() + b', "top_k": 1' + b"0" * 400 + b"}", 422,
                      ["top_k", "less than or equal to 1000000"]),
    "top_k a float": ("/query", OK[:-1].encode() + b', "top_k": 2.5}', 422, ["top_k"]),
    "unknown field": ("/query", OK[:-1].encode() + b', "topk": 3}', 422, ["topk", "Extra inputs"]),
}


@pytest.mark.parametrize("case", list(HTTP_CASES))
def test_malformed_http_bodies_are_4xx_with_a_message(client: Any, base: Path, case: str) -> None:
    path, body, status, words = HTTP_CASES[case]
    before = {k: tree_hash(base / k) for k in ("mem", "probes")}
    r = client.post(path, content=body, headers={"content-type": "application/json"})
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/json")
    text = r.text
    for w in words:
        assert w in text, f"{w!r} not in {text[:500]}"
    assert {k: tree_hash(base / k) for k in ("mem", "probes")} == before
    ok = client.post("/query", content=OK.encode(), headers={"content-type": "application/json"})
    assert ok.status_code == 200  # the service still answers


def test_chunked_body_over_the_limit_is_413(client: Any) -> None:
    def chunks() -> Any:
        for _ in range(100):
            yield b"a" * 1024

    r = client.post("/decompose", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413 and "more than 65,536 bytes" in r.json()["detail"]


def test_valid_unicode_still_passes(client: Any) -> None:
    """No false alarms: a surrogate pair (an emoji) and non-ASCII UTF-8 are text, and are answered."""
    for body in (b'{"query": "a \\ud83d\\ude00 wooden table"}', '{"query": "une table en bois ü"}'.encode()):
        r = client.post("/decompose", content=body, headers={"content-type": "application/json"})
        assert r.status_code == 200 and r.json()["weights"], r.text


def test_limits_passed_to_create_app(base: Path) -> None:
    pytest.importorskip("fastapi")
    from fastapi.testclient import TestClient

    from frame_retrieval.service import create_app

    app = create_app(base / "mem", base / "probes", limits=InputLimits(max_json_depth=2))
    r = TestClient(app).post("/decompose", content=b'{"query": "x", "extra": [[1]]}')
    assert r.status_code == 400 and "nested 3 levels deep; the limit is 2" in r.json()["detail"]


def test_body_limit_follows_the_app_state(base: Path) -> None:
    pytest.importorskip("fastapi")
    from fastapi.testclient import TestClient

    from frame_retrieval.service import create_app

    app = create_app(base / "mem", base / "probes")
    app.state.input_limits = InputLimits(max_body_bytes=20)
    r = TestClient(app).post("/decompose", content=b'{"query": "a wooden table"}')
    assert r.status_code == 413 and "limit is 20 bytes" in r.json()["detail"]


# ---------------------------------------------------------------------------------------------- the limits
def test_limits_defaults_environment_and_overrides() -> None:
    d = InputLimits.from_env({})
    assert (d.max_input_bytes, d.max_elements, d.max_array_bytes, d.max_json_depth, d.max_body_bytes) == (
        1_000_000_000, 10_000_000, 2_000_000_000, 64, 65_536)
    e = InputLimits.from_env({"FRAME_MAX_ELEMENTS": "1_000", "FRAME_MAX_JSON_DEPTH": "8"}, max_json_depth=9)
    assert e.max_elements == 1000 and e.max_json_depth == 9
    with pytest.raises(LimitSettingError, match="FRAME_MAX_BODY_BYTES='-1'"):
        InputLimits.from_env({"FRAME_MAX_BODY_BYTES": "-1"})
    with pytest.raises(LimitSettingError, match="--max-elements"):
        InputLimits(max_elements=0)


@pytest.mark.parametrize(
    ("text", "depth"),
    [("1", 0), ("[]", 1), ('{"a": [1, {"b": []}]}', 4), ('["[[[", "\\"[["]', 1), ('["a\\\\", [["b\\"[["]]]', 3),
     ("[" * 1000, 1000)],
)
def test_json_depth_skips_strings_and_escapes(text: str, depth: int) -> None:
    assert json_depth(text) == depth


# ---------------------------------------------------------------------------------------------- other formats (issue 12)
def _dsg(env: dict[str, Path], doc: Any, name: str = "g.json") -> Path:
    return _raw_file(env, name, json.dumps(doc).encode())


_OBJ_ID = (ord("O") << 56) | 1
_DSG_OBJ = {"id": _OBJ_ID, "layer": 2, "attributes": {"type": "ObjectNodeAttributes", "semantic_label": 1,
                                                      "bounding_box": {"min": [0, 0, 0], "max": [1, 1, 1]}}}
_DSG_PLACE = {"id": (ord("p") << 56) | 1, "layer": 3, "attributes": {"type": "PlaceNodeAttributes"}}


def _labels(env: dict[str, Path], name: str, data: bytes) -> list[str]:
    return ["--labels", str(_raw_file(env, name, data))]


SPARK_CASES: dict[str, tuple[Callable[[dict[str, Path]], tuple[Path, list[str]]], list[str]]] = {
    "a list, not a graph": (lambda env: (_dsg(env, [1, 2]), []), ["not a Spark-DSG graph", "a JSON list"]),
    "no nodes key": (lambda env: (_dsg(env, {"edges": []}), []), ["not a Spark-DSG graph", "keys ['edges']"]),
    "no object nodes": (lambda env: (_dsg(env, {"nodes": [_DSG_PLACE], "edges": []}), []),
                        ["has no object node", "PlaceNodeAttributes"]),
    "box of type INVALID": (lambda env: (_dsg(env, {"nodes": [_set(json.loads(json.dumps(_DSG_OBJ)),
                                                                   ["attributes", "bounding_box"], {"type": "INVALID"})],
                                                    "edges": []}), []),
                            ["none of its 1 object nodes has a usable bounding box", "INVALID"]),
    "edge to a missing node": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": [{"source": _OBJ_ID,
                                                                                         "target": 12}]}), []),
                               ["edges[0]", "must join two node ids"]),
    "duplicate node id": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ, _DSG_OBJ], "edges": []}), []),
                          ["appears twice", "O1"]),
    "node id not an integer": (lambda env: (_dsg(env, {"nodes": [_set(json.loads(json.dumps(_DSG_OBJ)), ["id"], "O1")],
                                                       "edges": []}), []), ["nodes[0].id", "64-bit"]),
    "not UTF-8": (lambda env: (_raw_file(env, "g.json", b'{"nodes": ["\xff"]}'), []), ["not UTF-8"]),
    "syntax error": (lambda env: (_raw_file(env, "g.json", b'{"nodes": [}'), []), ["not valid JSON", "line 1"]),
    "label map keys not integers": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": []}),
                                                 _labels(env, "l.json", b'{"chair": "5"}')),
                                    ["'chair' is not an integer semantic label", "label,name"]),
    "label map empty name": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": []}),
                                          _labels(env, "l.csv", b"label,name\n1,\n")), ["names must be non-empty"]),
    "label map named twice": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": []}),
                                           _labels(env, "l.csv", b"1,chair\n1,table\n")), ["label 1 is named twice"]),
    "label map of unknown type": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": []}),
                                               _labels(env, "l.xml", b"<x/>")), ["unknown suffix '.xml'"]),
    "label map bad YAML": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": []}),
                                        _labels(env, "l.yaml", b"label_names: [\n")), ["not valid YAML"]),
    "label map entry without name": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": []}),
                                                  _labels(env, "l.json", b'[{"label": 1}]')),
                                     ["entry [0]", "not {\"label\": <int>, \"name\": <text>}"]),
    "label map missing": (lambda env: (_dsg(env, {"nodes": [_DSG_OBJ], "edges": []}),
                                       ["--labels", str(env["bad"] / "nope.json")]), ["nope.json", "does not exist"]),
    "rotation beyond the float range": (
        lambda env: (_dsg(env, {"nodes": [_set(json.loads(json.dumps(_DSG_OBJ)), ["attributes", "bounding_box"],
                                               {"dimensions": [1, 1, 1], "world_P_center": [0, 0, 0],
                                                "world_R_center": {"w": 1, "x": 0, "y": 10**400, "z": 0}})],
                                "edges": []}), []),
        ["none of its 1 object nodes has a usable bounding box", "world_R_center has a non-finite or out-of-range",
         "quaternion w, x, y, z of finite numbers", "Fix:"]),
}


@pytest.mark.parametrize("case", list(SPARK_CASES))
def test_bad_spark_dsg_import_is_refused_and_the_memory_is_untouched(env: dict[str, Path], case: str) -> None:
    if "YAML" in case:
        pytest.importorskip("yaml")
    build, words = SPARK_CASES[case]
    src, extra = build(env)
    before = _snapshot(env)
    r = _run(["import", "spark-dsg", "--file", str(src), "--out", str(env["mem"]), "--append",
              "--text-encoder", ENC, *extra])
    _assert_refused(r, words)
    assert _snapshot(env) == before


def _cg_json(env: dict[str, Path], change: Callable[[dict[str, Any]], Any] | None = None,
             edges: Any = None) -> Path:
    from tests._import_fixtures import cg_objects

    doc: Any = cg_objects()
    if change is not None:
        doc = change(doc)
    if edges is not None:
        _raw_file(env, "edge_json_x.json", json.dumps(edges).encode())
    return _raw_file(env, "obj_json_x.json", json.dumps(doc).encode())


CGJ_CASES: dict[str, tuple[Callable[[dict[str, Path]], Path], list[str], list[str]]] = {
    "negative extent": (lambda env: _cg_json(env, lambda d: _set(d, ["object_2", "bbox_extent"], [0.5, -0.5, 0.5])),
                        ["object_2.bbox_extent", "negative extent"], []),
    "missing object_tag": (lambda env: _cg_json(env, lambda d: {k: {f: v for f, v in o.items() if f != "object_tag"}
                                                                 for k, o in d.items()}),
                           ["missing required field 'object_tag'", "3 problem(s)"], []),
    "object a string": (lambda env: _cg_json(env, lambda d: _set(d, ["object_1"], "chair")),
                        ["object_1: must be a JSON object, got str"], []),
    "centre not three numbers": (lambda env: _cg_json(env, lambda d: _set(d, ["object_1", "bbox_center"], [1, 2])),
                                 ["object_1.bbox_center", "list of 3 numbers"], []),
    "caption a number": (lambda env: _cg_json(env, lambda d: _set(d, ["object_1", "object_caption"], 5)),
                         ["object_caption: must be a string or null"], []),
    "duplicate ids": (lambda env: _cg_json(env, lambda d: _set(d, ["object_2", "id"], 3)),
                      ["object_2.id", "also the id of 'object_1'"], []),
    "empty export": (lambda env: _cg_json(env, lambda d: {}), ["holds no object"], []),
    "a number, not an export": (lambda env: _cg_json(env, lambda d: 5), ["holds a JSON int"], []),
    "edge to an unknown object": (
        lambda env: _cg_json(env, edges={"edge_0": {"object_1_id": 3, "object_2_id": 42, "relationship": "near"}}),
        ["object_2_id: 42 is not the id of an object", "same run"], []),
    "edge without relationship": (
        lambda env: _cg_json(env, edges={"edge_0": {"object_1_id": 3, "object_2_id": 7}}),
        ["relationship: must be a non-empty string"], []),
    "edge id a list": (
        lambda env: _cg_json(env, edges={"edge_0": {"object_1_id": [3], "object_2_id": 7, "relationship": "near"}}),
        ["['edge_0'].object_1_id: must be an object's id (a number or a string), got a JSON list [3]",
         "Fix: use the 'id' values"], []),
    "edge id an object": (
        lambda env: _cg_json(env, edges={"edge_0": {"object_1_id": 3, "object_2_id": {"id": 7},
                                                    "relationship": "near"}}),
        ["object_2_id: must be an object's id (a number or a string), got a JSON dict"], []),
    "bbox_volume beyond the float range": (
        lambda env: _cg_json(env, lambda d: _set(d, ["object_2", "bbox_volume"], 10**400)),
        ["object_2.bbox_volume: is non-finite or out of range (a 401-digit integer)",
         "Fix: give the box volume in cubic metres as a finite number"], []),
    "--captions with an obj_json": (lambda env: _cg_json(env), ["--captions is for pickle maps"],
                                    ["--captions", "CAPTIONS"]),
    "--file and --pkl": (lambda env: _cg_json(env), ["give the map once"], ["--pkl", "PKL"]),
    "bad --scene-id": (lambda env: _cg_json(env), ["not a safe scene id"], ["--scene-id", "../x"]),
}


@pytest.mark.parametrize("case", list(CGJ_CASES))
def test_bad_conceptgraphs_json_import_is_refused_and_the_memory_is_untouched(env: dict[str, Path], case: str) -> None:
    build, words, extra = CGJ_CASES[case]
    src = build(env)
    extra = [str(src) if a in ("CAPTIONS", "PKL") else a for a in extra]
    before = _snapshot(env)
    r = _run(["import", "conceptgraphs", "--file", str(src), "--out", str(env["mem"]), "--append",
              "--text-encoder", ENC, *extra])
    _assert_refused(r, words)
    assert _snapshot(env) == before


def _hab(env: dict[str, Path], change: Callable[[Path], Any] | None = None) -> Path:
    from tests._import_fixtures import build_hssd_hab

    root = build_hssd_hab(env["bad"] / "hab")
    if change is not None:
        change(root)
    return root


def _glb_of(root: Path, template_prefix: str = "aaaa") -> Path:
    return next((root / "objects").rglob(f"{template_prefix}*.glb"))


def _scene_instance(root: Path) -> Path:
    return root / "scenes" / "house_a.scene_instance.json"


_SCENE = "scenes/house_a.scene_instance.json"
_SEM_CFG = "semantics/scenes/house_a.semantic_config.json"


HAB_CASES: dict[str, tuple[Callable[[dict[str, Path]], Path], list[str], list[str]]] = {
    "no such dataset folder": (lambda env: env["bad"] / "nope", ["no such folder", "scenes/, objects/"], []),
    "a folder without scenes": (lambda env: env["bad"], ["no scenes/*.scene_instance.json"], []),
    "unknown scene id": (lambda env: _hab(env), ["no such scene", "did you mean 'house_a'"], ["--scenes", "house_b"]),
    "truncated GLB": (lambda env: _hab(env, lambda r: _glb_of(r).write_bytes(_glb_of(r).read_bytes()[:60])),
                      ["aaaa", "truncated", "re-export"], []),
    "GLB that is not a GLB": (lambda env: _hab(env, lambda r: _glb_of(r, "bbbb").write_text("solid cube\n" * 4)),
                              ["bbbb", "not a binary glTF file"], []),
    "GLB without meshes": (lambda env: _hab(env, lambda r: __import__("frame_retrieval.importers.glb", fromlist=["x"])
                                            .write_glb(_glb_of(r), [], [])), ["no mesh primitive"], []),
    "object config missing": (lambda env: _hab(env, lambda r: next(r.rglob("cccc*.object_config.json")).unlink()),
                              ["no cccc", ".object_config.json under objects/"], []),
    "render asset missing": (lambda env: _hab(env, lambda r: _glb_of(r, "cccc").unlink()),
                             ["render asset", "is missing"], []),
    "semantics CSV without main_category": (
        lambda env: _hab(env, lambda r: (r / "semantics" / "objects.csv").write_text("id,category\nx,chair\n")),
        ["needs an asset id column", "'main_category'", "['id', 'category']"], []),
    "scene instance not JSON": (lambda env: _hab(env, lambda r: _scene_instance(r).write_text("{oops")),
                                ["scene instance is not valid JSON"], []),
    "instance with a bad translation": (
        lambda env: _hab(env, lambda r: _scene_instance(r).write_text(json.dumps(
            {"object_instances": [{"template_name": "aaaa000000000000000000000000000000000001",
                                   "translation": ["x", 0, 0]}]}))),
        ["object_instances[0]", "translation", "finite numbers"], []),
    "instance without template": (
        lambda env: _hab(env, lambda r: _scene_instance(r).write_text(json.dumps({"object_instances": [{}]}))),
        ["needs a 'template_name'"], []),
    "articulated instances not a list": (
        lambda env: _hab(env, _json_edit(_SCENE, lambda d: _set(d, ["articulated_object_instances"], 5))),
        ["house_a.scene_instance.json: 'articulated_object_instances' must be a list of articulated object "
         "instances, got int", "Fix: restore the file"], ["--skip-broken"]),
    "uniform scale beyond the float range": (
        lambda env: _hab(env, _json_edit(_SCENE, lambda d: _set(d, ["object_instances", 0, "uniform_scale"], 10**400))),
        ["object_instances[0]", "uniform_scale must be finite numbers"], []),
    "region annotations not a list": (
        lambda env: _hab(env, _json_edit(_SEM_CFG, lambda d: _set(d, ["region_annotations"], 2.5))),
        ["house_a.semantic_config.json: 'region_annotations' must be a list of regions", "got float",
         "Fix: restore the scene's semantic config, or delete it"], []),
    "floor height beyond the float range": (
        lambda env: _hab(env, _json_edit(_SEM_CFG, lambda d: _set(d, ["region_annotations", 0, "floor_height"], 10**400))),
        ["region_annotations[0].floor_height is non-finite or out of range (a 401-digit integer)",
         "Fix: give the region's floor_height in metres as a finite number"], []),
    "extrusion height beyond the float range": (
        lambda env: _hab(env, _json_edit(_SEM_CFG, lambda d: _set(d, ["region_annotations", 0, "extrusion_height"],
                                                                  10**400))),
        ["region_annotations[0].extrusion_height is non-finite or out of range"], []),
    "instance with a mirrored scale": (
        lambda env: _hab(env, _json_edit(_SCENE, lambda d: _set(d, ["object_instances", 0, "non_uniform_scale"],
                                                                [1, -1, 1]))),
        ["object_instances[0]", "non_uniform_scale must be finite numbers", "positive scales"], []),
    "object config with a zero scale": (
        lambda env: _hab(env, lambda r: _json_edit(str(next(r.rglob("aaaa*.object_config.json")).relative_to(r)),
                                                   lambda d: _set(d, ["scale"], [0, 0, 0]))(r)),
        ["aaaa", "'scale' must be three positive numbers, got [0.0, 0.0, 0.0]", "Fix: correct the object config"], []),
    "GLB with primitives not a list": (
        lambda env: _hab(env, lambda r: edit_glb_json(_glb_of(r), lambda g: _set(g, ["meshes", 0, "primitives"], 5))),
        ["aaaa", "meshes[0].primitives must be a list of primitives, got 5", "re-export"], []),
}


@pytest.mark.parametrize("case", list(HAB_CASES))
def test_bad_hssd_hab_import_is_refused_and_the_memory_is_untouched(env: dict[str, Path], case: str) -> None:
    build, words, extra = HAB_CASES[case]
    src = build(env)
    before = _snapshot(env)
    r = _run(["import", "hssd-hab", "--dataset", str(src), "--out", str(env["mem"]), "--append",
              "--text-encoder", ENC, *extra])
    _assert_refused(r, words)
    assert _snapshot(env) == before


def test_hssd_hab_skip_broken_imports_the_rest(env: dict[str, Path]) -> None:
    root = _hab(env, lambda r: _glb_of(r, "bbbb").write_text("solid cube\n" * 4))
    out = env["tmp"] / "new"
    r = _run(["import", "hssd-hab", "--dataset", str(root), "--out", str(out), "--skip-broken", "--text-encoder", ENC,
              "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["objects"] == 3 and rep["skipped"]["asset not readable (config or GLB)"] == 1
