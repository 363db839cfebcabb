"""Tests for frame_retrieval.attributes: every rule and threshold, synonyms, and real ProcTHOR / HSSD names."""

from __future__ import annotations

import json

import pytest

from frame_retrieval import vocab
from frame_retrieval.attributes import (
    CATEGORY_SYNONYMS,
    GLOSSY_MAX_ROUGHNESS,
    LARGE_MIN_EXTENT,
    LOW_MAX_ASPECT,
    LOW_MAX_HEIGHT,
    MATTE_MIN_ROUGHNESS,
    METALLIC_MIN_SHARE,
    METALLIC_MIN_VALUE,
    SMALL_MAX_EXTENT,
    TALL_MIN_HEIGHT,
    WIDE_MIN_WIDTH,
    AssetMeta,
    MaterialPart,
    classify_material_name,
    fine_category,
    label_asset,
    label_hssd_detection,
    material_from_product_name,
    material_labels,
    pbr_labels,
    procthor_asset_meta,
    size_labels,
    super_category,
)
from shared_data import SHARED_DATA

SHARED = SHARED_DATA
EPS = 1e-9


def _sizes(w: float, d: float, h: float) -> set[str]:
    return {k for k, v in size_labels((w, d, h)).items() if v}


# ---------------------------------------------------------------- categories


@pytest.mark.parametrize(
    ("label", "fine"),
    [
        # HSSD main_category values
        ("chair", "cat_chair"),
        ("chest_of_drawers", "cat_chest_of_drawers"),
        ("potted_plant", "cat_potted_plant"),
        ("ceiling_lamp", "cat_ceiling_lamp"),
        ("shelves", "cat_shelves"),
        ("picture", "cat_picture"),
        # ProcTHOR object types
        ("ArmChair", "cat_chair"),
        ("Sofa", "cat_couch"),
        ("DiningTable", "cat_table"),
        ("CoffeeTable", "cat_table"),
        ("SideTable", "cat_table"),
        ("ShelvingUnit", "cat_shelves"),
        ("HousePlant", "cat_potted_plant"),
        ("FloorLamp", "cat_floor_lamp"),
        ("DeskLamp", "cat_table_lamp"),
        ("Dresser", "cat_chest_of_drawers"),
        ("CounterTop", "cat_counter"),
        ("Painting", "cat_picture"),
        ("Blinds", "cat_curtain"),
        # spelling variants
        ("Dining Table", "cat_table"),
        ("  dining-table ", "cat_table"),
        ("rug", "cat_carpet"),
        # out of vocabulary
        ("Desk", None),
        ("Television", None),
        ("Toilet", None),
        ("vase", None),
        ("Sapporo Shelving", None),
    ],
)
def test_fine_category(label: str, fine: str | None) -> None:
    assert fine_category(label) == fine


def test_every_vocabulary_category_maps_to_itself_and_synonyms_are_valid() -> None:
    for cat in vocab.FINE_CATEGORIES:
        assert fine_category(cat.removeprefix("cat_")) == cat
    assert set(CATEGORY_SYNONYMS.values()) <= set(vocab.FINE_CATEGORIES)


@pytest.mark.parametrize(
    ("label", "sup"),
    [
        ("chair", "super_seating_furniture"),
        ("Sofa", "super_seating_furniture"),
        ("Dresser", "super_storage_furniture"),
        ("toilet", "super_bathroom_fixtures"),
        ("sink", "super_bathroom_fixtures"),
        ("bathtub", "super_bathroom_fixtures"),
        ("shower", "super_bathroom_fixtures"),
        ("bench", "super_seating_furniture"),
        ("Ottoman", "super_seating_furniture"),
        ("Desk", "super_support_furniture"),
        ("TVStand", "super_support_furniture"),
        ("flower", "super_plant"),
        ("vase", None),
        ("Television", None),
        ("picture_frame", None),
        ("storage_furniture", "super_storage_furniture"),
    ],
)
def test_super_category(label: str, sup: str | None) -> None:
    assert super_category(label) == sup


def test_super_category_follows_vocab_map_for_every_fine_category() -> None:
    for fine, sup in vocab.FINE_TO_SUPER.items():
        assert super_category("anything", fine) == sup
    with pytest.raises(ValueError, match="not a vocabulary fine category"):
        super_category("chair", "cat_sofa")


def test_label_asset_categories_are_closed_world_and_raw_super_is_used_for_oov() -> None:
    labels = label_asset(AssetMeta("a", "Sofa", None))
    assert [c for c in vocab.FINE_CATEGORIES if labels[c]] == ["cat_couch"]
    assert [s for s in vocab.SUPER_CATEGORIES if labels[s]] == ["super_seating_furniture"]
    oov = label_asset(AssetMeta("b", "vase", None))
    assert not any(oov[c] for c in vocab.FINE_CATEGORIES + vocab.SUPER_CATEGORIES)
    raw = label_asset(AssetMeta("c", "mystery", None, super_category="storage_furniture"))
    assert raw["super_storage_furniture"] and not raw["cat_cabinet"]
    # a vocabulary fine category wins over a contradicting raw super label
    assert label_asset(AssetMeta("d", "chair", None, super_category="decor"))["super_seating_furniture"]


# ---------------------------------------------------------------- sizes


def test_size_labels_returns_six_keys_or_empty() -> None:
    assert set(size_labels((1.0, 1.0, 1.0))) == set(vocab.SIZES)
    assert size_labels(None) == {}


def test_small_medium_large_boundaries_and_exclusivity() -> None:
    s = SMALL_MAX_EXTENT
    big = LARGE_MIN_EXTENT
    assert "size_small" in _sizes(s - EPS, 0.1, 0.1)
    assert "size_medium" in _sizes(s, 0.1, 0.1)
    assert "size_medium" in _sizes(0.1, 0.1, big - EPS)  # height counts as an extent too
    assert "size_large" in _sizes(0.1, big, 0.1)  # depth counts (axes are not ordered)
    for dims in [(0.1, 0.1, 0.1), (s, s, s), (1.0, 0.5, 0.3), (big, 0.2, 0.2), (5.0, 3.0, 0.01)]:
        labels = size_labels(dims)
        assert sum(labels[k] for k in ("size_small", "size_medium", "size_large")) == 1


def test_tall_boundaries() -> None:
    assert "size_tall" in _sizes(0.5, 0.5, TALL_MIN_HEIGHT)
    assert "size_tall" not in _sizes(0.5, 0.5, TALL_MIN_HEIGHT - EPS)
    # must be taller than wide (the larger horizontal extent)
    assert "size_tall" not in _sizes(0.5, 2.0, 2.0)
    assert "size_tall" in _sizes(0.5, 1.99, 2.0)


def test_low_boundaries() -> None:
    h = LOW_MAX_HEIGHT - EPS
    assert "size_low" in _sizes(h / LOW_MAX_ASPECT, 0.1, h)  # exactly twice as wide as tall
    assert "size_low" not in _sizes(h / LOW_MAX_ASPECT - 0.01, 0.1, h)
    assert "size_low" not in _sizes(2.0, 1.0, LOW_MAX_HEIGHT)
    assert "size_low" not in _sizes(0.12, 0.12, 0.09)  # a mug is small, not low
    assert {"size_low", "size_large", "size_wide"} <= _sizes(3.0, 2.0, 0.01)  # a big carpet


def test_wide_boundaries() -> None:
    assert "size_wide" in _sizes(WIDE_MIN_WIDTH, 0.5, 0.8)
    assert "size_wide" in _sizes(0.5, WIDE_MIN_WIDTH, 0.8)
    assert "size_wide" not in _sizes(WIDE_MIN_WIDTH - EPS, 0.5, 3.0)


@pytest.mark.parametrize("dims", [(1.0, 1.0), (1.0, -0.1, 1.0), (float("nan"), 1.0, 1.0), (0.0, 0.0, 0.0), ("a", 1, 1)])
def test_size_labels_rejects_bad_dims(dims: tuple) -> None:
    with pytest.raises(ValueError, match="dims"):
        size_labels(dims)


# ---------------------------------------------------------------- materials


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("Oak_Veneer_Mat", {"mat_wood"}),
        ("Brushed_Steel", {"mat_metal"}),
        ("Linen_Weave", {"mat_fabric"}),
        ("Wall_Mirror_Mat", {"mat_mirror"}),
        ("Leather2", {"mat_leather"}),
        ("HotelCarpet3", {"mat_rug"}),
        ("Porcelain_White_Mat", {"mat_ceramic"}),
        ("Walnut", {"mat_wood"}),
        ("Chrome_Trim", {"mat_metal"}),
        ("Velvet_Blue", {"mat_fabric"}),
        ("Wool_Pile_Grey", {"mat_rug"}),
        ("Wool_Throw", {"mat_fabric"}),
        ("SMOOTHWOODWood2", {"mat_wood"}),
        ("Pan_Primary4_Mat (CastIron)", {"mat_metal"}),
        ("GREENMETAL", {"mat_metal"}),
        ("plywood_board", {"mat_wood"}),
        ("Aluminium_Frame", {"mat_metal"}),
        ("Upholstery_Seat", {"mat_fabric"}),
        # tricky names (documented decisions)
        ("Wood_Grain_Plastic", set()),
        ("WoodGrain_Brown", {"mat_wood"}),
        ("FakeLeather", {"mat_leather"}),
        ("Faux_Leather_Vinyl", set()),
        ("CreamMarbleTiles", set()),
        ("bathroomTilesBlue", {"mat_ceramic"}),
        ("Carpet8TILED", {"mat_rug"}),
        ("Pillow_DefaultMaterial_MetallicSmoothness", {"mat_fabric"}),
        ("GlassMetallicSmoothness", set()),
        ("Metallic_Paint", set()),
        ("RobinEgg", set()),
        ("Pineapple", set()),
        ("Tinted_Glass", set()),
        ("Boxwood_Leaves", set()),
        ("Primary1_Mat", set()),
    ],
)
def test_material_keyword_rules(name: str, expected: set[str]) -> None:
    assert set(classify_material_name(name).vocab) == expected


def test_recognised_other_materials() -> None:
    assert classify_material_name("Wood_Grain_Plastic").other == {"plastic"}
    assert classify_material_name("CreamMarbleTiles").other == {"stone"}
    assert classify_material_name("Glass_Frosted_Mat").recognised
    assert not classify_material_name("Primary1_Mat").recognised


def test_material_labels_closed_world() -> None:
    labels = material_labels(["Oak_Veneer_Mat", "Brushed_Steel"])
    assert set(labels) == set(vocab.MATERIALS)
    assert {m for m, v in labels.items() if v} == {"mat_wood", "mat_metal"}
    with pytest.raises(ValueError, match="at least one"):
        material_labels([])
    with pytest.raises(TypeError, match="sequence"):
        material_labels("Oak")


def test_label_asset_materials_closed_world_only_when_every_part_is_recognised() -> None:
    full = label_asset(AssetMeta("a", "chair", None, (MaterialPart("Oak"), MaterialPart("Glass"))))
    assert (
        full["mat_wood"] is True and full["mat_metal"] is False and len([k for k in full if k.startswith("mat_")]) == 7
    )
    partial = label_asset(AssetMeta("b", "chair", None, (MaterialPart("Oak"), MaterialPart("Primary1_Mat"))))
    assert {k: v for k, v in partial.items() if k.startswith("mat_")} == {"mat_wood": True}
    unknown = label_asset(AssetMeta("c", "chair", None, (MaterialPart("Primary1_Mat"),)))
    assert not any(k.startswith("mat_") for k in unknown)
    # a part with zero surface share is ignored
    zero = label_asset(AssetMeta("d", "chair", None, (MaterialPart("Oak"), MaterialPart("Steel", weight=0.0))))
    assert zero["mat_metal"] is False


@pytest.mark.parametrize(
    ("name", "positives"),
    [
        ("Black Metal + Glass Bar Cart", {"mat_metal"}),
        ("Moroccan Leather Pouffe", {"mat_leather"}),
        ("Oxford Oak Basket Chest", {"mat_wood"}),
        (
            "Kitchen Roll Holder Made From Polished Stainless Steel With A Natural Sheesham Wood Base",
            {"mat_metal", "mat_wood"},
        ),
        ("Swoop Black Marble Bookends Set Of 2", set()),  # names a material outside the vocabulary
    ],
)
def test_product_name_names_a_material(name: str, positives: set[str]) -> None:
    labels = material_from_product_name(name)
    assert set(labels) == set(vocab.MATERIALS)
    assert {m for m, v in labels.items() if v} == positives


@pytest.mark.parametrize(
    "name",
    [
        "Aston Dining Table",
        "Pineapple, gold",
        "Chancery Towel Ring, Rose Gold",
        "SOAP DISPENSER",
        "Vipp Toilet Paper Holder",
        "Diamond Pillow",
        "Bamboo Plant",
        'APPLE iMac 5K 27"',
    ],
)
def test_product_name_unknown_when_no_material_is_named(name: str) -> None:
    assert material_from_product_name(name) == {}


def test_product_name_uses_material_words_not_object_nouns() -> None:
    assert material_from_product_name("Jacquard Diamond Pillow")["mat_fabric"] is True  # jacquard: a weave
    assert classify_material_name("Diamond_Pillow_Mat", "shader").vocab == {"mat_fabric"}  # shader: the pillow's cloth
    assert material_from_product_name("Diamond Pillow") == {}


# ---------------------------------------------------------------- PBR


def test_roughness_boundaries_and_dead_zone() -> None:
    assert pbr_labels([MaterialPart("a", roughness=MATTE_MIN_ROUGHNESS)])["roughness_matte"] is True
    assert pbr_labels([MaterialPart("a", roughness=MATTE_MIN_ROUGHNESS - EPS)])["roughness_matte"] is False
    assert pbr_labels([MaterialPart("a", roughness=GLOSSY_MAX_ROUGHNESS)])["roughness_glossy"] is True
    assert pbr_labels([MaterialPart("a", roughness=GLOSSY_MAX_ROUGHNESS + EPS)])["roughness_glossy"] is False
    mid = pbr_labels([MaterialPart("a", roughness=(GLOSSY_MAX_ROUGHNESS + MATTE_MIN_ROUGHNESS) / 2)])
    assert mid == {"roughness_matte": False, "roughness_glossy": False}


def test_roughness_is_surface_weighted() -> None:
    parts = [MaterialPart("a", roughness=0.9, weight=3.0), MaterialPart("b", roughness=0.1, weight=1.0)]  # mean 0.7
    assert pbr_labels(parts)["roughness_matte"] is True
    parts = [MaterialPart("a", roughness=0.9, weight=1.0), MaterialPart("b", roughness=0.1, weight=3.0)]  # mean 0.3
    assert pbr_labels(parts)["roughness_glossy"] is True


def test_pbr_unknown_keys_are_omitted() -> None:
    assert pbr_labels([MaterialPart("a")]) == {}
    # roughness known on only 1/3 of the surface -> unknown
    assert "roughness_matte" not in pbr_labels([MaterialPart("a", roughness=0.9), MaterialPart("b", weight=2.0)])


def test_metallic_value_and_share_thresholds() -> None:
    assert pbr_labels([MaterialPart("a", metallic=METALLIC_MIN_VALUE)])["metallic"] is True
    assert pbr_labels([MaterialPart("a", metallic=METALLIC_MIN_VALUE - EPS)])["metallic"] is False
    share = METALLIC_MIN_SHARE
    just = [MaterialPart("m", metallic=1.0, weight=share), MaterialPart("w", metallic=0.0, weight=1 - share)]
    assert pbr_labels(just)["metallic"] is True
    below = [MaterialPart("m", metallic=1.0, weight=share / 2), MaterialPart("w", metallic=0.0, weight=1 - share / 2)]
    assert pbr_labels(below)["metallic"] is False
    # a metal part found is enough even when the others are unknown
    assert pbr_labels([MaterialPart("m", metallic=1.0), MaterialPart("x")])["metallic"] is True
    assert "metallic" not in pbr_labels([MaterialPart("m", metallic=0.0), MaterialPart("x", weight=3.0)])


@pytest.mark.parametrize("kw", [{"roughness": 1.5}, {"metallic": -0.1}, {"weight": -1.0}, {"roughness": float("nan")}])
def test_material_part_validation(kw: dict) -> None:
    with pytest.raises(ValueError, match="MaterialPart"):
        MaterialPart("x", **kw)


def test_label_asset_full_example() -> None:
    meta = AssetMeta(
        asset_id="w1",
        category="DiningTable",
        dims=(1.8, 0.9, 0.75),
        materials=(MaterialPart("Oak_Veneer_Mat", 0.3, 0.0, 0.8), MaterialPart("Brushed_Steel", 0.4, 1.0, 0.2)),
        articulatable=False,
    )
    labels = label_asset(meta)
    assert set(labels) <= set(vocab.ATTRIBUTES)
    positives = {k for k, v in labels.items() if v}
    assert positives == {
        "cat_table",
        "super_support_furniture",
        "size_large",
        "size_wide",
        "mat_wood",
        "mat_metal",
        "roughness_glossy",
        "metallic",
    }
    assert labels["articulatable"] is False and labels["size_tall"] is False
    assert "articulatable" not in label_asset(AssetMeta("x", "chair", None))


def test_asset_meta_validation() -> None:
    with pytest.raises(ValueError, match="asset_id"):
        AssetMeta("", "chair", None)
    with pytest.raises(ValueError, match="dims"):
        AssetMeta("a", "chair", (1.0, -1.0, 1.0))
    with pytest.raises(TypeError, match="MaterialPart"):
        AssetMeta("a", "chair", None, ("Oak",))  # type: ignore[arg-type]


# ---------------------------------------------------------------- real data (skipped without ../shared/data)

procthor = pytest.mark.skipif(not (SHARED / "procthor" / "asset-database.json").is_file(), reason="no ProcTHOR data")
hssd = pytest.mark.skipif(not (SHARED / "hssd-mini" / "scenes").is_dir(), reason="no hssd-mini data")


@procthor
def test_real_procthor_material_names_sample() -> None:
    groups = json.loads((SHARED / "procthor" / "material-database.json").read_text())
    # a fixed sample of real names from ProcTHOR's material groups
    expected = {
        "RoboTHOR_Sofa_Alrid_Fabric_Mat": {"mat_fabric"},
        "Brass_Mat": {"mat_metal"},
        "GenericStainlessSteel": {"mat_metal"},
        "DarkWoodPlanks": {"mat_wood"},
        "TexturesCom_WoodFine0031_1_seamless_S": {"mat_wood"},
        "Rug318": {"mat_rug"},
        "Porcelain_Off_White_Mat": {"mat_ceramic"},
        "CeramicTiles1": {"mat_ceramic"},
        "Leather 2": {"mat_leather"},
        "transitional-upholstery-fabric": {"mat_fabric"},
        "BlackFabirc": {"mat_fabric"},
        "WhileMarbleTiles": set(),
        "Glass_Detailed_Tinted_Mat": set(),
        "YellowPlasticScratched": set(),
        "SofaChair_velvet.001_AlbedoTransparency": {"mat_fabric"},
    }
    all_names = {n for names in groups.values() for n in names}
    for name, mats in expected.items():
        assert name in all_names, f"{name} is no longer in material-database.json"
        assert set(classify_material_name(name).vocab) == mats, name
    # ProcTHOR's own grouping: our rules agree on most of its Metal and Fabric names
    metal = groups["Metal"]
    assert sum("mat_metal" in classify_material_name(n).vocab for n in metal) / len(metal) > 0.9


@procthor
def test_real_procthor_assets_label() -> None:
    db = json.loads((SHARED / "procthor" / "asset-database.json").read_text())
    sofa = procthor_asset_meta(db["Sofa"][0])
    labels = label_asset(sofa)
    assert labels["cat_couch"] and labels["super_seating_furniture"] and labels["mat_fabric"]
    assert sofa.dims is not None and sofa.dims[2] == pytest.approx(db["Sofa"][0]["boundingBox"]["y"])  # y is up
    fridge = label_asset(procthor_asset_meta(db["Fridge"][0]))
    assert fridge["articulatable"] is True  # CanOpen
    for t in db:
        fine_category(t)  # every object type is accepted (mapped or out of vocabulary)


@hssd
def test_real_hssd_product_names_and_sizes() -> None:
    scene = json.loads((SHARED / "hssd-mini" / "scenes" / "102344193.json").read_text())
    dets = scene["detections"]
    labelled = [label_hssd_detection(d) for d in dets if d["label"] not in ("wall", "window", "door")]
    assert all(set(lab) >= set(vocab.SIZES) for lab in labelled)
    names = {
        d["labels"][1]
        for f in (SHARED / "hssd-mini" / "scenes").glob("*.json")
        for d in json.loads(f.read_text())["detections"]
        if d.get("labels") and len(d["labels"]) > 1
    }
    sample = {
        "Black Metal + Glass Bar Cart": {"mat_metal"},
        "Moroccan Leather Pouffe": {"mat_leather"},
        "Oxford Oak Basket Chest": {"mat_wood"},
        "Timothy Mirror": {"mat_mirror"},
        "Gobi Rug": {"mat_rug"},
        "SHORT CERAMIC DARK GREY VASE": {"mat_ceramic"},
        "Columbia Upholstered Office Chair": {"mat_fabric"},
    }
    for name, mats in sample.items():
        if name not in names:
            continue  # the name may sit in a raw label rather than labels[1]
        labels = material_from_product_name(name)
        assert {m for m, v in labels.items() if v} == mats, name
    assert material_from_product_name("Aston Dining Table") == {}
    known = sum(bool(material_from_product_name(n)) for n in names) / len(names)
    assert 0.05 < known < 0.5  # "a minority of objects" (issue 5)
