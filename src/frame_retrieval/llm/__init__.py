"""An OpenAI-compatible chat client (standard library only): JSON mode, retries, timeouts, on-disk cache.

Used by the ``llm`` query decomposer and the LLM baselines::

    from frame_retrieval.llm import LLMClient
    client = LLMClient.from_config()          # FRAME_LLM_BASE_URL / FRAME_LLM_MODEL / FRAME_LLM_API_KEY
    client.chat_json([{"role": "user", "content": "..."}])
"""

from __future__ import annotations

from frame_retrieval.llm.cache import JsonCache, default_cache_dir, stable_hash
from frame_retrieval.llm.client import (
    DEFAULT_MODEL,
    LLMClient,
    LLMConfigError,
    LLMError,
    LLMHTTPError,
    LLMResponse,
    LLMResponseError,
    LLMStats,
    LLMTimeoutError,
    parse_json_object,
)

__all__ = [
    "DEFAULT_MODEL",
    "JsonCache",
    "LLMClient",
    "LLMConfigError",
    "LLMError",
    "LLMHTTPError",
    "LLMResponse",
    "LLMResponseError",
    "LLMStats",
    "LLMTimeoutError",
    "default_cache_dir",
    "parse_json_object",
    "stable_hash",
]
