"""`frame decompose` command: query text -> attribute weights (lexicon, target, llm or oracle backend)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer

from frame_retrieval.cli.common import fail, print_json


def _readable(text: str, d: Any) -> str:
    parts = [f"{a}={w:g}" for a, w in d.weights.items()]
    parts += [f"not {a}={w:g}" for a, w in d.exclusions.items()]
    body = ", ".join(parts) if parts else "(nothing)"
    extra = f"  [{d.note}]" if d.note else ""
    unk = f"  not in the vocabulary: {', '.join(d.unknown)}" if d.unknown else ""
    return f"{text} -> {body}{extra}{unk}"


def register(app: typer.Typer) -> None:
    """Add the `decompose` command to the top-level app."""

    @app.command("decompose")
    def decompose(
        query: str | None = typer.Argument(None, help="The query text (a composition name for --backend oracle)."),
        backend: str | None = typer.Option(None, "--backend", "-b", help="lexicon (default) | target | llm | oracle; with --eval, "
                                           "only this one (default: every available backend)."),
        json_out: bool = typer.Option(False, "--json", help="Print JSON (one object per query, one per line)."),
        file: Path | None = typer.Option(None, "--file", "-f", help="Read one query per line ('-' = stdin); blank lines are skipped."),
        eval_protocol: Path | None = typer.Option(None, "--eval-protocol", help="Report the exact-match rate on a protocol's query forms."),
        eval_file: Path | None = typer.Option(None, "--eval", help="Report exact match, target-category accuracy and latency "
                                              "on a JSON Lines file of descriptions (tests/data/human_descriptions.jsonl)."),
        split: str | None = typer.Option(None, "--split", help="With --eval: dev | heldout (default: all)."),
        verbose: bool = typer.Option(False, "--verbose", "-v", help="With --eval-protocol or --eval: list every failure."),
        llm_base_url: str | None = typer.Option(None, "--llm-base-url", help="OpenAI-compatible base URL (else FRAME_LLM_BASE_URL)."),
        llm_model: str | None = typer.Option(None, "--llm-model", help="Model name (else FRAME_LLM_MODEL, default gpt-4o-mini)."),
        llm_timeout: float = typer.Option(60.0, "--llm-timeout", help="Seconds per LLM request attempt."),
        llm_cache_dir: Path | None = typer.Option(None, "--llm-cache-dir", help="LLM answer cache (else FRAME_LLM_CACHE_DIR or ~/.cache)."),
        no_llm_cache: bool = typer.Option(False, "--no-llm-cache", help="Do not read or write the LLM answer cache."),
    ) -> None:
        """Decompose queries into attribute weights: {"weights": {...}, "exclusions": {...}, ...}."""
        from frame_retrieval.llm import LLMError
        from frame_retrieval.queries import get_decomposer
        from frame_retrieval.queries.evaluate import evaluate_protocol, render_evaluation

        given = [x for x in (query is not None, file is not None, eval_protocol is not None, eval_file is not None) if x]
        if len(given) != 1:
            fail('Give exactly one of: a QUERY argument, --file F, --eval-protocol DIR or --eval FILE. '
                 'Example: frame decompose "a wooden table" --json')
        if split is not None and eval_file is None:
            fail("--split goes with --eval FILE (it picks the dev or heldout part of the evaluation file).")
        llm_config: dict[str, Any] = {"base_url": llm_base_url, "model": llm_model, "timeout_s": llm_timeout,
                                      "cache_dir": False if no_llm_cache else llm_cache_dir}
        if eval_file is not None:
            from frame_retrieval.queries.describe_eval import evaluate_file, render_file_evaluation

            try:
                report = evaluate_file(eval_file, backends=None if backend is None else [backend], split=split,
                                       llm_config=llm_config)
            except (ValueError, LLMError) as exc:
                fail(str(exc))
            if json_out:
                print_json(report)
            else:
                typer.echo(render_file_evaluation(report, verbose=verbose))
            return
        backend = backend or "lexicon"
        config: dict[str, Any] = llm_config if backend == "llm" else {}
        try:
            if eval_protocol is not None:
                result = evaluate_protocol(eval_protocol, backend=backend, **config)
                if json_out:
                    print_json(result)  # failures always included in JSON
                else:
                    typer.echo(render_evaluation(result, verbose=verbose))
                return
            decomposer = get_decomposer(backend, **config)
            if file is not None:
                if str(file) == "-":
                    lines = sys.stdin.read().splitlines()
                else:
                    if not file.is_file():
                        fail(f"--file {str(file)!r} does not exist or is not a file.")
                    try:
                        lines = file.read_bytes().decode("utf-8").splitlines()
                    except UnicodeDecodeError as exc:
                        from frame_retrieval.limits import describe_unicode_error

                        fail(f"--file {str(file)!r} is not UTF-8 text ({describe_unicode_error(exc)}); save it as UTF-8.")
                texts = [ln.strip() for ln in lines if ln.strip()]
            else:
                texts = [query or ""]
            for text, d in zip(texts, decomposer.decompose_many(texts), strict=True):
                if json_out:
                    print_json(d.to_json())
                else:
                    typer.echo(_readable(text, d))
        except (ValueError, LLMError) as exc:
            fail(str(exc))
