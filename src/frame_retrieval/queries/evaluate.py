"""Exact-match rate of a decomposer against a protocol's own query forms.

A query form of composition ``c`` is an *exact match* when every required attribute of ``c`` gets weight >= 0.5
and nothing else does (no other attribute at weight >= 0.5, no exclusion at weight >= 0.5). Reported overall,
per class (C1-C6) and per kind (direct / indirect), with the failures.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from frame_retrieval.queries.base import Decomposer, Decomposition
from frame_retrieval.vocab import COMPOSITION_BY_NAME

THRESHOLD = 0.5


def load_protocol_queries(directory: str | Path) -> dict[str, list[dict[str, str]]]:
    """``composition -> [{query_id, text, kind}, ...]`` from a protocol directory.

    A full protocol (with ``protocol.json``) is read through :meth:`frame_retrieval.protocol.Protocol.load`;
    a directory with only ``queries.json`` (``{"queries": {...}}`` or the bare mapping) is read directly.

    Raises:
        ValueError: when the directory or its queries are missing or malformed.
    """
    d = Path(directory)
    if not d.is_dir():
        raise ValueError(f"Protocol directory {str(d)!r} does not exist. Build one with: frame protocol build --world DIR --out DIR")
    if (d / "protocol.json").exists():
        from frame_retrieval.protocol import Protocol

        proto = Protocol.load(d)
        return {name: [f.to_json() for f in forms] for name, forms in proto.queries.items()}
    path = d / "queries.json"
    if not path.exists():
        raise ValueError(f"{str(d)!r} has neither protocol.json nor queries.json; is it a protocol directory?")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc}).") from exc
    queries = doc.get("queries", doc) if isinstance(doc, dict) else None
    if not isinstance(queries, dict):
        raise ValueError(f"{path}: expected {{'queries': {{composition: [{{query_id, text, kind}}, ...]}}}}.")
    out: dict[str, list[dict[str, str]]] = {}
    for name, forms in queries.items():
        if name in ("format", "version"):
            continue
        if not isinstance(forms, list) or not all(isinstance(f, dict) and "text" in f for f in forms):
            raise ValueError(f"{path}: the forms of {name!r} must be a list of objects with query_id, text, kind.")
        out[name] = [
            {"query_id": str(f.get("query_id", f"{name}/q{i:02d}")), "text": str(f["text"]), "kind": str(f.get("kind", "direct"))}
            for i, f in enumerate(forms)
        ]
    return out


def match_result(decomposition: Decomposition, required: Sequence[str]) -> tuple[list[str], list[str]]:
    """``(missing, extra)`` of one decomposition against the required attributes (threshold 0.5)."""
    missing = [a for a in required if decomposition.weights.get(a, 0.0) < THRESHOLD]
    extra = [a for a, w in decomposition.weights.items() if w >= THRESHOLD and a not in required]
    extra += [f"not {a}" for a, w in decomposition.exclusions.items() if w >= THRESHOLD]
    return missing, extra


def _rate(n_ok: int, n: int) -> dict[str, Any]:
    return {"n": n, "exact": n_ok, "exact_match": (n_ok / n) if n else None}


def evaluate_decomposer(queries: Mapping[str, Sequence[Mapping[str, str]]], decomposer: Decomposer) -> dict[str, Any]:
    """Exact-match figures of ``decomposer`` on ``composition -> [{query_id, text, kind}]``.

    Returns:
        ``{"backend", "n_queries", "exact_match", "n_exact", "per_class": {C1: {n, exact, exact_match}, ...},
        "per_kind": {direct: ..., indirect: ...}, "mean_us_per_query", "failures": [...]}``.

    Raises:
        ValueError: for a composition name that is not one of the 60.
    """
    per_class: dict[str, list[int]] = {}
    per_kind: dict[str, list[int]] = {}
    failures: list[dict[str, Any]] = []
    n = n_ok = 0
    elapsed = 0.0
    for name, forms in queries.items():
        comp = COMPOSITION_BY_NAME.get(name)
        if comp is None:
            raise ValueError(f"Unknown composition {name!r} in the protocol's queries (not one of the 60 of the paper).")
        for f in forms:
            t0 = time.perf_counter()
            dec = decomposer.decompose(f["text"])
            elapsed += time.perf_counter() - t0
            missing, extra = match_result(dec, comp.attributes)
            ok = not missing and not extra
            n += 1
            n_ok += ok
            kind = f.get("kind", "direct")
            for table, key in ((per_class, comp.cls), (per_kind, kind)):
                cell = table.setdefault(key, [0, 0])
                cell[0] += ok
                cell[1] += 1
            if not ok:
                failures.append({
                    "query_id": f.get("query_id", ""), "composition": name, "class": comp.cls, "kind": kind,
                    "text": f["text"], "required": list(comp.attributes), "missing": missing, "extra": extra,
                    "weights": dec.weights, "exclusions": dec.exclusions,
                })
    return {
        "backend": getattr(decomposer, "name", type(decomposer).__name__),
        "n_queries": n,
        "n_exact": n_ok,
        "exact_match": (n_ok / n) if n else None,
        "per_class": {k: _rate(*per_class[k]) for k in sorted(per_class)},
        "per_kind": {k: _rate(*per_kind[k]) for k in sorted(per_kind)},
        "mean_us_per_query": (elapsed / n * 1e6) if n else None,
        "failures": failures,
    }


def evaluate_protocol(directory: str | Path, backend: str = "lexicon", **config: Any) -> dict[str, Any]:
    """:func:`evaluate_decomposer` of backend ``backend`` on the protocol at ``directory``."""
    if backend == "oracle":
        raise ValueError("The oracle decomposer takes composition names, not query texts; evaluate 'lexicon' or 'llm'.")
    from frame_retrieval.queries.factory import get_decomposer

    return evaluate_decomposer(load_protocol_queries(directory), get_decomposer(backend, **config))


def render_evaluation(result: Mapping[str, Any], verbose: bool = False) -> str:
    """A readable report of :func:`evaluate_decomposer`'s result."""

    def pct(cell: Mapping[str, Any]) -> str:
        r = cell.get("exact_match")
        return "n/a" if r is None else f"{100 * r:.1f}% ({cell['exact']}/{cell['n']})"

    lines = [
        f"{result['backend']} decomposer: exact match {pct({'exact_match': result['exact_match'], 'exact': result['n_exact'], 'n': result['n_queries']})}",
        "per class: " + ", ".join(f"{k} {pct(v)}" for k, v in result["per_class"].items()),
        "per kind:  " + ", ".join(f"{k} {pct(v)}" for k, v in result["per_kind"].items()),
    ]
    if result.get("mean_us_per_query") is not None:
        lines.append(f"mean decomposition time: {result['mean_us_per_query']:.1f} us/query")
    fails = result["failures"]
    if verbose and fails:
        lines.append(f"failures ({len(fails)}):")
        for f in fails:
            what = "; ".join(x for x in (
                f"missing {', '.join(f['missing'])}" if f["missing"] else "",
                f"extra {', '.join(f['extra'])}" if f["extra"] else "",
            ) if x)
            lines.append(f"  [{f['query_id']}] {f['text']!r}: {what}")
    elif fails:
        lines.append(f"{len(fails)} failure(s); --verbose lists them")
    return "\n".join(lines)
