from __future__ import annotations

from collections import Counter

from frame_retrieval import vocab


def test_attribute_counts_per_family() -> None:
    assert vocab.N_ATTRIBUTES == 47
    assert len(set(vocab.ATTRIBUTES)) == 47
    sizes = [len(v) for v in vocab.FAMILIES.values()]
    assert sizes == [19, 11, 6, 7, 2, 1, 1]


def test_every_attribute_name() -> None:
    expected = [
        "cat_chair",
        "cat_table",
        "cat_picture",
        "cat_couch",
        "cat_cabinet",
        "cat_ceiling_lamp",
        "cat_chest_of_drawers",
        "cat_mirror",
        "cat_bed",
        "cat_potted_plant",
        "cat_shelves",
        "cat_table_lamp",
        "cat_stool",
        "cat_curtain",
        "cat_counter",
        "cat_wardrobe",
        "cat_floor_lamp",
        "cat_wall_lamp",
        "cat_carpet",
        "super_storage_furniture",
        "super_seating_furniture",
        "super_decor",
        "super_lighting",
        "super_support_furniture",
        "super_floor_covering",
        "super_sleeping_furniture",
        "super_plant",
        "super_mirror",
        "super_curtain",
        "super_bathroom_fixtures",
        "size_small",
        "size_medium",
        "size_large",
        "size_tall",
        "size_low",
        "size_wide",
        "mat_metal",
        "mat_wood",
        "mat_fabric",
        "mat_mirror",
        "mat_leather",
        "mat_rug",
        "mat_ceramic",
        "roughness_matte",
        "roughness_glossy",
        "metallic",
        "articulatable",
    ]
    assert list(vocab.ATTRIBUTES) == expected
    assert set(vocab.PAPER_PROBE_AP) == set(expected)


def test_fine_to_super_covers_all_fine_categories() -> None:
    assert set(vocab.FINE_TO_SUPER) == set(vocab.FINE_CATEGORIES)
    assert set(vocab.FINE_TO_SUPER.values()) <= set(vocab.SUPER_CATEGORIES)


def test_composition_counts() -> None:
    comps = vocab.COMPOSITIONS
    assert len(comps) == 60
    assert len({c.name for c in comps}) == 60
    per_class = Counter(c.cls for c in comps)
    assert [per_class[k] for k in ("C1", "C2", "C3", "C4", "C5", "C6")] == [8, 7, 12, 4, 19, 10]
    assert sum(c.unseen for c in comps) == 17
    assert sum(not c.unseen for c in comps) == 43
    unseen = {c.name for c in comps if c.unseen}
    assert unseen == {
        "ceiling_lamp",
        "chair",
        "table",
        "fabric_chair",
        "medium_ceiling_lamp",
        "glossy_table",
        "glossy_storage_furniture",
        "large_storage_furniture",
        "medium_storage_furniture",
        "metal_storage_furniture",
        "tall_storage_furniture",
        "wide_storage_furniture",
        "wood_storage_furniture",
        "large_metal_storage_furniture",
        "medium_glossy_storage_furniture",
        "tall_metal_storage_furniture",
        "wide_wood_storage_furniture",
    }


def test_composition_structure_matches_class() -> None:
    for c in vocab.COMPOSITIONS:
        fams = [vocab.FAMILY_OF[a] for a in c.attributes]
        if c.cls == "C1":
            assert fams == ["fine_category"]
        elif c.cls == "C2":
            assert fams == ["fine_category", "material"]
        elif c.cls == "C3":
            assert fams == ["fine_category", "size"]
        elif c.cls == "C4":
            assert fams[0] == "fine_category" and fams[1] in ("roughness", "metallicity", "articulatability")
        elif c.cls == "C5":
            assert fams[0] == "super_category" and len(fams) == 2
        else:
            assert fams[0] == "super_category" and len(fams) == 3
        # the name spells the attributes
        for a in c.attributes:
            word = a.split("_", 1)[1] if "_" in a else a
            assert word in c.name, (c.name, a)


def test_check_attribute_suggests() -> None:
    import pytest

    assert vocab.check_attribute("mat_wood") == "mat_wood"
    with pytest.raises(ValueError, match="mat_wood"):
        vocab.check_attribute("mat_wod")
