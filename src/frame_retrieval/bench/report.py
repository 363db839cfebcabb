"""The benchmark report, rendered from result files only (nothing is rerun).

:func:`render_report` reads ``results/<method>/<split>[.fold<k>].json`` (:mod:`.results`) and writes, into
``out_dir`` (default: the results folder):

* ``report.md``: header (synthetic world or real data, hashes, machine), the main table grouped like the paper's
  table 3 with the paper's figures beside ours, the latency breakdown (decomposition and scoring medians), per-class
  P@1 (C1-C6), the per-scene P@1 summary, the probe AP table when probe reports are given, other splits;
* ``report.json``: the same figures (shape below);
* ``per_scene_p1.png`` (box plot) and ``per_class_p1.png`` (bar chart).

``report.json``::

    {"title": .., "synthetic": true, "split": "test", "n_folds": null,
     "methods": {"frame-vis": {"P@1": .., "Hit@5": .., "MRR": .., "mAP": .., "latency_ms": ..,
                               "decompose_ms": .., "score_ms": .., "n_pairs": ..}, ...},
     "per_class": {"frame-vis": {"C1": .., ..., "C6": ..}, ...},
     "per_scene": {"frame-vis": {"scenes": {scene_id: P@1}, "median": .., "q1": .., "q3": .., "iqr": ..,
                                 "min": .., "max": .., "mean": ..}, ...},
     "groups": {group: [method, ...]}, "display_names": {..}, "pairs_per_class": {..},
     "paper": {"main": {..}, "per_class": {..}, "probe_family_ap": {..}},
     "probes": {"vis": {"families": {group: AP}, "paper": {group: AP}}},   # when probe reports are given
     "other_splits": {"val": {"methods": {..}, "per_class": {..}}}, "skipped": {method: reason}, "files": {..}}

Metrics are in percent, latencies in ms (medians of per-pair times; ``latency_ms`` is the median of
``decompose_ms + score_ms``). With several folds of one method and split (issue 5), each figure is the mean of the
per-fold figures and the method's entry gains ``"std": {figure: sample std over folds}`` and ``"n_folds"``
(per-class entries likewise); per-scene values pool the folds' scenes.
"""

from __future__ import annotations

import json
import logging
from collections import defaultdict
from collections.abc import Collection, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval import vocab
from frame_retrieval._io import atomic_write_text
from frame_retrieval._wording import fix
from frame_retrieval.bench import plots
from frame_retrieval.bench.metrics import METRIC_NAMES, pair_metrics, summarize
from frame_retrieval.bench.results import PairRow, ResultFile, load_results
from frame_retrieval.methods.registry import GROUPS, OURS_ORDER, MethodSpec, get_spec

logger = logging.getLogger(__name__)

OTHER_GROUP = "Other"
FIGURES: tuple[str, ...] = (*METRIC_NAMES, "latency_ms", "decompose_ms", "score_ms")
PROBE_KIND_INDEX: dict[str, int] = {"vis": 0, "vt": 1}

ProbeReports = str | Path | Mapping[str, Any] | Sequence[str | Path] | None


# ----------------------------------------------------------------------------------------------------- figures


def _rows_figures(rows: Sequence[PairRow]) -> dict[str, float]:
    """Main-table figures of one result file: metrics in percent, median latencies in ms."""
    out: dict[str, float] = dict(summarize(rows))
    out["latency_ms"] = float(np.median([r.latency_ms for r in rows]))
    out["decompose_ms"] = float(np.median([r.decompose_ms for r in rows]))
    out["score_ms"] = float(np.median([r.score_ms for r in rows]))
    return out


def _per_class_p1(rows: Sequence[PairRow]) -> dict[str, float]:
    """P@1 per composition class in percent, C1-C6 first, then any other class name in sorted order."""
    by: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        by[r.cls].append(pair_metrics(r)["P@1"])
    order = [c for c in plots.CLASSES if c in by] + sorted(c for c in by if c not in plots.CLASSES)
    return {c: 100.0 * float(np.mean(by[c])) for c in order}


def _aggregate(per_fold: Sequence[Mapping[str, float]]) -> dict[str, Any]:
    """Mean over folds (of the folds that have the figure); with several folds, ``"std"`` (sample std, ddof=1)
    beside the means for every figure present in at least two folds, and ``"n_folds"``."""
    keys: list[str] = []
    for f in per_fold:
        keys += [k for k in f if k not in keys]
    out: dict[str, Any] = {k: float(np.mean([f[k] for f in per_fold if k in f])) for k in keys}
    if len(per_fold) > 1:
        std: dict[str, float] = {}
        for k in keys:
            vals = [f[k] for f in per_fold if k in f]
            if len(vals) > 1:
                std[k] = float(np.std(vals, ddof=1))
        out["std"] = std
        out["n_folds"] = len(per_fold)
    return out


def _per_scene(files: Sequence[ResultFile]) -> dict[str, Any]:
    scenes: dict[str, list[float]] = defaultdict(list)
    counts: dict[str, int] = defaultdict(int)
    for f in files:
        for sid in {r.scene_id for r in f.rows}:
            counts[sid] += 1
    for f in files:
        for r in f.rows:
            key = r.scene_id if counts[r.scene_id] == 1 else f"{r.scene_id}@fold{f.meta.fold}"
            scenes[key].append(pair_metrics(r)["P@1"])
    values = {s: 100.0 * float(np.mean(v)) for s, v in sorted(scenes.items())}
    arr = np.array(list(values.values()), dtype=np.float64)
    q1, med, q3 = (float(x) for x in np.percentile(arr, [25, 50, 75]))
    return {
        "scenes": values,
        "n_scenes": int(arr.size),
        "median": med,
        "q1": q1,
        "q3": q3,
        "iqr": q3 - q1,
        "min": float(arr.min()),
        "max": float(arr.max()),
        "mean": float(arr.mean()),
    }


def _spec(name: str) -> MethodSpec | None:
    try:
        return get_spec(name)
    except KeyError:  # results of a method that is not registered here (a plugin, a script's method)
        return None


def _method_info(name: str, files: Sequence[ResultFile]) -> tuple[str, str]:
    """(group, display name) from the result metadata, else the registry."""
    meta = files[0].meta
    group, display = meta.group, meta.paper_name
    spec = _spec(name) if group is None or display is None else None
    if spec is not None:
        group, display = group or spec.group, display or spec.paper_name
    return group or OTHER_GROUP, display or name


def _group_key(group: str) -> int:
    return GROUPS.index(group) if group in GROUPS else len(GROUPS)


def _order_key(name: str, group: str) -> tuple[int, int, str]:
    """The registry's order (:attr:`MethodSpec.sort_key`: group, the paper's order, then name) in ``group``."""
    spec = _spec(name)
    return _group_key(group), spec.order if spec is not None else OURS_ORDER, name


def _split_tables(by_method: Mapping[str, list[ResultFile]]) -> tuple[dict[str, Any], dict[str, Any]]:
    methods: dict[str, Any] = {}
    per_class: dict[str, Any] = {}
    for name, files in by_method.items():
        fig = _aggregate([_rows_figures(f.rows) for f in files])
        fig["n_pairs"] = sum(len(f.rows) for f in files)
        methods[name] = fig
        per_class[name] = _aggregate([_per_class_p1(f.rows) for f in files])
    return methods, per_class


# ------------------------------------------------------------------------------------------------------ probes


def _load_probe_reports(probe_reports: ProbeReports) -> dict[str, dict[str, Any]]:
    """input kind -> probe report dict, from paths (a report.json or a folder holding one) or loaded dicts."""
    if probe_reports is None:
        return {}
    items: list[tuple[str | None, Any]]
    if isinstance(probe_reports, str | Path):
        items = [(None, probe_reports)]
    elif isinstance(probe_reports, Mapping):
        items = [(str(k), v) for k, v in probe_reports.items()]
    else:
        items = [(None, p) for p in probe_reports]
    out: dict[str, dict[str, Any]] = {}
    for kind, src in items:
        if isinstance(src, Mapping):
            doc = dict(src)
        else:
            p = Path(src)
            if p.is_dir():
                p = p / "report.json"
            if not p.is_file():
                raise FileNotFoundError(
                    f"Probe report {p} not found; write it with `frame probes report --probes DIR --json`."
                )
            doc = json.loads(p.read_text(encoding="utf-8"))
        k = kind or doc.get("input") or doc.get("input_kind") or doc.get("kind")
        if not k:
            raise ValueError(
                "A probe report must say its input kind ('input': 'vis' or 'vt'), or be passed as {kind: path}."
            )
        out[str(k)] = doc
    return out


def _ap_value(v: Any) -> float | None:
    if isinstance(v, Mapping):
        for key in ("ap", "AP", "val_ap", "ap_val"):
            if key in v:
                v = v[key]
                break
        else:
            return None
    return None if v is None else float(v)


def _probe_families(doc: Mapping[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
    """(group -> AP, attribute -> AP) from a probe report; groups are the paper's (vocab.FAMILY_GROUPS).

    Reads the shape of ``frame probes report --json`` (``probes.report.probe_report``: ``"input_kind"``,
    ``"attributes": {attr: {"ap": ..}}``, ``"groups": {group: {"ap": ..}}``); plain ``{attr: ap}`` maps work too.
    Group AP is the mean of per-attribute AP over the group's attributes (as the paper's table); when the report
    has no per-attribute AP, its own group summary is used.
    """
    per_attr: dict[str, float] = {}
    raw = doc.get("per_attribute", doc.get("attributes"))
    if isinstance(raw, Mapping):
        for a, v in raw.items():
            ap = _ap_value(v)
            if ap is not None and a in vocab.ATTRIBUTE_INDEX:
                per_attr[a] = ap
    elif isinstance(raw, list):
        for item in raw:
            a = item.get("attribute", item.get("name"))
            ap = _ap_value(item)
            if ap is not None and a in vocab.ATTRIBUTE_INDEX:
                per_attr[a] = ap
    groups: dict[str, float] = {}
    if per_attr:
        for g in vocab.FAMILY_GROUPS:
            vals = [ap for a, ap in per_attr.items() if vocab.family_group_of(a) == g and np.isfinite(ap)]
            if vals:
                groups[g] = float(np.mean(vals))
    else:
        for key in ("groups", "families", "per_family", "family_groups"):
            for g, v in dict(doc.get(key) or {}).items():
                ap = _ap_value(v)
                if g in vocab.FAMILY_GROUPS and ap is not None and g not in groups:
                    groups[g] = ap
    if not groups:
        raise ValueError(
            "The probe report has no per-attribute AP ('per_attribute': {attr: ap}) and no family summary "
            f"('families': {{group: ap}} with groups {list(vocab.FAMILY_GROUPS)})."
        )
    return groups, per_attr


# ------------------------------------------------------------------------------------------------------ render


def _fmt(v: float | None, std: float | None = None, digits: int = 2) -> str:
    if v is None:
        return "—"
    s = f"{v:.{digits}f}"
    return s + (f" ± {std:.{digits}f}" if std is not None else "")


def _fmt_ms(v: float | None) -> str:
    if v is None:
        return "—"
    return f"{v:,.0f}" if v >= 10 else (f"{v:.2f}" if v >= 0.1 else f"{v:.4f}")


def _results_by_split(
    results_dir: Path, split: str, compositions: Collection[str] | None
) -> tuple[dict[str, dict[str, list[ResultFile]]], dict[str, str]]:
    """(split -> method -> result files with rows, method -> why it has no rows); fails when ``split`` has none."""
    files = load_results(results_dir)
    if compositions is not None:
        keep = set(compositions)
        filtered = [replace(f, rows=[r for r in f.rows if r.composition in keep]) for f in files]
        files = [f for f in filtered if f.meta.skipped or f.rows]
    if not files:
        raise FileNotFoundError(f"No result files under {results_dir}; run `frame bench --out {results_dir}` first.")

    by_split: dict[str, dict[str, list[ResultFile]]] = defaultdict(lambda: defaultdict(list))
    skipped: dict[str, str] = {}
    for f in files:
        if f.meta.skipped or not f.rows:
            skipped[f.meta.method] = f.meta.skipped or "no pairs evaluated"
            continue
        by_split[f.meta.split][f.meta.method].append(f)
    if split not in by_split:
        have = ", ".join(sorted(by_split)) or "none with rows"
        first = sorted(by_split)[0] if by_split else "test"
        raise ValueError(
            f"No results for split {split!r} under {results_dir} (splits present: {have}); "
            + fix(f"pass split={first!r}.", f"pass --split {first}, or evaluate {split} with `frame bench --splits {split}`.")
        )
    return by_split, skipped


def _hashes(used: Sequence[ResultFile]) -> dict[str, Any]:
    """Every hash the result files record; ``"mixed"`` where they disagree."""
    hashes: dict[str, Any] = {}
    for f in used:
        for k, v in f.meta.hashes.items():
            if v is None:
                continue
            hashes[k] = v if hashes.get(k, v) == v else "mixed"
    return hashes


def _probe_tables(probe_reports: ProbeReports) -> dict[str, Any]:
    """input kind -> our and the paper's probe AP per family group, and per attribute."""
    probes: dict[str, Any] = {}
    for kind, doc in _load_probe_reports(probe_reports).items():
        fam, per_attr = _probe_families(doc)
        idx = PROBE_KIND_INDEX.get(kind)
        paper_fam = {g: v[idx] for g, v in vocab.PAPER_PROBE_FAMILY_AP.items()} if idx is not None else {}
        probes[kind] = {"families": fam, "paper": paper_fam, "per_attribute": per_attr}
    return probes


def _other_splits(by_split: Mapping[str, Mapping[str, list[ResultFile]]], split: str) -> dict[str, Any]:
    other_splits: dict[str, Any] = {}
    for s, ms in sorted(by_split.items()):
        if s == split:
            continue
        o = sorted(ms, key=lambda m: _order_key(m, _method_info(m, ms[m])[0]))
        t_methods, t_classes = _split_tables({m: ms[m] for m in o})
        other_splits[s] = {"methods": t_methods, "per_class": t_classes}
    return other_splits


def _write_plots(report: dict[str, Any], out: Path, order: Sequence[str], labels: Mapping[str, str]) -> None:
    """The two PNGs (per-scene box plot, per-class bars); their names go in ``report["files"]``."""
    split, synthetic = report["split"], report["synthetic"]
    box = plots.per_scene_boxplot(
        {m: list(report["per_scene"][m]["scenes"].values()) for m in order},
        out / "per_scene_p1.png",
        labels,
        title=f"Per-scene {split} P@1 (%)" + (" — synthetic world" if synthetic else ""),
    )
    bars = plots.per_class_bars(
        {m: {c: v for c, v in report["per_class"][m].items() if c in plots.CLASSES} for m in order},
        out / "per_class_p1.png",
        labels,
        paper=vocab.PAPER_PER_CLASS_P1,
        title=f"Per-class {split} P@1 (%)" + (" — synthetic world" if synthetic else ""),
    )
    report["files"] = {"per_scene_png": box.name, "per_class_png": bars.name}


def render_report(
    results_dir: str | Path,
    out_dir: str | Path | None = None,
    probe_reports: ProbeReports = None,
    split: str = "test",
    make_plots: bool = True,
    compositions: Collection[str] | None = None,
) -> dict[str, Any]:
    """Render ``report.md``, ``report.json`` and the two PNGs from the result files in ``results_dir``.

    Args:
        results_dir: the folder of ``<method>/<split>[.fold<k>].json`` files.
        out_dir: where to write; default ``results_dir``.
        probe_reports: probe report(s) for the probe AP table: a path (``report.json`` or its folder), a list of
            paths, or ``{input_kind: path_or_dict}``.
        split: the split of the main table (the paper reports ``"test"``); other splits appear under
            ``other_splits``.
        make_plots: write the PNGs (off for figure-only use).
        compositions: score only the rows of these compositions (e.g. the headline or the material compositions
            of a k-fold real-data run); result files left with no rows are ignored. None = every row.

    Returns:
        The report's JSON object (see the module docstring).
    """
    results_dir = Path(results_dir)
    out = Path(out_dir) if out_dir is not None else results_dir
    by_split, skipped = _results_by_split(results_dir, split, compositions)
    main = by_split[split]
    info = {m: _method_info(m, fs) for m, fs in main.items()}
    order = sorted(main, key=lambda m: _order_key(m, info[m][0]))
    main = {m: main[m] for m in order}
    methods, per_class = _split_tables(main)
    per_scene = {m: _per_scene(fs) for m, fs in main.items()}
    groups: dict[str, list[str]] = {}
    for m in order:
        groups.setdefault(info[m][0], []).append(m)

    used = [f for fs in main.values() for f in fs]
    synthetic = any(f.meta.synthetic for f in used)
    fold_ids = sorted({f.meta.fold for f in used if f.meta.fold is not None})
    pairs_per_class: dict[str, int] = defaultdict(int)
    for f in main[order[0]]:
        for r in f.rows:
            pairs_per_class[r.cls] += 1

    title = "FRAME benchmark report — " + ("synthetic world" if synthetic else "real data")
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {
        "title": title,
        "synthetic": synthetic,
        "split": split,
        "n_folds": len(fold_ids) if fold_ids else None,
        "hashes": _hashes(used),
        "created": max(f.meta.created for f in used),
        "machine": used[0].meta.machine,
        "methods": methods,
        "per_class": per_class,
        "per_scene": per_scene,
        "groups": groups,
        "display_names": {m: info[m][1] for m in order},
        "pairs_per_class": dict(sorted(pairs_per_class.items())),
        "paper": {
            "main": vocab.PAPER_MAIN_TABLE,
            "per_class": vocab.PAPER_PER_CLASS_P1,
            "probe_family_ap": {g: {"vis": v[0], "vt": v[1]} for g, v in vocab.PAPER_PROBE_FAMILY_AP.items()},
        },
        "probes": _probe_tables(probe_reports),
        "other_splits": _other_splits(by_split, split),
        "skipped": skipped,
        "files": {},
    }
    if make_plots:
        _write_plots(report, out, order, {m: info[m][1] for m in order})
    report["files"]["report_md"] = "report.md"
    report["files"]["report_json"] = "report.json"
    atomic_write_text(out / "report.md", _markdown(report, [f for fs in main.values() for f in fs]))
    atomic_write_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    logger.info("wrote %s and %s", out / "report.md", out / "report.json")
    return report


def _markdown(rep: dict[str, Any], used: Sequence[ResultFile]) -> str:
    split = rep["split"]
    lines: list[str] = [f"# {rep['title']}", ""]
    if rep["synthetic"]:
        lines += [
            "> **Synthetic world.** These figures come from the embedded simulated world, not from HSSD renders; "
            "the paper's figures are printed beside ours for orientation, not as a like-for-like comparison.",
            "",
        ]
    else:
        lines += ["> **Real data.** Figures are on real scene data (see the result metadata for its source).", ""]
    folds = f"; mean ± sample std over {rep['n_folds']} folds" if rep["n_folds"] else ""
    lines += [
        f"- Split: `{split}`{folds}",
        "- Hashes: " + (", ".join(f"{k} `{v}`" for k, v in sorted(rep["hashes"].items())) or "none recorded"),
        f"- Created: {rep['created']}",
        f"- Machine: {rep['machine'].get('platform', '?')}, {rep['machine'].get('cpu_count', '?')} CPUs",
        "- Pairs per class: " + ", ".join(f"{c} {n}" for c, n in rep["pairs_per_class"].items()),
        "",
        f"## Main table ({split})",
        "",
        "Metrics in percent; latency is the median per-query wall-clock time (decomposition + scoring), in ms. "
        "*paper* columns: the paper's test figures (its table 3).",
        "",
        "| Retrieval approach | Method | P@1 | paper | Hit@5 | paper | MRR | paper | mAP | paper | Latency ms | paper |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    lines += _main_table_rows(rep)
    lines += _latency_and_class_sections(rep)
    lines += _scene_and_probe_sections(rep)
    for s, tab in rep["other_splits"].items():
        lines += [
            "",
            f"## Split `{s}`",
            "",
            "| Method | P@1 | Hit@5 | MRR | mAP | Latency ms |",
            "| --- | ---: | ---: | ---: | ---: | ---: |",
        ]
        for m, fig in tab["methods"].items():
            vals = " | ".join(_fmt(fig[k], fig.get("std", {}).get(k)) for k in METRIC_NAMES)
            lines.append(f"| {m} | {vals} | {_fmt_ms(fig['latency_ms'])} |")
    if rep["skipped"]:
        lines += ["", "## Skipped methods", ""]
        lines += [f"- `{m}`: {why}" for m, why in sorted(rep["skipped"].items())]
    lines += ["", "---", f"Rendered from {len(used)} result file(s) by `frame bench report`; nothing was rerun.", ""]
    return "\n".join(lines)




def _main_table_rows(rep: Mapping[str, Any]) -> list[str]:
    """The main table's rows, group by group: every method run, and the paper's methods not run."""
    lines: list[str] = []
    paper = vocab.PAPER_MAIN_TABLE
    shown = set(rep["methods"])
    group_rows: dict[str, list[tuple[str, str]]] = {g: [] for g in (*GROUPS, OTHER_GROUP)}
    for g, ms in rep["groups"].items():
        group_rows.setdefault(g, [])
        group_rows[g] += [(m, rep["display_names"][m]) for m in ms]
    for m in paper:  # the paper's methods that were not run: their rows, with the paper's figures only
        spec = get_spec(m)
        if m not in shown:
            group_rows[spec.group].append((m, spec.paper_name))
    for g in sorted(group_rows, key=_group_key):
        rows = sorted(group_rows[g], key=lambda t: _order_key(t[0], g))
        for i, (m, disp) in enumerate(rows):
            p = paper.get(m, {})
            fig = rep["methods"].get(m)
            cells = [g if i == 0 else "", disp if fig else f"{disp} (not run)"]
            for k in (*METRIC_NAMES, "latency_ms"):
                if fig is None:
                    ours = "—"
                elif k == "latency_ms":
                    ours = _fmt_ms(fig[k])
                else:
                    ours = _fmt(fig[k], fig.get("std", {}).get(k))
                ref = _fmt_ms(p[k]) if k == "latency_ms" and k in p else _fmt(p.get(k))
                cells += [ours, ref]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def _latency_and_class_sections(rep: Mapping[str, Any]) -> list[str]:
    """The latency breakdown and the per-class P@1 table (with its plot)."""
    split = rep["split"]
    lines: list[str] = []
    lines += [
        "",
        "### Latency breakdown (median ms per query)",
        "",
        "| Method | decomposition | scoring | total | pairs |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for m, fig in rep["methods"].items():
        lines.append(
            f"| {rep['display_names'][m]} | {_fmt_ms(fig['decompose_ms'])} | {_fmt_ms(fig['score_ms'])} | "
            f"{_fmt_ms(fig['latency_ms'])} | {fig['n_pairs']} |"
        )
    lines += [
        "",
        f"## Per-class P@1 ({split})",
        "",
        "Cells: ours / paper (percent). Classes: " + "; ".join(f"{c} {n}" for c, n in vocab.CLASS_NAMES.items()) + ".",
        "",
        "| Method | " + " | ".join(plots.CLASSES) + " |",
        "| --- | " + " | ".join("---:" for _ in plots.CLASSES) + " |",
    ]
    for m, pc in rep["per_class"].items():
        paper_pc = vocab.PAPER_PER_CLASS_P1.get(m, {})
        cells = [f"{_fmt(pc.get(c), pc.get('std', {}).get(c))} / {_fmt(paper_pc.get(c))}" for c in plots.CLASSES]
        lines.append(f"| {rep['display_names'][m]} | " + " | ".join(cells) + " |")
    if "per_class_png" in rep["files"]:
        lines += ["", f"![Per-class P@1]({rep['files']['per_class_png']})"]
    return lines


def _scene_and_probe_sections(rep: Mapping[str, Any]) -> list[str]:
    """The per-scene P@1 summary (with its plot) and, when probe reports were given, the probe AP table."""
    split = rep["split"]
    lines: list[str] = []
    lines += [
        "",
        f"## Per-scene P@1 ({split})",
        "",
        "P@1 per scene (mean over the scene's pairs), then its distribution over scenes. Box: Q1-Q3, line: median, "
        "whiskers: min-max, white dot: mean.",
        "",
        "| Method | scenes | median | Q1 | Q3 | IQR | min | max | mean |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for m, ps in rep["per_scene"].items():
        vals = " | ".join(_fmt(ps[k]) for k in ("median", "q1", "q3", "iqr", "min", "max", "mean"))
        lines.append(f"| {rep['display_names'][m]} | {ps['n_scenes']} | {vals} |")
    if "per_scene_png" in rep["files"]:
        lines += ["", f"![Per-scene P@1]({rep['files']['per_scene_png']})"]
    if rep["probes"]:
        kinds = list(rep["probes"])
        lines += [
            "",
            "## Probe validation AP (per family)",
            "",
            "Mean validation AP over each group's attributes (Category = fine + super; Other properties = roughness, "
            "metallic, articulatable). Cells: ours / paper.",
            "",
            "| Group | " + " | ".join(f"AP {k}" for k in kinds) + " |",
            "| --- | " + " | ".join("---:" for _ in kinds) + " |",
        ]
        for g in vocab.FAMILY_GROUPS:
            cells = [
                f"{_fmt(rep['probes'][k]['families'].get(g), digits=3)} / {_fmt(rep['probes'][k]['paper'].get(g), digits=3)}"
                for k in kinds
            ]
            lines.append(f"| {g} | " + " | ".join(cells) + " |")
    return lines


__all__ = ["render_report"]
