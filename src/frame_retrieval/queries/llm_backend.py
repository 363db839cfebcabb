"""The ``llm`` decomposer: one scene-independent chat call per query, projected onto the vocabulary.

Follows appendix A's decomposition prompt ("FRAME query decomposition"): temperature 0, JSON output,
the 47-attribute vocabulary grouped by family, the weight scale (1.0 required, 0.7-0.9 strongly preferred,
0.3-0.5 weakly preferred) and the paper's strict schema rules. The wording below is ours; the rules are the paper's.
``exclusions`` (negated attributes) are our extension.

The answer is projected onto the vocabulary: unknown keys are dropped and reported in ``Decomposition.unknown``,
weights are clipped to [0, 1] (zero or negative ones omitted), non-numeric ones dropped. Malformed JSON is asked for
once more, then a clear error. Valid answers are cached on disk, keyed by model + prompt hash + query.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
from collections.abc import Iterable, Mapping
from typing import Any

from frame_retrieval.llm.cache import JsonCache, default_cache_dir, stable_hash
from frame_retrieval.llm.client import LLMClient, LLMResponseError
from frame_retrieval.queries.base import NOTE_NOTHING_RECOGNISED, NOTE_ONLY_EXCLUSIONS, Decomposition
from frame_retrieval.vocab import ATTRIBUTE_INDEX, FAMILIES

logger = logging.getLogger(__name__)

_FAMILY_TITLES = {
    "fine_category": "Object category",
    "super_category": "Super-category",
    "size": "Size",
    "material": "Material",
    "roughness": "Surface roughness",
    "metallicity": "Metallicity",
    "articulatability": "Articulation",
}


def _vocabulary_block() -> str:
    lines = []
    for fam, attrs in FAMILIES.items():
        lines.append(f"{_FAMILY_TITLES[fam]}: {', '.join(attrs)}")
    return "\n".join(lines)


# Our wording of appendix A's decomposition prompt (same vocabulary, weight scale and schema rules).
SYSTEM_PROMPT = "You translate a request to find one object into weights over a fixed list of attributes. Answer with JSON only."

USER_TEMPLATE = """Attribute list (47 names, by family):
{vocabulary}

Give each attribute the request asks for a weight in [0, 1]:
  1.0      the object must have it
  0.7-0.9  strongly preferred
  0.3-0.5  weakly preferred
Leave out every attribute the request does not ask for.

Rules:
1. Write attribute names exactly as listed; any other name is discarded.
2. The metallic look is "metallic" (never "roughness_metallic"); the material is "mat_metal". Keep them apart.
3. Bathroom fixtures are "super_bathroom_fixtures" (there is no "cat_bathroom_fixtures").
4. Only constraints the request states, or that follow from it without doubt. Do not add likely alternatives,
   typical materials, sizes or example categories.
5. A general request for something to sit on is "super_seating_furniture", not a list of chair types.
6. All constraints must hold together; never turn one constraint into a set of alternatives.
7. If unsure whether an attribute is required, leave it out.
8. Rooms, locations, neighbouring objects and colours are not attributes: ignore them.
9. If the request says the object must NOT have an attribute ("not metal", "anything but leather"), put that
   attribute under "exclusions" with a weight on the same scale, not under "weights".

Request: "{query}"

Answer as JSON: {{"weights": {{"attribute_name": weight, ...}}, "exclusions": {{}}, "rationale": "one short sentence"}}"""

PROMPT_HASH = hashlib.sha256((SYSTEM_PROMPT + "\n" + USER_TEMPLATE).encode("utf-8")).hexdigest()[:16]


def _weights_schema(bounded: bool = True) -> dict[str, Any]:
    value: dict[str, Any] = {"type": "number", "minimum": 0, "maximum": 1} if bounded else {"type": "number"}
    return {"type": "object", "additionalProperties": False, "properties": {a: dict(value) for a in ATTRIBUTE_INDEX}}


#: The answer's JSON schema, sent as ``response_format`` ``json_schema`` when the decomposer is ``structured``
#: (attribute keys optional, so not OpenAI-``strict``; llama.cpp's server compiles it into a grammar).
DECOMPOSITION_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {"weights": _weights_schema(), "exclusions": _weights_schema(), "rationale": {"type": "string"}},
    "required": ["weights"],
    "additionalProperties": False,
}
#: What an answer is checked against: the same keys and types, no numeric bounds. Weights outside [0, 1] are clipped
#: by :func:`project_answer` (llama.cpp's grammars enforce keys and types but not ``minimum``/``maximum``, so a small
#: model answers 2 or 3 now and then; that is a usable answer, not a failed one).
DECOMPOSITION_CHECK_SCHEMA: dict[str, Any] = {
    **DECOMPOSITION_SCHEMA,
    "properties": {"weights": _weights_schema(False), "exclusions": _weights_schema(False),
                   "rationale": {"type": "string"}},
}


def build_messages(query: str) -> list[dict[str, str]]:
    """The chat messages for one query: ``[system, user]``."""
    q = query.replace('"', "'").strip()
    return [
        {"role": "system", "content": SYSTEM_PROMPT},
        {"role": "user", "content": USER_TEMPLATE.format(vocabulary=_vocabulary_block(), query=q)},
    ]


def _project(raw: Any, kind: str, unknown: list[str], problems: list[str]) -> dict[str, float]:
    """Keep vocabulary attributes with numeric weights, clipped to [0, 1]; drop and report the rest."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        problems.append(f"{kind} is not an object ({type(raw).__name__}); ignored")
        return {}
    out: dict[str, float] = {}
    for key, value in raw.items():
        name = str(key).strip()
        if name not in ATTRIBUTE_INDEX and name.lower() in ATTRIBUTE_INDEX:
            name = name.lower()
        if name not in ATTRIBUTE_INDEX:
            unknown.append(str(key))
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
            problems.append(f"non-numeric {kind} value for {name} ({value!r}) dropped")
            continue
        w = min(1.0, max(0.0, float(value)))
        if w > 0.0:
            out[name] = max(out.get(name, 0.0), w)
    return out


def project_answer(answer: Mapping[str, Any], backend: str = "llm") -> Decomposition:
    """Project an LLM answer ``{"weights": {...}, "exclusions": {...}}`` onto the vocabulary.

    A flat object of attribute weights (no ``"weights"`` key) is accepted too.
    """
    unknown: list[str] = []
    problems: list[str] = []
    if "weights" in answer:
        raw_w: Any = answer.get("weights")
    else:
        raw_w = {k: v for k, v in answer.items() if k not in ("exclusions", "rationale")}
    weights = _project(raw_w, "weights", unknown, problems)
    exclusions = _project(answer.get("exclusions"), "exclusions", unknown, problems)
    for a in list(exclusions):
        if a in weights:
            del exclusions[a]
            problems.append(f"{a} is both asked for and excluded; kept as asked for")
    notes = []
    if not weights:
        notes.append(NOTE_ONLY_EXCLUSIONS if exclusions else NOTE_NOTHING_RECOGNISED)
    if unknown:
        notes.append(f"dropped {len(unknown)} key(s) not in the vocabulary")
    notes.extend(problems)
    return Decomposition(weights=weights, exclusions=exclusions, unknown=unknown, note="; ".join(notes), backend=backend)


class LLMDecomposer:
    """Decompose queries with any OpenAI-compatible chat endpoint.

    Args:
        base_url, model, api_key: the endpoint (default from ``FRAME_LLM_BASE_URL`` / ``FRAME_LLM_MODEL`` /
            ``FRAME_LLM_API_KEY``, also ``OPENAI_BASE_URL`` / ``OPENAI_API_KEY``).
        timeout_s, max_retries, backoff_s: passed to :class:`frame_retrieval.llm.LLMClient`.
        cache_dir: answer cache root (default :func:`frame_retrieval.llm.cache.default_cache_dir`); False disables it.
        client: an already built client (then the endpoint arguments are ignored).
        max_tokens: the answer budget per call.
        structured: ask for structured output (``response_format`` ``json_schema`` with
            :data:`DECOMPOSITION_SCHEMA`) instead of a plain JSON object, and check answers against it; what small
            local models need to answer in the format (llama.cpp's server turns the schema into a grammar).
            None (default) reads ``FRAME_LLM_STRUCTURED`` (``1``/``true`` turns it on).

    Raises:
        frame_retrieval.llm.LLMConfigError: when no endpoint is configured.
    """

    name = "llm"

    def __init__(
        self,
        base_url: str | None = None,
        model: str | None = None,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 3,
        backoff_s: float = 1.0,
        cache_dir: str | os.PathLike[str] | bool | None = None,
        client: LLMClient | None = None,
        max_tokens: int = 400,
        structured: bool | None = None,
    ) -> None:
        self.client = client or LLMClient.from_config(
            base_url=base_url, model=model, api_key=api_key, timeout_s=timeout_s, max_retries=max_retries,
            cache_dir=False, backoff_s=backoff_s,
        )
        if cache_dir is False:
            self.cache: JsonCache | None = None
        else:
            root = default_cache_dir() if cache_dir in (None, True) else cache_dir
            self.cache = JsonCache(root, "decompose")
        self.max_tokens = max_tokens
        if structured is None:
            structured = os.environ.get("FRAME_LLM_STRUCTURED", "").strip().lower() in ("1", "true", "yes", "on")
        self.structured = structured
        self.cache_hits = 0

    def cache_key(self, text: str) -> str:
        """The cache key of one query: model + prompt hash + query text."""
        return stable_hash({"model": self.client.model, "prompt": PROMPT_HASH, "query": text})

    def answer(self, text: str) -> dict[str, Any]:
        """The model's raw JSON answer for ``text`` (from the cache when present)."""
        key = self.cache_key(text)
        if self.cache is not None:
            hit = self.cache.get(key)
            if isinstance(hit, dict) and isinstance(hit.get("answer"), dict):
                self.cache_hits += 1
                return hit["answer"]
        try:
            obj = self.client.chat_json(build_messages(text), max_tokens=self.max_tokens, json_retries=1,
                                        schema=DECOMPOSITION_SCHEMA if self.structured else None,
                                        schema_name="frame_decomposition", strict=False,
                                        check_schema=DECOMPOSITION_CHECK_SCHEMA if self.structured else None)
        except LLMResponseError as exc:
            raise LLMResponseError(f"LLM decomposition of {text!r} failed: {exc}") from exc
        if self.cache is not None:
            self.cache.put(key, {"model": self.client.model, "prompt_hash": PROMPT_HASH, "query": text, "answer": obj})
        return obj

    def decompose(self, text: str) -> Decomposition:
        """Decompose one query (one chat call unless cached)."""
        return project_answer(self.answer(text), backend=self.name)

    def decompose_many(self, texts: Iterable[str]) -> list[Decomposition]:
        """Decompose several queries, in order (sequential calls)."""
        return [self.decompose(t) for t in texts]
