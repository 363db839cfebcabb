"""Size limits for everything read from outside: imported files, pickles, JSON documents, HTTP bodies.

Every limit has a documented default (``docs/importers.md``, ``docs/service.md``), an environment variable and,
where a command reads such input, a CLI option (the option wins over the variable, the variable over the default):

============================  ========================  ===============  ==========================================
limit                         environment variable      default          what it bounds
============================  ========================  ===============  ==========================================
``max_input_bytes``           ``FRAME_MAX_INPUT_BYTES``   1 000 000 000  bytes of one imported file after
                                                                         decompression (gzip pickles, JSON files)
``max_elements``              ``FRAME_MAX_ELEMENTS``      10 000 000     container items a pickle may build through
                                                                         constructor calls (``list(range(n))``, ...)
                                                                         and objects per imported scene
``max_array_bytes``           ``FRAME_MAX_ARRAY_BYTES``   2 000 000 000  bytes of all arrays/buffers a pickle asks
                                                                         numpy or ``bytes``/``bytearray`` to allocate
``max_json_depth``            ``FRAME_MAX_JSON_DEPTH``    64             nesting of ``[`` / ``{`` in a JSON document
                                                                         (imported files, stored files, HTTP bodies)
``max_body_bytes``            ``FRAME_MAX_BODY_BYTES``    65 536         bytes of one HTTP request body
============================  ========================  ===============  ==========================================

Limits are checked before the memory is allocated (a pickle asking for an 8 TB array is refused when it asks, not
when the allocation fails). A refusal raises :class:`InputLimitError` naming the limit, the variable and the option
to raise it.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

#: Field name -> (environment variable, CLI option, default, unit for messages).
LIMITS: dict[str, tuple[str, str, int, str]] = {
    "max_input_bytes": ("FRAME_MAX_INPUT_BYTES", "--max-input-bytes", 1_000_000_000, "bytes"),
    "max_elements": ("FRAME_MAX_ELEMENTS", "--max-elements", 10_000_000, "elements"),
    "max_array_bytes": ("FRAME_MAX_ARRAY_BYTES", "--max-array-bytes", 2_000_000_000, "bytes"),
    "max_json_depth": ("FRAME_MAX_JSON_DEPTH", "--max-json-depth", 64, "levels"),
    "max_body_bytes": ("FRAME_MAX_BODY_BYTES", "--max-body-bytes", 65_536, "bytes"),
}


class InputLimitError(ValueError):
    """An input exceeds one of the :class:`InputLimits`; the message names the limit and how to raise it."""


class LimitSettingError(ValueError):
    """A limit is set to a bad value (a ``FRAME_MAX_*`` variable or a ``--max-*`` option); the message names it."""


def how_to_raise(name: str) -> str:
    """``"raise it with --max-x N or FRAME_MAX_X=N"`` for the limit ``name``."""
    env, opt, _, _ = LIMITS[name]
    return f"if the input is genuine, raise the limit with {opt} N or the environment variable {env}=N"


@dataclass(frozen=True)
class InputLimits:
    """The limits in force (see the module docstring for what each bounds); all positive integers."""

    max_input_bytes: int = LIMITS["max_input_bytes"][2]
    max_elements: int = LIMITS["max_elements"][2]
    max_array_bytes: int = LIMITS["max_array_bytes"][2]
    max_json_depth: int = LIMITS["max_json_depth"][2]
    max_body_bytes: int = LIMITS["max_body_bytes"][2]

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                env, opt, default, _ = LIMITS[f.name]
                raise LimitSettingError(
                    f"{opt} (or {env}) must be a positive integer; got {v!r}. The default is {default}."
                )

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None, **overrides: int | None) -> InputLimits:
        """The defaults, overridden by ``FRAME_MAX_*`` environment variables, overridden by non-None ``overrides``.

        Raises:
            LimitSettingError: a variable or override is not a positive integer (the message names it).
        """
        env = os.environ if env is None else env
        values: dict[str, int] = {}
        for name, (var, _opt, default, _) in LIMITS.items():
            raw = env.get(var)
            if raw is not None and raw.strip():
                text = raw.strip().replace("_", "")
                if not re.fullmatch(r"[0-9]+", text) or int(text) < 1:
                    raise LimitSettingError(
                        f"The environment variable {var}={raw!r} must be a positive integer ({LIMITS[name][3]}); "
                        f"unset it to use the default {default}."
                    )
                values[name] = int(text)
        for name, v in overrides.items():
            if name not in LIMITS:
                raise TypeError(f"unknown limit {name!r}; known: {', '.join(LIMITS)}")
            if v is not None:
                values[name] = v
        return replace(cls(), **values) if values else cls()

    def refuse(self, name: str, what: str, got: int, *, cli: bool = True) -> InputLimitError:
        """The error for ``what`` (e.g. ``"the pickle asks builtins.bytearray for a buffer"``) over limit ``name``.

        ``got`` is the amount asked for; ``cli=False`` leaves the CLI option out of the fix (the input is read by
        commands that have no such option, e.g. stored files).
        """
        env, _, _, unit = LIMITS[name]
        fix = how_to_raise(name) if cli else f"if the input is genuine, raise the limit with the environment variable {env}=N"
        return InputLimitError(
            f"{what} ({got:,} {unit}, over the limit of {getattr(self, name):,} set by {env}); refused before "
            f"allocating it. {fix[0].upper()}{fix[1:]}."
        )


# ---------------------------------------------------------------------------------------------- JSON depth
_KEEP = bytes(range(256)).translate(None, delete=b'[]{}"')  # every byte but brackets and quotes
_OPEN, _CLOSE = (ord("["), ord("{")), (ord("]"), ord("}"))


def json_depth(data: bytes | str) -> int:
    """The deepest nesting of ``[``/``{`` in a JSON text (strings skipped); runs in C speed (regex + numpy).

    Works on invalid JSON too (an unclosed bracket still counts), so it can run before :func:`json.loads`, whose
    recursion a deeply nested document would exhaust.
    """
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data
    if raw.count(b"[") + raw.count(b"{") <= 1:
        return int(b"[" in raw or b"{" in raw)
    # drop escapes (left to right, as JSON reads them), then keep only brackets and quotes
    skel = np.frombuffer(raw.replace(b"\\\\", b"").replace(b'\\"', b"").translate(None, delete=_KEEP), np.uint8)
    outside = (np.cumsum(skel == ord('"')) % 2) == 0  # an even number of quotes so far: not inside a string
    sel = skel[outside & (skel != ord('"'))]
    steps = np.where((sel == _OPEN[0]) | (sel == _OPEN[1]), 1, -1).astype(np.int32)
    return int(np.cumsum(steps).max(initial=0))


def check_json_depth(data: bytes | str, where: str, limits: InputLimits | None = None, *, cli: bool = True) -> None:
    """Raise :class:`InputLimitError` when ``data`` nests deeper than ``limits.max_json_depth`` (``cli``: as in
    :meth:`InputLimits.refuse`)."""
    limits = limits or InputLimits.from_env()
    depth = json_depth(data)
    if depth > limits.max_json_depth:
        raise limits.refuse("max_json_depth", f"{where}: JSON nested too deep", depth, cli=cli)


def describe_unicode_error(exc: UnicodeDecodeError) -> str:
    """``"byte 0xff at offset 12 is not valid UTF-8"`` for a decode error."""
    bad = exc.object[exc.start : exc.start + 1]
    return f"byte 0x{bad.hex()} at offset {exc.start} is not valid UTF-8 ({exc.reason})"


def first_lone_surrogate(value: Any) -> tuple[list[str | int], str] | None:
    """(path, string) of the first string in a parsed JSON value holding a lone UTF-16 surrogate, else None.

    ``json.loads`` accepts ``"\\ud800"`` and returns a ``str`` that cannot be encoded as UTF-8; walking the value
    (iteratively, keys too) finds it before anything tries to store or echo it.
    """
    stack: list[tuple[list[str | int], Any]] = [([], value)]
    while stack:
        path, v = stack.pop()
        if isinstance(v, str):
            try:
                v.encode("utf-8")
            except UnicodeEncodeError:
                return path, v
        elif isinstance(v, dict):
            for k, item in v.items():
                try:
                    str(k).encode("utf-8")
                except UnicodeEncodeError:
                    return [*path, k], k
                stack.append(([*path, k], item))
        elif isinstance(v, list):
            stack.extend(([*path, i], item) for i, item in enumerate(v))
    return None


__all__ = [
    "LIMITS",
    "InputLimitError",
    "InputLimits",
    "LimitSettingError",
    "check_json_depth",
    "describe_unicode_error",
    "first_lone_surrogate",
    "how_to_raise",
    "json_depth",
]
