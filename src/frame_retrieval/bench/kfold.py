"""`frame bench` on a k-fold protocol (issue 5): run every fold, then one report with mean ± std over folds.

:func:`run_kfold_bench` calls :func:`frame_retrieval.bench.harness.run_bench` once per fold with ``fold=k``, all
into one results folder (``<method>/test.fold<k>.json``), then :func:`render_kfold_report` renders:

* ``tables/headline/`` and ``tables/material/``: the ordinary report (``report.md``, ``report.json``, plots) over
  the rows of the headline compositions (every attribute completely labelled) and of the material compositions
  (scored over the objects whose target status is known: ``Pair.unknown`` is left out of each ranking);
* ``report.md`` and ``report.json`` in the results folder: the combined report. Its JSON has the main bench's
  shape (``methods``, ``per_class``, each figure a mean over folds with ``std`` beside it) for the headline table,
  and the material table under ``"material": {"methods": .., "per_class": ..}``, plus ``folds`` (test houses,
  dropped attributes and compositions per fold) and ``skipped``.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from frame_retrieval._io import atomic_write_text
from frame_retrieval.bench.harness import BenchConfig, run_bench
from frame_retrieval.bench.metrics import METRIC_NAMES
from frame_retrieval.bench.report import render_report
from frame_retrieval.protocol.kfold import KFoldProtocol

logger = logging.getLogger(__name__)

TABLE_DIR = "tables"


#: File in a results folder naming the k-fold protocol the results belong to.
KFOLD_MARKER = "kfold-protocol.json"


def kfold_protocol_of(results_dir: str | Path) -> Path | None:
    """The k-fold protocol folder a results folder was produced from, or None for ordinary results."""
    marker = Path(results_dir) / KFOLD_MARKER
    if not marker.exists():
        return None
    return Path(json.loads(marker.read_text())["kfold_protocol"])


def run_kfold_bench(
    kfold_dir: str | Path,
    methods: Sequence[str] | None,
    out: str | Path,
    config: BenchConfig | None = None,
    on_method: Callable[[str, str], None] | None = None,
    make_plots: bool = True,
) -> dict[str, Any]:
    """Run ``methods`` on every fold of the k-fold protocol in ``kfold_dir``; write results and the report.

    Args:
        kfold_dir: a k-fold protocol folder (``frame protocol build --memory DIR --folds K``).
        methods: registry names (None = every method the harness runs by default; methods whose needs the
            memory lacks, e.g. a "visual" array, get a skipped result with the reason).
        out: the results folder.
        config: harness settings (``splits`` is forced to include ``"test"``).
        on_method: progress callback ``(method, status)``.
        make_plots: write the PNG plots of the two tables.

    Returns:
        The combined report (see the module docstring).
    """
    kp = KFoldProtocol.load(kfold_dir)
    cfg = config or BenchConfig()
    if "test" not in cfg.splits:
        cfg = cfg.with_splits((*cfg.splits, "test"))
    note = on_method or (lambda m, s: logger.info("%s: %s", m, s))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # marker: `frame bench report --results out` re-renders the k-fold report from it
    atomic_write_text(out / KFOLD_MARKER, json.dumps({"kfold_protocol": str(Path(kfold_dir).resolve())}) + "\n")
    for k in range(kp.n_folds):
        run_bench(kp.fold_dir(k), methods, out, cfg, on_method=_prefixed(note, f"fold {k}: "), fold=k)
    return render_kfold_report(out, kp, make_plots=make_plots)


def _prefixed(note: Callable[[str, str], None], prefix: str) -> Callable[[str, str], None]:
    def call(method: str, status: str) -> None:
        note(method, prefix + status)

    return call


def render_kfold_report(results_dir: str | Path, kfold: KFoldProtocol | str | Path,
                        make_plots: bool = True) -> dict[str, Any]:
    """Render the headline and material tables from the result files of a k-fold run (nothing is rerun)."""
    results_dir = Path(results_dir)
    kp = kfold if isinstance(kfold, KFoldProtocol) else KFoldProtocol.load(kfold)
    tables: dict[str, dict[str, Any] | None] = {}
    for table in ("headline", "material"):
        names = kp.compositions(table)
        if not names:
            tables[table] = None
            continue
        try:
            tables[table] = render_report(results_dir, out_dir=results_dir / TABLE_DIR / table,
                                          make_plots=make_plots, compositions=names)
        except ValueError as exc:  # no rows of these compositions (e.g. every method skipped)
            logger.warning("no %s table: %s", table, exc)
            tables[table] = None
    head = tables["headline"]
    if head is None:
        raise ValueError(
            f"No headline results under {results_dir}: every method was skipped or no headline composition was "
            "evaluated. See the skipped reasons in the result files."
        )
    mat = tables["material"]
    folds = [
        {
            "fold": f["fold"],
            "test_houses": f["splits"]["test"],
            "val_houses": f["splits"]["val"],
            "train_houses": f["splits"]["train"],
            "train_pool_objects": f["train_pool_objects"],
            "test_pairs": f["test_pairs"],
            "dropped_attributes": f["dropped_attributes"],
            "evaluated_compositions": f["evaluated_compositions"],
        }
        for f in kp.meta["per_fold"]
    ]
    report: dict[str, Any] = {
        "title": "FRAME benchmark report — real data, k-fold by house",
        "kind": "kfold",
        "synthetic": bool(head.get("synthetic")),
        "n_folds": kp.n_folds,
        "memory": kp.meta["memory"],
        "protocol_hash": kp.meta.get("hash"),
        "methods": head["methods"],
        "per_class": head["per_class"],
        "pairs_per_class": head["pairs_per_class"],
        "display_names": head["display_names"],
        "headline_compositions": kp.compositions("headline"),
        "material": (
            {"methods": mat["methods"], "per_class": mat["per_class"], "pairs_per_class": mat["pairs_per_class"],
             "compositions": kp.compositions("material")}
            if mat is not None else None
        ),
        "folds": folds,
        "skipped": head["skipped"],
        "machine": head["machine"],
        "files": {"headline": f"{TABLE_DIR}/headline/report.md",
                  "material": f"{TABLE_DIR}/material/report.md" if mat is not None else None},
    }
    atomic_write_text(results_dir / "report.json", json.dumps(report, indent=2) + "\n")
    atomic_write_text(results_dir / "report.md", _markdown(report))
    return report


def kfold_json(report: dict[str, Any]) -> dict[str, Any]:
    """What ``frame bench --protocol KFOLD_DIR --json`` prints: the main bench's keys plus the material table."""
    keys = ("methods", "per_class", "material", "n_folds", "synthetic", "folds", "skipped", "headline_compositions")
    return {k: report[k] for k in keys}


def _cell(fig: dict[str, Any], key: str) -> str:
    v = fig.get(key)
    if v is None:
        return "—"
    s = fig.get("std", {}).get(key)
    return f"{v:.1f} ± {s:.1f}" if s is not None else f"{v:.1f}"


def metrics_table(methods: dict[str, Any], display: dict[str, str] | None = None) -> list[str]:
    """Markdown rows: method, P@1, Hit@5, MRR, mAP (mean ± std over folds, percent), pairs."""
    lines = ["| Method | P@1 | Hit@5 | MRR | mAP | pairs |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for m, fig in methods.items():
        name = (display or {}).get(m, m)
        lines.append(f"| {name} (`{m}`) | " + " | ".join(_cell(fig, k) for k in METRIC_NAMES)
                     + f" | {fig.get('n_pairs', '—')} |")
    return lines


def _markdown(rep: dict[str, Any]) -> str:
    lines = [
        f"# {rep['title']}",
        "",
        f"> **Real data** ({rep['memory'].get('meta', {}).get('source', 'real memory')}): text-only memories, "
        f"{rep['n_folds']} folds by house; each figure is the mean ± sample std over folds, in percent.",
        "",
        "## Headline table (compositions whose attributes are all completely labelled)",
        "",
        f"Compositions: {len(rep['headline_compositions'])} ({', '.join(rep['headline_compositions'])}).",
        "",
        *metrics_table(rep["methods"], rep["display_names"]),
        "",
    ]
    mat = rep["material"]
    if mat is not None:
        lines += [
            "## Material table (scored over objects whose target status is known)",
            "",
            f"Compositions: {len(mat['compositions'])} ({', '.join(mat['compositions'])}).",
            "",
            *metrics_table(mat["methods"], rep["display_names"]),
            "",
        ]
    lines += ["## Folds", "", "| fold | test houses | pool objects | test pairs | dropped attributes |",
              "| ---: | --- | ---: | ---: | --- |"]
    for f in rep["folds"]:
        lines.append(f"| {f['fold']} | {', '.join(f['test_houses'])} | {f['train_pool_objects']} | {f['test_pairs']} | "
                     f"{', '.join(f'{a} ({n})' for a, n in f['dropped_attributes'].items())} |")
    if rep["skipped"]:
        lines += ["", "## Skipped methods", ""] + [f"- `{m}`: {why}" for m, why in sorted(rep["skipped"].items())]
    lines += ["", f"Per-table reports with per-class and per-scene figures: {rep['files']['headline']}"
              + (f", {rep['files']['material']}" if rep["files"]["material"] else "") + ".", ""]
    return "\n".join(lines)


__all__ = ["kfold_json", "metrics_table", "render_kfold_report", "run_kfold_bench"]
