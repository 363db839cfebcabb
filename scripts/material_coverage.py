"""Coverage of the material rules (and share of each size rule) on real data.

Runs ``frame_retrieval.attributes`` over every material name in ProcTHOR's asset-database.json and
material-database.json and prints: share of assets with >= 1 vocabulary material, share of assets whose parts are
all recognised (closed world), share of names labelled, per-material counts, which vocabulary categories get any
material label, and agreement with ProcTHOR's own material groups. With ``--hssd DIR`` it also prints the share of
hssd-mini objects each size rule labels and the product-name material coverage.

Usage (from the repository root)::

    python scripts/material_coverage.py [--procthor ../shared/data/procthor] [--hssd ../shared/data/hssd-mini] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

from frame_retrieval.attributes import (
    classify_material_name,
    fine_category,
    label_asset,
    material_from_product_name,
    procthor_asset_meta,
)
from frame_retrieval.attributes.sources import hssd_detection_meta, hssd_product_name
from frame_retrieval.vocab import FINE_CATEGORIES, MATERIALS, SIZES

_SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"

#: ProcTHOR material-database group -> the vocabulary materials that agree with it.
_GROUP_MATERIALS: dict[str, tuple[str, ...]] = {
    "Wood": ("mat_wood",),
    "Metal": ("mat_metal",),
    "Fabric": ("mat_fabric", "mat_rug", "mat_leather"),
}

#: hssd-mini labels that are building structure, not objects (the importer keeps its own list).
_HSSD_STRUCTURE = frozenset({"wall", "window", "door", "balcony", "staircase", "stairs"})


def _share(n: int, d: int) -> float:
    return round(n / d, 4) if d else 0.0


def procthor_coverage(root: Path) -> dict[str, Any]:
    """Material-rule coverage figures for ProcTHOR's two databases under ``root``."""
    assets_db = json.loads((root / "asset-database.json").read_text())
    mat_db: dict[str, list[str]] = json.loads((root / "material-database.json").read_text())
    entries = [e for group in assets_db.values() for e in group]
    asset_names = {str(p[-1]) for e in entries for p in e.get("materials") or []}
    db_names = {n for names in mat_db.values() for n in names}
    all_names = sorted(asset_names | db_names)
    matches = {n: classify_material_name(n) for n in all_names}

    def name_stats(names: set[str]) -> dict[str, Any]:
        return {
            "names": len(names),
            "vocab_labelled": _share(sum(bool(matches[n].vocab) for n in names), len(names)),
            "recognised": _share(sum(matches[n].recognised for n in names), len(names)),
        }

    per_mat_names = Counter(m for n in all_names for m in matches[n].vocab)
    with_mats = [e for e in entries if e.get("materials")]
    n_any = 0
    n_closed = 0
    per_mat_assets: Counter[str] = Counter()
    per_cat: dict[str, dict[str, Any]] = {}
    for e in with_mats:
        meta = procthor_asset_meta(e)
        labels = label_asset(meta)
        pos = [m for m in MATERIALS if labels.get(m) is True]
        n_any += bool(pos)
        n_closed += all(m in labels for m in MATERIALS)
        per_mat_assets.update(pos)
        cat = fine_category(meta.category)
        if cat is not None:
            row = per_cat.setdefault(cat, {"assets": 0, "with_material": 0, "materials": Counter()})
            row["assets"] += 1
            row["with_material"] += bool(pos)
            row["materials"].update(pos)
    agreement = {}
    for group, mats in _GROUP_MATERIALS.items():
        names = set(mat_db.get(group, []))
        hit = sum(bool(matches[n].vocab & set(mats)) for n in names)
        agreement[group] = {"names": len(names), "our_rules_agree": _share(hit, len(names))}
    cats = {
        c: {
            "assets": per_cat[c]["assets"],
            "with_material": _share(per_cat[c]["with_material"], per_cat[c]["assets"]),
            "materials": dict(per_cat[c]["materials"].most_common()),
        }
        for c in FINE_CATEGORIES
        if c in per_cat
    }
    return {
        "assets": len(entries),
        "assets_with_material_names": len(with_mats),
        "assets_with_vocab_material": _share(n_any, len(with_mats)),
        "assets_closed_world": _share(n_closed, len(with_mats)),
        "names_all": name_stats(set(all_names)),
        "names_asset_database": name_stats(asset_names),
        "names_material_database": name_stats(db_names),
        "names_per_material": {m: per_mat_names.get(m, 0) for m in MATERIALS},
        "assets_per_material": {m: per_mat_assets.get(m, 0) for m in MATERIALS},
        "vocab_categories": cats,
        "vocab_categories_without_assets": [c for c in FINE_CATEGORIES if c not in per_cat],
        "agreement_with_procthor_groups": agreement,
        "unrecognised_name_examples": [n for n in all_names if not matches[n].recognised][:25],
    }


def hssd_coverage(root: Path) -> dict[str, Any]:
    """Size-rule shares and product-name material coverage on hssd-mini (objects: non-structure, non-part)."""
    dets = []
    for f in sorted((root / "scenes").glob("*.json")):
        dets += json.loads(f.read_text())["detections"]
    objs = [d for d in dets if d["label"].lower() not in _HSSD_STRUCTURE and "_part_" not in str(d["id"])]
    inv = [d for d in objs if fine_category(d["label"]) is not None]
    out: dict[str, Any] = {"objects": len(objs), "in_vocabulary": len(inv)}
    for name, rows in (("all", objs), ("in_vocabulary", inv)):
        counts: Counter[str] = Counter()
        for d in rows:
            labels = label_asset(hssd_detection_meta(d))
            counts.update(a for a in SIZES if labels.get(a))
        out[f"size_share_{name}"] = {a: _share(counts[a], len(rows)) for a in SIZES}
    with_product = [d for d in objs if hssd_product_name(d)]
    known = 0
    pos: Counter[str] = Counter()
    for d in with_product:
        labels = material_from_product_name(hssd_product_name(d) or "")
        known += bool(labels)
        pos.update(m for m, v in labels.items() if v)
    out["product_names"] = len(with_product)
    out["product_name_material_known"] = _share(known, len(with_product))
    out["product_name_positives"] = {m: pos.get(m, 0) for m in MATERIALS}
    return out


def _print(report: dict[str, Any]) -> None:
    p = report.get("procthor")
    if p:
        print("ProcTHOR material rules")
        print(f"  assets: {p['assets']} ({p['assets_with_material_names']} with material names)")
        print(f"  assets with >= 1 vocabulary material: {p['assets_with_vocab_material']:.1%}")
        print(f"  assets with every part recognised (closed world): {p['assets_closed_world']:.1%}")
        for key in ("names_all", "names_asset_database", "names_material_database"):
            s = p[key]
            print(
                f"  {key}: {s['names']} names, {s['vocab_labelled']:.1%} vocab-labelled, "
                f"{s['recognised']:.1%} recognised"
            )
        print("  per material (names / assets):")
        for m in MATERIALS:
            print(f"    {m:12s} {p['names_per_material'][m]:4d} / {p['assets_per_material'][m]:4d}")
        print("  vocabulary categories (assets, share with a material label, materials):")
        for c, row in p["vocab_categories"].items():
            print(f"    {c:22s} {row['assets']:3d}  {row['with_material']:.0%}  {row['materials']}")
        print(f"  vocabulary categories with no ProcTHOR asset: {', '.join(p['vocab_categories_without_assets'])}")
        for g, row in p["agreement_with_procthor_groups"].items():
            print(f"  ProcTHOR group {g}: {row['names']} names, our rules agree on {row['our_rules_agree']:.1%}")
    h = report.get("hssd")
    if h:
        print(f"hssd-mini: {h['objects']} objects ({h['in_vocabulary']} in vocabulary)")
        for key in ("size_share_all", "size_share_in_vocabulary"):
            print(f"  {key}: " + ", ".join(f"{a}={v:.1%}" for a, v in h[key].items()))
        print(
            f"  product names: {h['product_names']}, material known from the name: "
            f"{h['product_name_material_known']:.1%}; positives {h['product_name_positives']}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--procthor", type=Path, default=_SHARED / "procthor", help="folder with ProcTHOR's databases")
    ap.add_argument("--hssd", type=Path, default=_SHARED / "hssd-mini", help="hssd-mini folder (skipped if absent)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    args = ap.parse_args(argv)
    if not (args.procthor / "asset-database.json").is_file():
        print(
            f"error: {args.procthor}/asset-database.json not found; pass --procthor DIR "
            "(the folder with ProcTHOR's asset-database.json and material-database.json).",
            file=sys.stderr,
        )
        return 2
    report: dict[str, Any] = {"procthor": procthor_coverage(args.procthor)}
    if (args.hssd / "scenes").is_dir():
        report["hssd"] = hssd_coverage(args.hssd)
    if args.json:
        print(json.dumps(report, indent=2, sort_keys=True))
    else:
        _print(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
