"""The lexicon's sentence rules: motion goals, leading locatives, multi-sentence descriptions, function phrases and
out-of-vocabulary target nouns. Every case states the exact weights and exclusions (nothing else may appear), and
the negative cases check that an anchor is never read as the target."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.queries import NOTE_NOTHING_RECOGNISED, lexicon_decompose
from frame_retrieval.queries.lexicon import NOTE_TARGET_UNKNOWN, explain

Case = tuple[str, dict[str, float], dict[str, float]]


def _check(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    d = lexicon_decompose(query)
    assert d.weights == pytest.approx(weights) and set(d.weights) == set(weights), (query, d.weights)
    assert d.exclusions == pytest.approx(exclusions) and set(d.exclusions) == set(exclusions), (query, d.exclusions)


# --- 1. motion verbs: "walk over to X" names X, the target --------------------------------------------------------
MOTION: list[Case] = [
    ("walk over to the chair", {"cat_chair": 1.0}, {}),
    ("head over to the lamp", {"super_lighting": 1.0}, {}),
    ("Could you go over to the wooden cabinet?", {"cat_cabinet": 1.0, "mat_wood": 1.0}, {}),
    ("make your way over to the tall bookcase", {"cat_shelves": 1.0, "size_tall": 1.0}, {}),
    ("come on over to the leather sofa", {"cat_couch": 1.0, "mat_leather": 1.0}, {}),
    ("run back over to the bed", {"cat_bed": 1.0}, {}),
    ("head back to the glossy table", {"cat_table": 1.0, "roughness_glossy": 1.0}, {}),
    ("walk up to the mirror", {"cat_mirror": 1.0}, {}),
    ("move across to the small stool", {"cat_stool": 1.0, "size_small": 1.0}, {}),
    ("step over to the cabinet, not the wooden one", {"cat_cabinet": 1.0}, {"mat_wood": 1.0}),
    # a path passed on the way ends at the goal: the path's objects are anchors
    ("walk past the bed to the chair", {"cat_chair": 1.0}, {}),
    ("go around the sofa to the floor lamp", {"cat_floor_lamp": 1.0}, {}),
    ("walk across the room to the tall lamp", {"super_lighting": 1.0, "size_tall": 1.0}, {}),
    ("walk over the rug to the metal chair", {"cat_chair": 1.0, "mat_metal": 1.0}, {}),
    # the goal's own location phrase still names an anchor
    ("walk over to the chair next to the bed", {"cat_chair": 1.0}, {}),
    ("head over to the lamp by the wooden sofa", {"super_lighting": 1.0}, {}),
]


@pytest.mark.parametrize(("query", "weights", "exclusions"), MOTION, ids=[c[0] for c in MOTION])
def test_motion_goal_is_the_target(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    _check(query, weights, exclusions)


def test_motion_verb_with_an_object_moves_it_to_a_destination() -> None:
    # the verb's object is the target; its goal is where it goes, a location
    _check("move the lamp over to the table", {"super_lighting": 1.0}, {})
    _check("bring the wooden chair back to the sofa", {"cat_chair": 1.0, "mat_wood": 1.0}, {})
    _check("push the small stool to the counter", {"cat_stool": 1.0, "size_small": 1.0}, {})
    # an object that is not an attribute ("me") leaves the goal as the target
    _check("take me over to the wooden chair", {"cat_chair": 1.0, "mat_wood": 1.0}, {})
    _check("guide me to the mirror", {"cat_mirror": 1.0}, {})


def test_motion_goal_before_a_search_is_a_waypoint() -> None:
    # "go to X and find Y": Y is the target, X a waypoint
    _check("go to the table and find the lamp", {"super_lighting": 1.0}, {})
    _check("walk towards the bed and find the small lamp on the nightstand.", {"super_lighting": 1.0, "size_small": 1.0}, {})
    _check("walk to the wooden table and then get the glossy chair next to it", {"cat_chair": 1.0, "roughness_glossy": 1.0}, {})
    _check("go to the bed and look for a tall lamp", {"super_lighting": 1.0, "size_tall": 1.0}, {})
    d = lexicon_decompose("head over to the sofa, then grab the cushion")
    assert d.weights == {} and d.unknown == ["cushion"]
    # no object of its own after the verb: the goal stays the target
    _check("walk to the cabinet and open it", {"cat_cabinet": 1.0}, {})
    # no search verb: a plain conjunction keeps both
    _check("go to the table and the chair", {"cat_table": 1.0, "cat_chair": 1.0}, {})


def test_over_without_a_motion_verb_is_still_a_location() -> None:
    # no motion verb: "over the table" names an anchor, as before
    _check("the lamp over the table", {"super_lighting": 1.0}, {})
    _check("a picture hanging over the bed", {"cat_picture": 1.0}, {})
    _check("the chair is over by the window", {"cat_chair": 1.0}, {})
    # "over" with a motion verb but no goal after it is a path: the rug is passed, not asked for
    _check("walk over the rug", {}, {})


def test_motion_particle_is_reported_by_explain() -> None:
    kinds = {phrase: kind for phrase, kind, _ in explain("walk over to the chair")}
    assert kinds["over"] == "filler" and kinds["chair"] == "attr"
    kinds = {phrase: kind for phrase, kind, _ in explain("the lamp over the table")}
    assert kinds["over"] == "loc"


# --- 2. sentence-initial locatives ----------------------------------------------------------------------------------
LEADING: list[Case] = [
    ("in the middle of the room, it is the chair to the left", {"cat_chair": 1.0}, {}),
    ("in the middle of the room it is the chair to the left", {"cat_chair": 1.0}, {}),
    ("in the corner of the room there is a wooden chair", {"cat_chair": 1.0, "mat_wood": 1.0}, {}),
    ("next to the bed there's a small lamp", {"super_lighting": 1.0, "size_small": 1.0}, {}),
    ("on the table is a glossy lamp", {"super_lighting": 1.0, "roughness_glossy": 1.0}, {}),
    ("behind the couch stands a floor lamp", {"cat_floor_lamp": 1.0}, {}),
    ("next to the sofa you will find a small table", {"cat_table": 1.0, "size_small": 1.0}, {}),
    ("on top of the dresser sits a mirror", {"cat_mirror": 1.0}, {}),
    ("under the window there are two metal chairs", {"cat_chair": 1.0, "mat_metal": 1.0}, {}),
    ("beside the wooden sofa, a tall plant", {"super_plant": 1.0, "size_tall": 1.0}, {}),
]


@pytest.mark.parametrize(("query", "weights", "exclusions"), LEADING, ids=[c[0] for c in LEADING])
def test_leading_locative_names_an_anchor(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    _check(query, weights, exclusions)


def test_location_phrase_ends_at_a_copula() -> None:
    # the predicate after the copula describes the subject, not the anchor
    _check("the chair next to the table is wooden", {"cat_chair": 1.0, "mat_wood": 1.0}, {})
    _check("the lamp on the table is tall", {"super_lighting": 1.0, "size_tall": 1.0}, {})


def test_compared_object_is_an_anchor() -> None:
    _check("a lamp taller than the bookcase", {"super_lighting": 1.0, "size_tall": 1.0}, {})
    _check("a table no bigger than the bed", {"cat_table": 1.0}, {"size_large": 1.0})
    # "rather than" stays a negation (its longer phrase wins over "than")
    _check("a chair, wooden rather than metal", {"cat_chair": 1.0, "mat_wood": 1.0}, {"mat_metal": 1.0})


def test_leading_locative_negative_cases() -> None:
    # a location alone names no target; its objects are never targets, nor reported as unknown
    _check("on the table", {}, {})
    _check("in the kitchen near the big sofa", {}, {})
    d = lexicon_decompose("in the kitchen near the fridge")
    assert d.weights == {} and d.unknown == [] and "fridge" not in d.note
    # a location after the target still names an anchor, whatever follows the anchor
    _check("a lamp next to the bed there", {"super_lighting": 1.0}, {})
    _check("the wooden chair near the sofa", {"cat_chair": 1.0, "mat_wood": 1.0}, {})


# --- 3. multi-sentence descriptions ---------------------------------------------------------------------------------
SENTENCES: list[Case] = [
    ("this desk is next to the bed. a chair is in front of this table.", {"super_support_furniture": 1.0}, {}),
    ("there is a brown wooden chair. it is next to the table.", {"cat_chair": 1.0, "mat_wood": 1.0}, {}),
    ("this is a leather sofa. a lamp is behind it.", {"cat_couch": 1.0, "mat_leather": 1.0}, {}),
    ("a wooden table. it is glossy.", {"cat_table": 1.0, "mat_wood": 1.0, "roughness_glossy": 1.0}, {}),
    ("this desk is next to the bed. this table is wooden.", {"super_support_furniture": 1.0, "mat_wood": 1.0}, {}),
    ("a chair is in the corner. the chair is made of leather.", {"cat_chair": 1.0, "mat_leather": 1.0}, {}),
    ("the tall cabinet. the mirror next to it is large.", {"cat_cabinet": 1.0, "size_tall": 1.0}, {}),
    ("a chair in the corner. another chair is metal.", {"cat_chair": 1.0}, {}),
    ("this is a bed. a small wooden chair is next to it.", {"cat_bed": 1.0}, {}),
    ("it is in the corner. it is a tall lamp. a sofa is next to it.", {"super_lighting": 1.0, "size_tall": 1.0}, {}),
    ("a table. preferably not metal.", {"cat_table": 1.0}, {"mat_metal": 0.8}),
    ("the stool is small! the bed beside it is not wooden.", {"cat_stool": 1.0, "size_small": 1.0}, {}),
    # a negated object in a later sentence is an exclusion for the target, not an anchor
    ("the bed. not the sofa.", {"cat_bed": 1.0}, {"cat_couch": 1.0}),
    ("a wooden chair. not the stool, and not metal.", {"cat_chair": 1.0, "mat_wood": 1.0}, {"cat_stool": 1.0, "mat_metal": 1.0}),
]


@pytest.mark.parametrize(("query", "weights", "exclusions"), SENTENCES, ids=[c[0] for c in SENTENCES])
def test_first_sentence_names_the_target(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    _check(query, weights, exclusions)


def test_anchor_sentence_adds_no_target_and_reports_nothing() -> None:
    d = lexicon_decompose("a lamp. a marble vase is next to it.")
    assert d.weights == {"super_lighting": 1.0} and d.unknown == [] and d.note == ""
    # the anchor's category, properties and negations are all dropped
    d = lexicon_decompose("the glossy cabinet. a chair is in front of it. the chair is not metal.")
    assert d.weights == {"cat_cabinet": 1.0, "roughness_glossy": 1.0} and d.exclusions == {}


def test_single_sentence_is_unchanged() -> None:
    # one sentence (a final full stop included): conjunctions of categories are kept as before
    _check("Find the wooden table.", {"cat_table": 1.0, "mat_wood": 1.0}, {})
    _check("a chair and a table", {"cat_chair": 1.0, "cat_table": 1.0}, {})


# --- 4a. function phrases -------------------------------------------------------------------------------------------
FUNCTIONS: list[Case] = [
    ("something wooden to sit on", {"super_seating_furniture": 1.0, "mat_wood": 1.0}, {}),
    ("something soft to lie down on", {"super_sleeping_furniture": 1.0}, {}),
    ("anything comfy to sleep on", {"super_sleeping_furniture": 1.0}, {}),
    ("something metal to store things in", {"super_storage_furniture": 1.0, "mat_metal": 1.0}, {}),
    ("a place to keep my things", {"super_storage_furniture": 1.0}, {}),
    ("something large to put things on", {"super_support_furniture": 1.0, "size_large": 1.0}, {}),
    ("something to put books on", {"super_support_furniture": 1.0}, {}),
    ("something to read by", {"super_lighting": 1.0}, {}),
    ("something to wash my hands in", {"super_bathroom_fixtures": 1.0}, {}),
    ("something to cover the window", {"super_curtain": 1.0}, {}),
    ("a low thing to sit on, preferably leather", {"super_seating_furniture": 1.0, "size_low": 1.0, "mat_leather": 0.8}, {}),
    ("something to sit on, not metal", {"super_seating_furniture": 1.0}, {"mat_metal": 1.0}),
]


@pytest.mark.parametrize(("query", "weights", "exclusions"), FUNCTIONS, ids=[c[0] for c in FUNCTIONS])
def test_function_phrase_gives_the_category(query: str, weights: dict[str, float], exclusions: dict[str, float]) -> None:
    _check(query, weights, exclusions)


def test_function_phrase_yields_to_a_named_object() -> None:
    # a named object keeps its own category; the function phrase is only its purpose
    _check("a rug to sit on", {"cat_carpet": 1.0}, {})
    _check("a couch to lie down on", {"cat_couch": 1.0}, {})
    _check("a cabinet to store things in", {"cat_cabinet": 1.0}, {})
    _check("a shelf to put plants on", {"cat_shelves": 1.0}, {})
    d = lexicon_decompose("a cushion to sit on")
    assert d.weights == {} and d.unknown == ["cushion"]
    # inside a location phrase it is an anchor
    _check("a lamp next to something to sit on", {"super_lighting": 1.0}, {})


# --- 4b. out-of-vocabulary target nouns -----------------------------------------------------------------------------
@pytest.mark.parametrize(("query", "noun"), [("vase", "vase"), ("a refrigerator", "refrigerator"), ("the TV", "tv"),
                                             ("two washing machines", "washing machines"), ("a red vase on the table", "vase")])
def test_unknown_target_noun_alone(query: str, noun: str) -> None:
    d = lexicon_decompose(query)
    assert d.weights == {} and d.exclusions == {}
    assert d.unknown == [noun]
    assert d.note == f"{NOTE_NOTHING_RECOGNISED}; not in the vocabulary: {noun}"


def test_unknown_target_noun_with_properties_warns() -> None:
    d = lexicon_decompose("a ceramic vase")
    assert d.weights == {"mat_ceramic": 1.0} and d.unknown == ["vase"]
    assert d.note == f"{NOTE_TARGET_UNKNOWN} (vase): ranked by its other attributes only (mat_ceramic)"
    d = lexicon_decompose("a fridge that is tall")
    assert d.weights == {"size_tall": 1.0} and d.unknown == ["fridge"] and d.note.startswith(NOTE_TARGET_UNKNOWN)
    # with a material word outside the vocabulary too, both are reported, the noun first in the warning
    d = lexicon_decompose("a big marble vase")
    assert d.weights == {"size_large": 1.0} and d.unknown == ["marble", "vase"]
    assert d.note.startswith(f"{NOTE_TARGET_UNKNOWN} (vase)") and d.note.endswith("not in the vocabulary: marble")


def test_unknown_noun_beside_a_known_category() -> None:
    # the vocabulary names one alternative: no warning, the unknown one is listed
    d = lexicon_decompose("a vase or a lamp")
    assert d.weights == {"super_lighting": 1.0} and d.unknown == ["vase"] and d.note == "not in the vocabulary: vase"


@pytest.mark.parametrize("query", ["a lamp next to the TV", "a table with a vase on it", "a tv cabinet",
                                   "a cabinet to keep plates in", "the sofa. a television is on the wall."])
def test_unknown_noun_that_is_not_the_target_is_not_reported(query: str) -> None:
    d = lexicon_decompose(query)
    assert d.unknown == [] and "not in the vocabulary" not in d.note and d.weights


def test_unknown_materials_of_anchors_are_not_reported() -> None:
    d = lexicon_decompose("a plastic chair near the marble counter")
    assert d.weights == {"cat_chair": 1.0} and d.unknown == ["plastic"] and d.note == "not in the vocabulary: plastic"


def test_cli_shows_unknown() -> None:
    res = CliRunner().invoke(app, ["decompose", "a ceramic vase", "--json"])
    assert res.exit_code == 0, res.output
    assert '"unknown": ["vase"]' in res.stdout and NOTE_TARGET_UNKNOWN in res.stdout


def test_oov_nouns_do_not_shadow_vocabulary_phrases() -> None:
    """No out-of-vocabulary noun is also an attribute phrase (the table build refuses that), and each one alone
    gives no attribute."""
    from frame_retrieval.queries import lexicon_data as D

    for raw in D.OOV_NOUNS:
        noun = raw.split("|")[0]
        d = lexicon_decompose(noun)
        assert d.weights == {} and d.unknown == [noun], (noun, d)
