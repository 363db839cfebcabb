"""Decomposers: the lexicon on a table of phrasings, the oracle, the registry, the evaluation and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.queries import (
    NOTE_NOTHING_RECOGNISED,
    NOTE_ONLY_EXCLUSIONS,
    Decomposer,
    Decomposition,
    get_decomposer,
    lexicon_decompose,
    list_decomposers,
    tokenize,
)
from frame_retrieval.queries.evaluate import evaluate_decomposer, load_protocol_queries, match_result
from frame_retrieval.vocab import ATTRIBUTES, COMPOSITIONS, FAMILY_OF, FINE_TO_SUPER

# (query, expected weights, expected exclusions). Weights are exact: nothing else may appear.
PHRASINGS: list[tuple[str, dict[str, float], dict[str, float]]] = [
    # plain forms, synonyms and plurals
    ("a wooden table", {"cat_table": 1.0, "mat_wood": 1.0}, {}),
    ("Find the table crafted from timber.", {"cat_table": 1.0, "mat_wood": 1.0}, {}),
    ("an oak bookcase", {"cat_shelves": 1.0, "mat_wood": 1.0}, {}),
    ("bookshelves made of pine", {"cat_shelves": 1.0, "mat_wood": 1.0}, {}),
    ("the sofa", {"cat_couch": 1.0}, {}),
    ("two dressers", {"cat_chest_of_drawers": 1.0}, {}),
    ("chests of drawers", {"cat_chest_of_drawers": 1.0}, {}),
    ("a cabinet with a reflective sheen", {"cat_cabinet": 1.0, "roughness_glossy": 1.0}, {}),
    ("a shiny, polished table", {"cat_table": 1.0, "roughness_glossy": 1.0}, {}),
    ("a wardrobe with movable parts", {"cat_wardrobe": 1.0, "articulatable": 1.0}, {}),
    ("a hinged cabinet that opens", {"cat_cabinet": 1.0, "articulatable": 1.0}, {}),
    ("a mid-sized potted plant", {"cat_potted_plant": 1.0, "size_medium": 1.0}, {}),
    ("a medium carpet", {"cat_carpet": 1.0, "size_medium": 1.0}, {}),
    ("a chair upholstered in cloth", {"cat_chair": 1.0, "mat_fabric": 1.0}, {}),
    ("a couch upholstered in leather", {"cat_couch": 1.0, "mat_leather": 1.0}, {}),
    ("a sofa in black leather", {"cat_couch": 1.0, "mat_leather": 1.0}, {}),
    ("something to sit on", {"super_seating_furniture": 1.0}, {}),
    ("seating", {"super_seating_furniture": 1.0}, {}),
    ("a large metal storage furniture", {"super_storage_furniture": 1.0, "size_large": 1.0, "mat_metal": 1.0}, {}),
    ("a metallic cabinet", {"cat_cabinet": 1.0, "metallic": 1.0}, {}),
    ("a ceiling lamp with a metallic sheen", {"cat_ceiling_lamp": 1.0, "metallic": 1.0}, {}),
    ("a steel chair", {"cat_chair": 1.0, "mat_metal": 1.0}, {}),
    ("a ceramic bathroom fixture", {"super_bathroom_fixtures": 1.0, "mat_ceramic": 1.0}, {}),
    ("a porcelain sink", {"super_bathroom_fixtures": 1.0, "mat_ceramic": 1.0}, {}),
    ("a plant", {"super_plant": 1.0}, {}),
    ("tall plants", {"super_plant": 1.0, "size_tall": 1.0}, {}),
    ("a potted plant", {"cat_potted_plant": 1.0}, {}),
    ("a lamp", {"super_lighting": 1.0}, {}),
    ("a desk lamp", {"cat_table_lamp": 1.0}, {}),
    ("a chandelier", {"cat_ceiling_lamp": 1.0}, {}),
    ("a wall sconce", {"cat_wall_lamp": 1.0}, {}),
    ("a rug", {"cat_carpet": 1.0}, {}),
    ("a stool made of rug material", {"cat_stool": 1.0, "mat_rug": 1.0}, {}),
    ("a mirrored wardrobe", {"cat_wardrobe": 1.0, "mat_mirror": 1.0}, {}),
    ("a wardrobe with a mirror", {"cat_wardrobe": 1.0, "mat_mirror": 1.0}, {}),
    ("a broad table", {"cat_table": 1.0, "size_wide": 1.0}, {}),
    ("a low-slung couch", {"cat_couch": 1.0, "size_low": 1.0}, {}),
    ("a matte table", {"cat_table": 1.0, "roughness_matte": 1.0}, {}),
    ("a non-reflective table", {"cat_table": 1.0, "roughness_matte": 1.0}, {}),
    ("a tall, glossy cabinet", {"cat_cabinet": 1.0, "size_tall": 1.0, "roughness_glossy": 1.0}, {}),
    # metal vs metallic are kept apart
    ("a metal table", {"cat_table": 1.0, "mat_metal": 1.0}, {}),
    ("a table with a metallic finish", {"cat_table": 1.0, "metallic": 1.0}, {}),
    # fine categories imply nothing else; alternatives
    ("a chair", {"cat_chair": 1.0}, {}),
    ("a chair or a stool", {"super_seating_furniture": 1.0}, {}),
    ("a storage cabinet", {"cat_cabinet": 1.0}, {}),
    ("a wooden or metal table", {"cat_table": 1.0, "mat_wood": 0.5, "mat_metal": 0.5}, {}),
    # hedges
    ("preferably a wooden table", {"cat_table": 1.0, "mat_wood": 0.8}, {}),
    ("a chair, ideally leather", {"cat_chair": 1.0, "mat_leather": 0.8}, {}),
    ("a wooden table if possible", {"cat_table": 1.0, "mat_wood": 0.5}, {}),
    ("a maybe glossy cabinet", {"cat_cabinet": 1.0, "roughness_glossy": 0.4}, {}),
    ("a table, a bit shiny", {"cat_table": 1.0, "roughness_glossy": 0.4}, {}),
    ("a little glossy cabinet", {"cat_cabinet": 1.0, "roughness_glossy": 0.4}, {}),
    ("a little table", {"cat_table": 1.0, "size_small": 1.0}, {}),
    ("a smallish table", {"cat_table": 1.0, "size_small": 0.4}, {}),
    # negations (our extension)
    ("a chair, not metal", {"cat_chair": 1.0}, {"mat_metal": 1.0}),
    ("anything but leather", {}, {"mat_leather": 1.0}),
    ("a sofa with no fabric", {"cat_couch": 1.0}, {"mat_fabric": 1.0}),
    ("a sofa without fabric", {"cat_couch": 1.0}, {"mat_fabric": 1.0}),
    ("a non-wooden chair", {"cat_chair": 1.0}, {"mat_wood": 1.0}),
    ("a chair that isn't metal or leather", {"cat_chair": 1.0}, {"mat_metal": 1.0, "mat_leather": 1.0}),
    ("a metal-free chair", {"cat_chair": 1.0}, {"mat_metal": 1.0}),
    ("a wooden table, preferably not metal", {"cat_table": 1.0, "mat_wood": 1.0}, {"mat_metal": 0.8}),
    ("a table that is not too big", {"cat_table": 1.0}, {"size_large": 1.0}),
    ("a wooden chair but not glossy", {"cat_chair": 1.0, "mat_wood": 1.0, "roughness_matte": 1.0}, {}),
    ("a cabinet without doors", {"cat_cabinet": 1.0}, {}),
    # room, location and colour words add nothing
    ("the wooden chair in the kitchen", {"cat_chair": 1.0, "mat_wood": 1.0}, {}),
    ("the lamp on the table", {"super_lighting": 1.0}, {}),
    ("a tall potted plant next to the sofa", {"cat_potted_plant": 1.0, "size_tall": 1.0}, {}),
    ("a red couch", {"cat_couch": 1.0}, {}),
    ("a light grey chair", {"cat_chair": 1.0}, {}),
    ("a lamp in the large bedroom", {"super_lighting": 1.0}, {}),
    ("a shelf for plants", {"cat_shelves": 1.0}, {}),
    ("a chair cushion", {}, {}),
    ("I'm looking for a leather chair", {"cat_chair": 1.0, "mat_leather": 1.0}, {}),
    # nothing recognised
    ("in the kitchen", {}, {}),
    ("hello there", {}, {}),
    ("", {}, {}),
    ("a marble sculpture thing", {"super_decor": 1.0}, {}),
]


@pytest.mark.parametrize(("query", "weights", "exclusions"), PHRASINGS, ids=[p[0] or "<empty>" for p in PHRASINGS])
def test_lexicon_phrasings(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    d = lexicon_decompose(query)
    assert d.weights == pytest.approx(weights) and set(d.weights) == set(weights)
    assert d.exclusions == pytest.approx(exclusions) and set(d.exclusions) == set(exclusions)
    assert d.backend == "lexicon"
    # the only out-of-vocabulary word of the table ("a marble sculpture thing") is reported in `unknown`
    assert d.unknown == (["marble"] if "marble" in query else [])


def test_lexicon_table_size() -> None:
    """The phrasing table is large enough to stand for the lexicon: at least 40 distinct queries (a repeated one
    would count twice), expecting between them every attribute family, exclusions, and empty decompositions."""
    queries = [q for q, _, _ in PHRASINGS]
    assert len(set(queries)) == len(queries), "a query is listed twice"
    assert len(queries) >= 40
    assert {FAMILY_OF[a] for _, w, _ in PHRASINGS for a in w} == set(FAMILY_OF.values())
    assert any(ex for _, _, ex in PHRASINGS) and any(not w and not ex for _, w, ex in PHRASINGS)


def test_lexicon_notes() -> None:
    assert lexicon_decompose("hello there").note == NOTE_NOTHING_RECOGNISED
    assert lexicon_decompose("anything but leather").note == NOTE_ONLY_EXCLUSIONS
    d = lexicon_decompose("a marble table")
    assert d.weights == {"cat_table": 1.0} and "marble" in d.note
    assert lexicon_decompose("a wooden table").note == ""


def test_lexicon_every_attribute_reachable() -> None:
    """Every one of the 47 attributes has at least one surface form that yields it alone."""
    from frame_retrieval.queries.lexicon_data import ATTRIBUTE_PHRASES

    assert set(ATTRIBUTE_PHRASES) == set(ATTRIBUTES)
    for attr, phrases in ATTRIBUTE_PHRASES.items():
        hits = [p for p in phrases if lexicon_decompose(p.lstrip("!?~").split("|")[0]).weights == {attr: 1.0}]
        assert hits, f"no phrase of {attr} decomposes to it alone"


def test_lexicon_fine_category_adds_no_super() -> None:
    for fine in FINE_TO_SUPER:
        noun = fine.removeprefix("cat_").replace("_", " ")
        d = lexicon_decompose(f"the {noun}")
        assert d.weights == {fine: 1.0}, (noun, d.weights)


def test_lexicon_head_nouns_of_every_composition() -> None:
    """The rendered name of every composition ("large metal storage furniture") decomposes exactly."""
    for comp in COMPOSITIONS:
        text = "the " + comp.name.replace("_", " ")
        text = text.replace("wood ", "wooden ")
        d = lexicon_decompose(text)
        missing, extra = match_result(d, comp.attributes)
        assert not missing and not extra, (text, d.weights)


def test_lexicon_deterministic_and_pure() -> None:
    q = "a tall glossy cabinet, preferably not metal, in the hallway"
    a, b = lexicon_decompose(q), lexicon_decompose(q)
    assert a == b and a.to_json() == b.to_json()
    assert json.dumps(a.to_json()) == json.dumps(b.to_json())


def test_tokenize() -> None:
    assert tokenize("Non-wooden, isn't it?") == ["non", "wooden", ",", "is", "not", "it", "?"]
    assert tokenize("smallish") == ["small", "ish"]
    assert tokenize("metal/wood") == ["metal", "or", "wood"]
    assert tokenize("Décor") == ["decor"]


def test_lexicon_is_numpy_free() -> None:
    import subprocess
    import sys

    code = (
        "import sys; import frame_retrieval.queries as q; q.lexicon_decompose('a wooden table'); "
        "print('numpy' in sys.modules, 'torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


# --- Decomposition, registry, oracle ---------------------------------------------------------------------------
def test_decomposition_validation_and_json() -> None:
    d = Decomposition(weights={"mat_wood": 0.8, "cat_table": 1.0}, exclusions={"mat_metal": 1.0}, backend="x")
    assert list(d.weights) == ["cat_table", "mat_wood"]  # vocabulary order
    j = d.to_json()
    assert set(j) == {"weights", "exclusions", "unknown", "note", "backend"}
    assert Decomposition.from_json(j) == d
    with pytest.raises(ValueError, match="mat_wod"):
        Decomposition(weights={"mat_wod": 1.0})
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        Decomposition(weights={"mat_wood": 0.0})
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        Decomposition(exclusions={"mat_wood": 1.5})
    with pytest.raises(ValueError, match="Unexpected"):
        Decomposition.from_json({"weights": {}, "scores": 1})


def test_registry() -> None:
    assert list_decomposers() == ("lexicon", "target", "llm", "oracle")
    lex = get_decomposer("lexicon")
    assert isinstance(lex, Decomposer) and lex.name == "lexicon"
    assert [d.weights for d in lex.decompose_many(["a chair", "a bed"])] == [{"cat_chair": 1.0}, {"cat_bed": 1.0}]
    with pytest.raises(ValueError, match="Did you mean 'lexicon'"):
        get_decomposer("lexicn")


def test_oracle() -> None:
    o = get_decomposer("oracle")
    d = o.decompose("large_metal_storage_furniture")
    assert d.weights == {"super_storage_furniture": 1.0, "size_large": 1.0, "mat_metal": 1.0}
    assert d.backend == "oracle" and d.exclusions == {}
    assert [x.weights for x in o.decompose_many(["chair", "wood_table"])] == [
        {"cat_chair": 1.0}, {"cat_table": 1.0, "mat_wood": 1.0}]
    with pytest.raises(ValueError, match="Did you mean 'wood_table'"):
        o.decompose("wod_table")
    for comp in COMPOSITIONS:
        assert set(o.decompose(comp.name).weights) == set(comp.attributes)


# --- evaluation against a protocol's query forms ---------------------------------------------------------------
@pytest.fixture
def queries_dir(tmp_path: Path) -> Path:
    doc = {
        "format": "frame-protocol-queries",
        "version": 1,
        "queries": {
            "wood_table": [
                {"query_id": "wood_table/q00", "text": "Find the wooden table.", "kind": "direct"},
                {"query_id": "wood_table/q01", "text": "the table crafted from timber", "kind": "indirect"},
                {"query_id": "wood_table/q02", "text": "a table with a frobnicated top", "kind": "indirect"},
            ],
            "chair": [
                {"query_id": "chair/q00", "text": "the chair", "kind": "direct"},
                {"query_id": "chair/q01", "text": "a wooden chair", "kind": "direct"},
            ],
        },
    }
    (tmp_path / "queries.json").write_text(json.dumps(doc))
    return tmp_path


def test_evaluate_on_handwritten_queries(queries_dir: Path) -> None:
    q = load_protocol_queries(queries_dir)
    r = evaluate_decomposer(q, get_decomposer("lexicon"))
    assert r["n_queries"] == 5 and r["n_exact"] == 3
    assert r["exact_match"] == pytest.approx(0.6)
    assert r["per_class"]["C1"] == {"n": 2, "exact": 1, "exact_match": 0.5}
    assert r["per_class"]["C2"] == {"n": 3, "exact": 2, "exact_match": pytest.approx(2 / 3)}
    assert r["per_kind"]["direct"]["exact"] == 2 and r["per_kind"]["indirect"]["exact"] == 1
    fails = {f["query_id"]: f for f in r["failures"]}
    assert fails["wood_table/q02"]["missing"] == ["mat_wood"]
    assert fails["chair/q01"]["extra"] == ["mat_wood"]


def test_evaluate_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        load_protocol_queries(tmp_path / "nope")
    with pytest.raises(ValueError, match=r"neither protocol\.json nor queries\.json"):
        load_protocol_queries(tmp_path)
    (tmp_path / "queries.json").write_text(json.dumps({"queries": {"woodtable": [{"text": "x"}]}}))
    with pytest.raises(ValueError, match="Unknown composition"):
        evaluate_decomposer(load_protocol_queries(tmp_path), get_decomposer("lexicon"))


def test_evaluate_on_generated_query_forms() -> None:
    """Runs over the protocol's own template query forms (no threshold: the figure is reported, not tuned)."""
    from frame_retrieval.protocol import generate_all_query_forms

    q = {k: [f.to_json() for f in v] for k, v in generate_all_query_forms().items()}
    r = evaluate_decomposer(q, get_decomposer("lexicon"))
    assert r["n_queries"] == 600
    assert set(r["per_class"]) == {"C1", "C2", "C3", "C4", "C5", "C6"}
    assert r["n_exact"] + len(r["failures"]) == 600


# --- CLI ---------------------------------------------------------------------------------------------------------
runner = CliRunner()


def test_cli_single_json() -> None:
    res = runner.invoke(app, ["decompose", "a wooden table, preferably not metal", "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert obj == {
        "weights": {"cat_table": 1.0, "mat_wood": 1.0},
        "exclusions": {"mat_metal": 0.8},
        "unknown": [],
        "note": "",
        "backend": "lexicon",
    }


def test_cli_single_readable() -> None:
    res = runner.invoke(app, ["decompose", "a glossy table"])
    assert res.exit_code == 0
    assert res.stdout.strip() == "a glossy table -> cat_table=1, roughness_glossy=1"
    res = runner.invoke(app, ["decompose", "hello"])
    assert "(nothing)" in res.stdout and NOTE_NOTHING_RECOGNISED in res.stdout


def test_cli_file_order(tmp_path: Path) -> None:
    queries = ["a bed", "", "a metal chair", "something to sit on", "in the kitchen"]
    f = tmp_path / "q.txt"
    f.write_text("\n".join(queries) + "\n")
    res = runner.invoke(app, ["decompose", "--file", str(f), "--json"])
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in res.stdout.splitlines()]
    assert [x["weights"] for x in lines] == [
        {"cat_bed": 1.0}, {"cat_chair": 1.0, "mat_metal": 1.0}, {"super_seating_furniture": 1.0}, {}]
    assert lines[-1]["note"] == NOTE_NOTHING_RECOGNISED


def test_cli_oracle_and_errors(tmp_path: Path) -> None:
    res = runner.invoke(app, ["decompose", "metal_chair", "--backend", "oracle", "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout)["weights"] == {"cat_chair": 1.0, "mat_metal": 1.0}
    res = runner.invoke(app, ["decompose", "metl_chair", "--backend", "oracle"])
    assert res.exit_code == 2 and "Did you mean 'metal_chair'" in res.output
    res = runner.invoke(app, ["decompose", "x", "--backend", "lexcon"])
    assert res.exit_code == 2 and "Did you mean 'lexicon'" in res.output
    res = runner.invoke(app, ["decompose"])
    assert res.exit_code == 2 and "exactly one of" in res.output
    res = runner.invoke(app, ["decompose", "--file", str(tmp_path / "missing.txt")])
    assert res.exit_code == 2 and "does not exist" in res.output


def test_cli_eval_protocol(queries_dir: Path) -> None:
    res = runner.invoke(app, ["decompose", "--eval-protocol", str(queries_dir), "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert obj["n_queries"] == 5 and obj["n_exact"] == 3 and len(obj["failures"]) == 2
    res = runner.invoke(app, ["decompose", "--eval-protocol", str(queries_dir), "--verbose"])
    assert res.exit_code == 0
    assert "exact match 60.0% (3/5)" in res.stdout and "[wood_table/q02]" in res.stdout
