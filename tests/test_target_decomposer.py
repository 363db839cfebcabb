"""The ``target`` decomposer (free descriptions: the thing described, not its anchors) and the description
evaluation (``frame decompose --eval``). Every case states the exact weights and exclusions."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.queries import Decomposition, get_decomposer, lexicon_decompose, list_decomposers
from frame_retrieval.queries.describe_eval import (
    Description,
    evaluate_descriptions,
    evaluate_file,
    judge,
    load_descriptions,
)
from frame_retrieval.queries.target import correct, rewrite, target_decompose
from frame_retrieval.vocab import ATTRIBUTES

DATA = Path(__file__).parent / "data" / "human_descriptions.jsonl"
Case = tuple[str, dict[str, float], dict[str, float]]


def _check(query: str, weights: dict[str, float], exclusions: dict[str, float] | None = None) -> None:
    d = target_decompose(query)
    assert d.weights == pytest.approx(weights) and set(d.weights) == set(weights), (query, d.weights)
    assert d.exclusions == (exclusions or {}), (query, d.exclusions)
    assert d.backend == "target"


# --- the target noun phrase -------------------------------------------------------------------------------------
ANCHORS: list[Case] = [
    ("this is the brown chair. it is pushed in under the desk, next to the bed.", {"cat_chair": 1.0}, {}),
    ("the table the lamp is on", {"cat_table": 1.0}, {}),
    ("the couch that is closest to the rug", {"cat_couch": 1.0}, {}),
    ("of the two chairs, the one nearer the bed", {"cat_chair": 1.0}, {}),
    ("the chair pulled out from the table", {"cat_chair": 1.0}, {}),
    ("the wooden stool farthest from the counter", {"cat_stool": 1.0, "mat_wood": 1.0}, {}),
    ("an extendable dining table that seats eight", {"cat_table": 1.0, "articulatable": 1.0}, {}),
    ("a tall wooden dresser stands against the wall opposite the bed", {"cat_chest_of_drawers": 1.0, "size_tall": 1.0,
                                                                        "mat_wood": 1.0}, {}),
    # compounds: the last noun heads them
    ("bed side table", {"cat_table": 1.0}, {}),
    ("a mirror cabinet", {"cat_cabinet": 1.0, "mat_mirror": 1.0}, {}),
]


@pytest.mark.parametrize(("query", "weights", "exclusions"), ANCHORS, ids=[c[0] for c in ANCHORS])
def test_the_first_object_named_is_the_target(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    _check(query, weights, exclusions)


def test_coordinated_objects_and_exclusions_stay() -> None:
    _check("a chair and a table", {"cat_chair": 1.0, "cat_table": 1.0})
    _check("a chair or a stool", {"super_seating_furniture": 1.0})
    _check("find the lamp, not the floor lamp, the one on the desk", {"super_lighting": 1.0}, {"cat_floor_lamp": 1.0})
    _check("i'd like the sofa but not the leather one", {"cat_couch": 1.0}, {"mat_leather": 1.0})


def test_the_nearest_chair_is_still_a_chair() -> None:
    # "nearest"/"closest" are a location only before a determiner or "to"
    _check("the nearest chair", {"cat_chair": 1.0})
    _check("the closest wooden table to the door", {"cat_table": 1.0, "mat_wood": 1.0})


# --- words attach to the phrase they modify ------------------------------------------------------------------------
ATTACH: list[Case] = [
    ("a plant in a white ceramic pot", {"cat_potted_plant": 1.0, "mat_ceramic": 1.0}, {}),
    ("a tall plant in a small pot", {"cat_potted_plant": 1.0, "size_tall": 1.0}, {}),
    ("facing the window, the plant is in the left corner. it is in a big pot.", {"cat_potted_plant": 1.0}, {}),
    ("the big couch, the one that has a small table in front", {"cat_couch": 1.0, "size_large": 1.0}, {}),
    ("a table with long legs", {"cat_table": 1.0}, {}),
    ("the table with a generous width", {"cat_table": 1.0, "size_wide": 1.0}, {}),
    ("a ceramic plant pot with a small fern in it", {"cat_potted_plant": 1.0, "mat_ceramic": 1.0, "size_small": 1.0}, {}),
    ("there is a light on the ceiling in the middle of the room.", {"cat_ceiling_lamp": 1.0}, {}),
    ("the light hanging over the table", {"cat_ceiling_lamp": 1.0}, {}),
    ("the lamp hangs from the ceiling over the bed. it is made of metal.", {"cat_ceiling_lamp": 1.0, "mat_metal": 1.0}, {}),
    ("the light on the wall next to the mirror", {"cat_wall_lamp": 1.0}, {}),
    ("a lamp near the wall", {"super_lighting": 1.0}, {}),
    ("the lamp in the room with the high ceiling", {"super_lighting": 1.0}, {}),
    ("there is a small cabinet beside the tv. its doors are closed.", {"cat_cabinet": 1.0, "size_small": 1.0,
                                                                      "articulatable": 1.0}, {}),
    ("a metal filing cabinet. it has three drawers.", {"cat_cabinet": 1.0, "mat_metal": 1.0, "articulatable": 1.0}, {}),
    ("the cabinet next to the doors", {"cat_cabinet": 1.0}, {}),
    ("a cabinet without doors", {"cat_cabinet": 1.0}, {}),
    ("this is a metal folding chair", {"cat_chair": 1.0, "mat_metal": 1.0, "articulatable": 1.0}, {}),
    ("a full length mirror", {"cat_mirror": 1.0, "size_tall": 1.0}, {}),
    ("the curtain is long and white", {"cat_curtain": 1.0, "size_tall": 1.0}, {}),
    ("a long table", {"cat_table": 1.0, "size_wide": 1.0}, {}),
    ("a little leather stool", {"cat_stool": 1.0, "size_small": 1.0, "mat_leather": 1.0}, {}),
    ("a little glossy cabinet", {"cat_cabinet": 1.0, "roughness_glossy": 0.4}, {}),
]


@pytest.mark.parametrize(("query", "weights", "exclusions"), ATTACH, ids=[c[0] for c in ATTACH])
def test_words_attach_to_the_phrase_they_modify(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    _check(query, weights, exclusions)


# --- spelling and colloquial names ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("typo", "word"), [
    ("chiar", "chair"), ("tabel", "table"), ("cabnet", "cabinet"), ("bookshlef", "bookshelf"), ("wardorbe", "wardrobe"),
    ("wodden", "wooden"), ("metel", "metal"), ("carpett", "carpet"), ("toliet", "toilet"),
])
def test_typos_are_corrected(typo: str, word: str) -> None:
    assert correct(typo) == word


@pytest.mark.parametrize("word", ["wall", "hall", "chain", "cable", "stall", "bead", "tale", "lamb", "flor", "chairs"])
def test_real_words_and_ambiguous_typos_are_left_alone(word: str) -> None:
    # "flor" is one edit from both "floor" and "flora" (different meanings): no guess
    assert correct(word) == word


def test_typo_and_colloquial_queries() -> None:
    _check("the wardorbe in the bedroom", {"cat_wardrobe": 1.0})
    _check("the wodden chair in the corner", {"cat_chair": 1.0, "mat_wood": 1.0})
    _check("the loo", {"super_bathroom_fixtures": 1.0})
    _check("the nightstand to the left of the bed", {"cat_chest_of_drawers": 1.0})
    _check("the runner in the hallway", {"cat_carpet": 1.0})
    _check("the table runner", {})
    _check("a chain on the wall", {})  # a real word next to "chair" is not a chair
    assert rewrite(["a", "lamp", "stands", "in", "the", "corner"]) == ["a", "lamp", "standing", "in", "the", "corner"]


# --- the lexicon's own behaviour is kept -------------------------------------------------------------------------
LEXICON_SPEC = [
    "a table crafted from timber, preferably not metal", "walk past the bed to the chair",
    "in the corner of the room there is a wooden chair", "this desk is next to the bed. a chair is in front of this table.",
    "something wooden to sit on", "a ceramic vase", "a chair, wooden rather than metal", "the lamp over the table",
    "a sofa in black leather", "go to the table and find the lamp", "a large metal storage furniture",
    "a ceiling lamp with a metallic sheen", "a wardrobe with a mirror", "a wooden table if possible",
]


@pytest.mark.parametrize("query", LEXICON_SPEC)
def test_agrees_with_the_lexicon_on_its_rules(query: str) -> None:
    a, b = lexicon_decompose(query), target_decompose(query)
    assert (b.weights, b.exclusions, b.unknown) == (a.weights, a.exclusions, a.unknown)


def test_registered_and_numpy_free() -> None:
    import subprocess
    import sys

    assert "target" in list_decomposers()
    assert get_decomposer("target").decompose("the tabel").weights == {"cat_table": 1.0}
    code = ("import sys; from frame_retrieval.queries import get_decomposer; "
            "get_decomposer('target').decompose('the chiar next to the bed'); "
            "print('numpy' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


# --- the evaluation set and its scoring ----------------------------------------------------------------------------
def test_the_shipped_evaluation_set() -> None:
    items = load_descriptions(DATA)
    assert len(items) >= 400 and len({d.text for d in items}) == len(items)
    used = {a for d in items for a in (*d.attributes, *d.exclusions)}
    assert used == set(ATTRIBUTES)  # every attribute of the vocabulary is asked for somewhere
    assert any(d.exclusions for d in items) and any(not d.categories for d in items)
    for d in items:  # the stated split rule
        assert d.split == ("heldout" if int(d.id[1:]) % 5 == 0 else "dev")
    assert {d.split for d in load_descriptions(DATA, split="heldout")} == {"heldout"}


def test_judge_exact_and_category() -> None:
    item = Description("x", "the wooden chair not the leather one", ("cat_chair", "mat_wood"), ("mat_leather",))
    right = Decomposition(weights={"cat_chair": 1.0, "mat_wood": 0.8}, exclusions={"mat_leather": 1.0})
    assert judge(right, item) == (True, True)
    # a weak preference (< 0.5) does not count; a missing exclusion breaks exact match, not the category
    assert judge(Decomposition(weights={"cat_chair": 1.0, "mat_wood": 0.4}, exclusions={"mat_leather": 1.0}), item) == (False, True)
    assert judge(Decomposition(weights={"cat_chair": 1.0, "mat_wood": 1.0}), item) == (False, True)
    # an anchor's category as well is a wrong target
    assert judge(Decomposition(weights={"cat_chair": 1.0, "cat_bed": 1.0, "mat_wood": 1.0},
                               exclusions={"mat_leather": 1.0}), item) == (False, False)
    # a target outside the vocabulary: right only when no category is named
    oov = Description("y", "the vase on the shelf", ())
    assert judge(Decomposition(), oov) == (True, True)
    assert judge(Decomposition(weights={"cat_shelves": 1.0}), oov) == (False, False)


class _Fixed:
    name = "fixed"

    def decompose(self, text: str) -> Decomposition:
        return Decomposition(weights={"cat_chair": 1.0})

    def decompose_many(self, texts: Any) -> list[Decomposition]:
        return [self.decompose(t) for t in texts]


def test_evaluate_descriptions_counts_by_hand() -> None:
    items = [Description("a", "a chair", ("cat_chair",)), Description("b", "a wooden chair", ("cat_chair", "mat_wood")),
             Description("c", "a bed", ("cat_bed",), split="heldout")]
    r = evaluate_descriptions(items, _Fixed())
    assert (r["n"], r["n_exact"], r["n_category"]) == (3, 1, 2)
    assert r["per_split"]["dev"] == {"n": 2, "exact_match": 0.5, "category_accuracy": 1.0}
    assert r["per_split"]["heldout"]["category_accuracy"] == 0.0
    assert [f["id"] for f in r["failures"]] == ["b", "c"]
    assert 0 <= r["p50_ms"] <= r["p95_ms"]


# --- bad evaluation files ------------------------------------------------------------------------------------------
BAD_FILES = {
    "not JSON": ('{"text": "a chair",\n', "line 1: not valid JSON"),
    "not an object": ('["a chair"]\n', "expected a JSON object"),
    "no attributes": ('{"text": "a chair"}\n', "missing field 'attributes'"),
    "unknown attribute": ('{"text": "a chair", "attributes": ["cat_chiar"]}\n', "Did you mean 'cat_chair'"),
    "attributes not a list": ('{"text": "a chair", "attributes": "cat_chair"}\n', "must be a list of attribute names"),
    "empty text": ('{"text": " ", "attributes": []}\n', "non-empty string"),
    "bad split": ('{"text": "a chair", "attributes": [], "split": "test"}\n', "'split' must be one of dev, heldout"),
    "extra field": ('{"text": "a chair", "attributes": [], "target": "chair"}\n', "unexpected field(s) ['target']"),
    "duplicate id": ('{"id": "a", "text": "x", "attributes": []}\n{"id": "a", "text": "y", "attributes": []}\n',
                     "line 2: id 'a' appears twice"),
    "empty file": ("\n", "no descriptions"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_evaluation_files_fail_clearly(case: str, tmp_path: Path) -> None:
    body, message = BAD_FILES[case]
    path = tmp_path / "eval.jsonl"
    path.write_text(body, encoding="utf-8")
    with pytest.raises(ValueError, match=r"eval\.jsonl") as exc:
        load_descriptions(path)
    assert message in str(exc.value)
    result = CliRunner().invoke(app, ["decompose", "--eval", str(path)])
    assert result.exit_code == 2 and "Error:" in result.output and message in result.output
    assert "Traceback" not in result.output


def test_missing_and_non_utf8_files(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["decompose", "--eval", str(tmp_path / "nope.jsonl")])
    assert result.exit_code == 2 and "does not exist" in result.output
    raw = tmp_path / "latin1.jsonl"
    raw.write_bytes(b'{"text": "a ch\xe4ir", "attributes": []}\n')
    result = CliRunner().invoke(app, ["decompose", "--eval", str(raw)])
    assert result.exit_code == 2 and "not UTF-8" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(app, ["decompose", "a chair", "--split", "dev"])
    assert result.exit_code == 2 and "--split goes with --eval" in result.output


# --- the command ---------------------------------------------------------------------------------------------------
def _small_file(tmp_path: Path) -> Path:
    rows = [
        {"id": "1", "text": "the chiar next to the bed", "attributes": ["cat_chair"]},
        {"id": "2", "text": "the table the lamp is on", "attributes": ["cat_table"], "split": "heldout"},
        {"id": "3", "text": "a wooden stool", "attributes": ["cat_stool", "mat_wood"]},
    ]
    path = tmp_path / "eval.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    return path


def test_cli_eval_table_and_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("FRAME_LLM_BASE_URL", "OPENAI_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    path = _small_file(tmp_path)
    result = CliRunner().invoke(app, ["decompose", "--eval", str(path)])
    assert result.exit_code == 0, result.output
    rows = {line.split("|")[1].strip(): line for line in result.output.splitlines() if line.startswith("| ")}
    assert {"lexicon", "target", "llm"} <= set(rows)
    assert "33.3% (1)" in rows["lexicon"] and "100.0% (3)" in rows["target"]
    assert "skipped: no endpoint configured" in rows["llm"]
    result = CliRunner().invoke(app, ["decompose", "--eval", str(path), "--json", "--split", "heldout", "-b", "target"])
    report = json.loads(result.output)
    assert report["split"] == "heldout" and report["n"] == 1 and [r["backend"] for r in report["results"]] == ["target"]
    assert set(report["results"][0]) >= {"exact_match", "category_accuracy", "p50_ms", "p95_ms", "per_split", "failures"}
    result = CliRunner().invoke(app, ["decompose", "--eval", str(path), "-b", "oracle"])
    assert result.exit_code == 2 and "composition names" in result.output


@pytest.fixture
def llm_endpoint() -> Iterator[str]:
    """An OpenAI-compatible endpoint that always answers ``{"weights": {"cat_chair": 1.0}}``."""

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args: Any) -> None:
            pass

        def do_POST(self) -> None:
            self.rfile.read(int(self.headers.get("Content-Length", "0")))
            content = json.dumps({"weights": {"cat_chair": 1.0}})
            data = json.dumps({"choices": [{"index": 0, "message": {"role": "assistant", "content": content}}]}).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    finally:
        httpd.shutdown()
        httpd.server_close()


def test_llm_backend_joins_when_an_endpoint_is_configured(tmp_path: Path, llm_endpoint: str) -> None:
    report = evaluate_file(_small_file(tmp_path), llm_config={"base_url": llm_endpoint, "cache_dir": False})
    by = {r["backend"]: r for r in report["results"]}
    assert set(by) == {"lexicon", "target", "llm"} and report["skipped"] == {}
    assert by["llm"]["n_exact"] == 1 and by["llm"]["n_category"] == 1  # it always answers "chair"


def test_not_worse_than_the_lexicon_on_the_protocol_query_forms() -> None:
    """Every template query form the lexicon reads exactly, the target backend reads exactly too; every direct form
    is exact (the protocol's own figures are reported in docs/queries.md, not asserted)."""
    from frame_retrieval.protocol import generate_all_query_forms
    from frame_retrieval.queries.evaluate import evaluate_decomposer

    q = {k: [f.to_json() for f in v] for k, v in generate_all_query_forms().items()}
    lex = evaluate_decomposer(q, get_decomposer("lexicon"))
    tgt = evaluate_decomposer(q, get_decomposer("target"))
    lex_failed = {f["query_id"] for f in lex["failures"]}
    assert {f["query_id"] for f in tgt["failures"]} <= lex_failed
    assert not [f for f in tgt["failures"] if f["kind"] == "direct"]
