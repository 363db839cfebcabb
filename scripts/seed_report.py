"""Mean ± std over seeds (or folds) and the near-miss analysis, from result files only (issues 8 and 13).

Embedded world, three seeds (each run made by ``frame bench --seed S --out runs/seedS`` with
``FRAME_HOME`` holding the worlds and protocols it built)::

    python scripts/seed_report.py --control frame-vis \\
        --run runs/seed0=$FRAME_HOME/protocols/full-seed0 \\
        --run runs/seed1=$FRAME_HOME/protocols/full-seed1 \\
        --run runs/seed2=$FRAME_HOME/protocols/full-seed2 --json runs/seed-report.json

hssd-mini, five folds (one k-fold results folder; the headline compositions only)::

    python scripts/seed_report.py --control frame-t --headline \\
        --run runs/hssd-mini/results=runs/hssd-mini/kfold

Prints Markdown: the main table, per-class P@1 with each method's difference from the control, the default-rule
check of issue 13 (wins overall and loses no class by more than its std), and the near-miss fractions of wrong
top-1 answers for the control and the best method by P@1 (or ``--near-miss`` methods).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from frame_retrieval.bench.seeds import near_miss_table, spread_table

CLASSES = ("C1", "C2", "C3", "C4", "C5", "C6")
METRICS = ("P@1", "Hit@5", "MRR", "mAP")


def _cell(fig: dict[str, Any], key: str, digits: int = 1) -> str:
    v = fig.get(key)
    if v is None:
        return "—"
    s = fig.get("std", {}).get(key)
    return f"{v:.{digits}f} ± {s:.{digits}f}" if s is not None else f"{v:.{digits}f}"


def default_check(table: dict[str, Any], control: str, method: str) -> dict[str, Any]:
    """Issue 13's rule for a new default: higher overall P@1 than the control, and no class lower than the
    control's by more than the method's own per-class std (over units)."""
    m, c = table["methods"][method], table["methods"][control]
    pm, pc = table["per_class"][method], table["per_class"][control]
    losses = {}
    for cls in CLASSES:
        if cls not in pm or cls not in pc:
            continue
        d = pm[cls] - pc[cls]
        std = pm.get("std", {}).get(cls, 0.0)
        if d < -std:
            losses[cls] = round(d, 2)
    wins = m["P@1"] > c["P@1"]
    return {"delta_p1": m["P@1"] - c["P@1"], "wins_overall": wins, "class_losses_beyond_std": losses,
            "qualifies": wins and not losses}


def render(table: dict[str, Any], near: dict[str, Any], control: str, title: str) -> str:
    from frame_retrieval.methods.registry import list_methods

    registered = list_methods()
    names = sorted(table["methods"], key=lambda m: (m != control, registered.index(m) if m in registered else 999, m))
    units = {m: len(u) for m, u in table["units"].items()}
    folds = any(u[2] is not None for us in table["units"].values() for u in us)
    what = f"folds (seed {table['seeds']})" if folds else f"seeds ({', '.join(map(str, table['seeds']))})"
    lines = [f"## {title}", "",
             f"{'Synthetic (embedded world)' if table['synthetic'] else 'Real data'}; mean ± sample std over "
             f"{max(units.values())} {what}, percent; a single run has no ± part.", "",
             "| Method | P@1 | Hit@5 | MRR | mAP | score ms (median) | runs |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for m in names:
        fig = table["methods"][m]
        lines.append(f"| `{m}` | " + " | ".join(_cell(fig, k) for k in METRICS)
                     + f" | {fig.get('score_ms', float('nan')):.4f} | {units[m]} |")
    lines += ["", f"Per-class P@1 (difference from `{control}` in brackets):", "",
              "| Method | " + " | ".join(CLASSES) + " |", "| --- |" + " ---: |" * len(CLASSES)]
    pc = table["per_class"]
    for m in names:
        cells = []
        for cls in CLASSES:
            if cls not in pc[m]:
                cells.append("—")
                continue
            cell = _cell(pc[m], cls)
            if m != control and cls in pc.get(control, {}):
                cell += f" ({pc[m][cls] - pc[control][cls]:+.1f})"
            cells.append(cell)
        lines.append(f"| `{m}` | " + " | ".join(cells) + " |")
    lines += ["", "Default check (issue 13: higher P@1 than the control and no class lower by more than its std):", ""]
    for m in names:
        if m == control or control not in table["methods"] or "oracle" in m:  # oracles are analysis, not candidates
            continue
        chk = default_check(table, control, m)
        losses = ", ".join(f"{k} {v:+.1f}" for k, v in chk["class_losses_beyond_std"].items()) or "none"
        lines.append(f"- `{m}`: ΔP@1 {chk['delta_p1']:+.2f}; classes lost beyond std: {losses}; "
                     f"{'qualifies' if chk['qualifies'] else 'does not qualify'}")
    lines += ["", "Wrong top-1 answers that are near-misses (mean ± std over runs of the per-run fraction; pooled "
              "counts in brackets):", "", "| Method | " + " | ".join(CLASSES[1:]) + " | lacking family |",
              "| --- |" + " ---: |" * (len(CLASSES)) ]
    for m in sorted(near, key=lambda m: m != control):
        doc = near[m]
        cells = []
        for cls in CLASSES[1:]:
            c = doc["per_class"].get(cls)
            if c is None or c["fraction"] is None:
                cells.append("—")
                continue
            std = f" ± {c['std']:.1f}" if c["std"] is not None else ""
            cells.append(f"{c['fraction']:.1f}{std} ({c['near_miss']}/{c['wrong']})")
        fam = ", ".join(f"{k} {v}" for k, v in doc["missing_family"].items())
        lines.append(f"| `{m}` | " + " | ".join(cells) + f" | {fam} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, metavar="RESULTS=PROTOCOL",
                    help="a results folder and the protocol folder it was evaluated on (repeat per seed)")
    ap.add_argument("--control", required=True, help="the paper-rule method to compare with (frame-vis, frame-t)")
    ap.add_argument("--methods", help="comma-separated methods for the tables (default: every method)")
    ap.add_argument("--near-miss", help="methods for the near-miss table (default: control and best P@1)")
    ap.add_argument("--headline", action="store_true", help="k-fold runs: only the headline compositions")
    ap.add_argument("--split", default="test")
    ap.add_argument("--title", default="Scoring rules")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    args = ap.parse_args(argv)
    runs = []
    for item in args.run:
        if "=" not in item:
            ap.error(f"--run takes RESULTS=PROTOCOL; got {item!r}")
        res, proto = item.split("=", 1)
        runs.append((Path(res), Path(proto)))
    comps = None
    if args.headline:
        from frame_retrieval.protocol.kfold import KFoldProtocol

        comps = KFoldProtocol.load(runs[0][1]).compositions("headline")
    methods = [m.strip() for m in args.methods.split(",")] if args.methods else None
    table = spread_table([r for r, _ in runs], args.split, comps, methods)
    if args.control not in table["methods"]:
        ap.error(f"the control {args.control!r} has no results; methods with results: {', '.join(table['methods'])}")
    if args.near_miss:
        nm_methods = [m.strip() for m in args.near_miss.split(",")]
    else:
        best = max((m for m in table["methods"] if "oracle" not in m), key=lambda m: table["methods"][m]["P@1"])
        nm_methods = [args.control] + ([best] if best != args.control else [])
    near = near_miss_table(runs, nm_methods, args.split, comps)
    sys.stdout.write(render(table, near, args.control, args.title))
    if args.json:
        doc = {"table": table, "near_miss": near,
               "default_check": {m: default_check(table, args.control, m) for m in table["methods"] if m != args.control}}
        args.json.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
