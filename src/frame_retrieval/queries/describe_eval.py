"""Decomposers against free human descriptions: exact attribute match, target-category accuracy, latency.

The evaluation file is JSON Lines, one description per line (``tests/data/human_descriptions.jsonl`` is ours)::

    {"id": "h001", "text": "this is the brown chair. it is pushed in under the desk.", "attributes": ["cat_chair"],
     "exclusions": [], "split": "dev"}

``attributes`` are the target's stated attributes (each must get weight >= 0.5), ``exclusions`` the ruled-out ones
(each must be an exclusion at weight >= 0.5); ``id``, ``exclusions`` and ``split`` are optional.

* **exact match**: the attributes at weight >= 0.5 are exactly ``attributes`` and the exclusions at weight >= 0.5
  exactly ``exclusions`` (the threshold of :func:`frame_retrieval.queries.evaluate.match_result`);
* **target category**: the category attributes (fine or super) at weight >= 0.5 are exactly those of
  ``attributes``: the decomposer named the thing described, not an anchor (a target outside the vocabulary,
  no category in ``attributes``, is right only when no category is named);
* **latency**: wall-clock of each ``decompose`` call, p50 and p95 in milliseconds (one untimed warm-up call first).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from frame_retrieval.queries.base import Decomposer, Decomposition
from frame_retrieval.queries.evaluate import THRESHOLD
from frame_retrieval.vocab import ATTRIBUTE_INDEX, FAMILY_OF, check_attribute

_CATEGORY_FAMILIES = frozenset({"fine_category", "super_category"})
SPLITS: tuple[str, ...] = ("dev", "heldout")
_FIELDS = frozenset({"id", "text", "attributes", "exclusions", "split"})
_FORMAT_HINT = (
    'Each line must be one JSON object like {"id": "h001", "text": "the brown chair by the desk", '
    '"attributes": ["cat_chair"], "exclusions": [], "split": "dev"} (id, exclusions and split are optional).'
)


@dataclass(frozen=True)
class Description:
    """One evaluation item.

    Attributes:
        id: its identifier (``"line N"`` when the file gives none).
        text: the description.
        attributes: the target's stated attributes, in vocabulary order.
        exclusions: the attributes the description rules out, in vocabulary order.
        split: ``"dev"`` or ``"heldout"``.
    """

    id: str
    text: str
    attributes: tuple[str, ...]
    exclusions: tuple[str, ...] = ()
    split: str = "dev"

    @property
    def categories(self) -> frozenset[str]:
        """The category attributes (fine or super) of the target."""
        return frozenset(a for a in self.attributes if FAMILY_OF[a] in _CATEGORY_FAMILIES)


def _names(value: Any, field: str, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise ValueError(f"{where}: {field!r} must be a list of attribute names, got {value!r}. {_FORMAT_HINT}")
    out = []
    for name in value:
        try:
            out.append(check_attribute(name))
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    return tuple(sorted(set(out), key=ATTRIBUTE_INDEX.__getitem__))


def load_descriptions(path: str | Path, split: str | None = None) -> list[Description]:
    """Read and validate an evaluation file (JSON Lines; blank lines skipped).

    Args:
        path: the file.
        split: keep only this split (``"dev"`` or ``"heldout"``); None keeps all.

    Raises:
        ValueError: naming the file, the line and the problem (not a file, not UTF-8, not JSON, a missing or
            mistyped field, an unknown attribute, an unknown split) and the expected format.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"Evaluation file {str(p)!r} does not exist or is not a file. "
                         "Give a JSON Lines file, e.g. tests/data/human_descriptions.jsonl.")
    if split is not None and split not in SPLITS:
        raise ValueError(f"Unknown split {split!r}; use one of {', '.join(SPLITS)} (or none for all).")
    try:
        lines = p.read_bytes().decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        from frame_retrieval.limits import describe_unicode_error

        raise ValueError(f"{p}: not UTF-8 text ({describe_unicode_error(exc)}); save it as UTF-8.") from None
    out: list[Description] = []
    seen: set[str] = set()
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"{p}, line {n}"
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{where}: not valid JSON ({exc.msg} at column {exc.colno}). {_FORMAT_HINT}") from None
        if not isinstance(obj, dict):
            raise ValueError(f"{where}: expected a JSON object, got {type(obj).__name__}. {_FORMAT_HINT}")
        extra = sorted(set(obj) - _FIELDS)
        if extra:
            raise ValueError(f"{where}: unexpected field(s) {extra}; allowed: {sorted(_FIELDS)}.")
        for required in ("text", "attributes"):
            if required not in obj:
                raise ValueError(f"{where}: missing field {required!r}. {_FORMAT_HINT}")
        text = obj["text"]
        if not isinstance(text, str) or not text.strip():
            raise ValueError(f"{where}: 'text' must be a non-empty string, got {text!r}.")
        ident = str(obj.get("id", f"line {n}"))
        if ident in seen:
            raise ValueError(f"{where}: id {ident!r} appears twice; ids must be unique.")
        seen.add(ident)
        item_split = obj.get("split", "dev")
        if item_split not in SPLITS:
            raise ValueError(f"{where}: 'split' must be one of {', '.join(SPLITS)}, got {item_split!r}.")
        d = Description(
            id=ident, text=text, attributes=_names(obj["attributes"], "attributes", where),
            exclusions=_names(obj.get("exclusions", []), "exclusions", where), split=item_split,
        )
        if split is None or d.split == split:
            out.append(d)
    if not out:
        which = f" in split {split!r}" if split else ""
        raise ValueError(f"{p}: no descriptions{which}. {_FORMAT_HINT}")
    return out


def judge(decomposition: Decomposition, item: Description) -> tuple[bool, bool]:
    """``(exact, category_right)`` of one decomposition against one item (threshold 0.5)."""
    got = {a for a, w in decomposition.weights.items() if w >= THRESHOLD}
    excl = {a for a, w in decomposition.exclusions.items() if w >= THRESHOLD}
    cats = {a for a in got if FAMILY_OF[a] in _CATEGORY_FAMILIES}
    exact = got == set(item.attributes) and excl == set(item.exclusions)
    return exact, cats == item.categories


def _percentile(sorted_values: Sequence[float], q: float) -> float:
    """Nearest-rank percentile of an already sorted, non-empty sequence."""
    k = max(0, min(len(sorted_values) - 1, round(q / 100 * (len(sorted_values) - 1))))
    return sorted_values[k]


def evaluate_descriptions(items: Sequence[Description], decomposer: Decomposer) -> dict[str, Any]:
    """Figures of ``decomposer`` on ``items``.

    Returns:
        ``{"backend", "n", "exact_match", "category_accuracy", "n_exact", "n_category", "p50_ms", "p95_ms",
        "per_split": {split: {n, exact_match, category_accuracy}}, "failures": [{id, text, attributes,
        exclusions, weights, got_exclusions, category_right}]}``.
    """
    if not items:
        raise ValueError("No descriptions to evaluate.")
    decomposer.decompose(items[0].text)  # warm-up: imports, caches
    times: list[float] = []
    per_split: dict[str, list[int]] = {}
    failures: list[dict[str, Any]] = []
    n_exact = n_cat = 0
    for it in items:
        t0 = time.perf_counter()
        dec = decomposer.decompose(it.text)
        times.append(time.perf_counter() - t0)
        exact, cat = judge(dec, it)
        n_exact += exact
        n_cat += cat
        cell = per_split.setdefault(it.split, [0, 0, 0])
        cell[0] += 1
        cell[1] += exact
        cell[2] += cat
        if not exact:
            failures.append({
                "id": it.id, "text": it.text, "attributes": list(it.attributes), "exclusions": list(it.exclusions),
                "weights": dec.weights, "got_exclusions": dec.exclusions, "category_right": cat,
            })
    times.sort()
    n = len(items)
    return {
        "backend": getattr(decomposer, "name", type(decomposer).__name__),
        "n": n,
        "n_exact": n_exact,
        "n_category": n_cat,
        "exact_match": n_exact / n,
        "category_accuracy": n_cat / n,
        "p50_ms": _percentile(times, 50) * 1e3,
        "p95_ms": _percentile(times, 95) * 1e3,
        "per_split": {
            s: {"n": c[0], "exact_match": c[1] / c[0], "category_accuracy": c[2] / c[0]}
            for s, c in sorted(per_split.items())
        },
        "failures": failures,
    }


def render_table(results: Sequence[Mapping[str, Any]], skipped: Mapping[str, str] | None = None) -> str:
    """A Markdown table of several :func:`evaluate_descriptions` results, one row per backend."""
    lines = [
        "| backend | n | exact match | target category | p50 ms | p95 ms |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        lines.append(
            f"| {r['backend']} | {r['n']} | {100 * r['exact_match']:.1f}% ({r['n_exact']}) | "
            f"{100 * r['category_accuracy']:.1f}% ({r['n_category']}) | {r['p50_ms']:.3f} | {r['p95_ms']:.3f} |"
        )
    for name, why in (skipped or {}).items():
        lines.append(f"| {name} | - | skipped: {why} | | | |")
    return "\n".join(lines)


#: the offline backends every evaluation runs; ``llm`` joins them when an endpoint is configured
OFFLINE_BACKENDS: tuple[str, ...] = ("lexicon", "target")


def evaluate_file(
    path: str | Path,
    backends: Sequence[str] | None = None,
    split: str | None = None,
    llm_config: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate backends on an evaluation file.

    Args:
        path: the JSON Lines file (see the module docstring).
        backends: backend names; None means every available one: ``lexicon``, ``target`` and ``llm`` when an
            endpoint is configured (``FRAME_LLM_BASE_URL`` or ``llm_config["base_url"]``).
        split: ``"dev"``, ``"heldout"`` or None (all).
        llm_config: keyword arguments of the ``llm`` backend (base_url, model, timeout_s, cache_dir).

    Returns:
        ``{"file", "split", "n", "results": [evaluate_descriptions(...) per backend], "skipped": {name: why}}``.

    Raises:
        ValueError: for a malformed file, an unknown split or backend (``oracle`` takes composition names).
        frame_retrieval.llm.LLMError: when ``llm`` is asked for explicitly and fails.
    """
    from frame_retrieval.llm import LLMConfigError
    from frame_retrieval.queries.factory import get_decomposer

    items = load_descriptions(path, split=split)
    explicit = backends is not None
    names = list(backends) if backends is not None else [*OFFLINE_BACKENDS, "llm"]
    results: list[dict[str, Any]] = []
    skipped: dict[str, str] = {}
    for name in names:
        if name == "oracle":
            raise ValueError("The oracle decomposer takes composition names, not descriptions; "
                             f"evaluate {', '.join(OFFLINE_BACKENDS)} or llm.")
        config = dict(llm_config or {}) if name == "llm" else {}
        try:
            decomposer = get_decomposer(name, **config)
        except LLMConfigError:
            if explicit:
                raise
            skipped[name] = "no endpoint configured (set FRAME_LLM_BASE_URL or pass --llm-base-url)"
            continue
        results.append(evaluate_descriptions(items, decomposer))
    return {"file": str(path), "split": split or "all", "n": len(items), "results": results, "skipped": skipped}


def render_file_evaluation(report: Mapping[str, Any], verbose: bool = False) -> str:
    """The readable report of :func:`evaluate_file`: the table, the per-split figures, failures with --verbose."""
    lines = [f"{report['file']} ({report['split']}, {report['n']} descriptions)", "",
             render_table(report["results"], report.get("skipped"))]
    for r in report["results"]:
        if len(r["per_split"]) > 1:
            parts = [f"{s} {100 * c['exact_match']:.1f}% exact, {100 * c['category_accuracy']:.1f}% category (n={c['n']})"
                     for s, c in r["per_split"].items()]
            lines.append(f"{r['backend']}: " + "; ".join(parts))
    for r in report["results"]:
        fails = r["failures"]
        if verbose and fails:
            lines.append(f"{r['backend']} failures ({len(fails)}):")
            for f in fails:
                want = ", ".join(f["attributes"] + [f"not {a}" for a in f["exclusions"]]) or "(nothing)"
                got = ", ".join([*f["weights"], *[f"not {a}" for a in f["got_exclusions"]]]) or "(nothing)"
                lines.append(f"  [{f['id']}] {f['text']!r}: want {want}; got {got}")
    if not verbose and any(r["failures"] for r in report["results"]):
        lines.append("--verbose lists the failures")
    return "\n".join(lines)
