"""Progress of long loops (world build, probe training, encoding, ranking), on a terminal and in a log.

One helper for every loop that reports progress:

- on a terminal (stderr is a tty): a tqdm bar;
- elsewhere (stderr is a file or a pipe, e.g. ``frame bench 2> bench.log``): plain lines on stderr, one at every
  10 % of the loop and at least every :data:`LINE_EVERY_S` seconds, plus a last line when the loop ends, e.g.
  ``world build: 40/168 houses (24%), 31 s, about 98 s left``. Loops that finish within :data:`LINE_MIN_S`
  seconds print nothing, so fast steps do not fill the log;
- nothing when the caller passes ``enabled=False`` (library default), under ``frame --quiet``, or when the
  environment variable ``FRAME_PROGRESS`` is ``off`` (``0``, ``false``, ``no`` work too). ``FRAME_PROGRESS=lines``
  forces plain lines on a terminal, ``FRAME_PROGRESS=bar`` forces the bar.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from contextvars import ContextVar
from typing import IO, Any, Literal, TypeVar

T = TypeVar("T")
Mode = Literal["off", "bar", "lines"]

#: Environment variable: off | lines | bar (unset: bar on a terminal, lines elsewhere).
PROGRESS_ENV = "FRAME_PROGRESS"
#: Plain-line mode prints a line each time the loop passes another multiple of this fraction.
LINE_FRACTION_STEP = 0.1
#: ... and at least this often (seconds), also for loops of unknown length.
LINE_EVERY_S = 30.0
#: ... but nothing before the loop has run this long (seconds): fast loops stay silent.
LINE_MIN_S = 2.0

_QUIET: ContextVar[bool] = ContextVar("frame_progress_quiet", default=False)
_OFF = {"0", "off", "false", "no", "quiet", "none"}


@contextlib.contextmanager
def quiet(enabled: bool = True) -> Iterator[None]:
    """Silence every progress report inside the block (``frame --quiet``)."""
    token = _QUIET.set(enabled)
    try:
        yield
    finally:
        _QUIET.reset(token)


def progress_mode(enabled: bool = True, stream: IO[str] | None = None) -> Mode:
    """How progress is shown: ``"off"``, ``"bar"`` (tqdm, on a terminal) or ``"lines"`` (plain lines, in a log)."""
    if not enabled or _QUIET.get():
        return "off"
    env = os.environ.get(PROGRESS_ENV, "").strip().lower()
    if env in _OFF:
        return "off"
    if env in ("lines", "log"):
        return "lines"
    if env in ("bar", "tty"):
        return "bar"
    s = stream if stream is not None else sys.stderr
    isatty = getattr(s, "isatty", None)
    try:
        tty = bool(isatty()) if callable(isatty) else False
    except (ValueError, OSError):  # a closed stream
        tty = False
    return "bar" if tty else "lines"


def _plural(unit: str) -> str:
    return unit if unit in ("it", "") or unit.endswith("s") else unit + "s"


def _seconds(s: float) -> str:
    if s < 100:
        return f"{s:.0f} s"
    m, sec = divmod(round(s), 60)
    return f"{m} min {sec:02d} s"


class Progress:
    """A progress report over ``total`` steps: a tqdm bar, periodic plain lines, or nothing (see the module doc).

    Use as a context manager (or call :meth:`close`); :meth:`update` after each step.

    Args:
        total: the number of steps (None: unknown; plain lines then report the count every :data:`LINE_EVERY_S`).
        desc: what runs, e.g. ``"world build"``.
        unit: one step, e.g. ``"house"`` (plural formed with ``s``).
        enabled: False: report nothing (the library's default for callers that did not ask for progress).
        leave: keep the tqdm bar on screen after the loop.
        stream: where to write (default: ``sys.stderr`` at construction).
        clock: seconds since some origin (default ``time.monotonic``; tests pass a fake clock).
    """

    def __init__(
        self,
        total: int | None = None,
        desc: str = "",
        unit: str = "it",
        enabled: bool = True,
        *,
        leave: bool = False,
        stream: IO[str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total = int(total) if total is not None else None
        self.desc = desc
        self.unit = unit
        self.n = 0
        self.stream = stream if stream is not None else sys.stderr
        self.mode: Mode = progress_mode(enabled, self.stream)
        self._clock = clock
        self._t0 = clock()
        self._last_line_t = self._t0
        self._last_step = 0
        self._last_line_n = 0
        self._postfix = ""
        self._closed = False
        self.lines: int = 0  # plain lines written so far
        self._bar: Any = None
        if self.mode == "bar":
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, desc=desc, unit=unit, leave=leave, file=self.stream)

    # ------------------------------------------------------------------ reporting
    def update(self, n: int = 1) -> None:
        """Count ``n`` more steps done."""
        self.n += n
        if self._bar is not None:
            self._bar.update(n)
        elif self.mode == "lines":
            self._maybe_line()

    def set_postfix(self, **values: Any) -> None:
        """Extra figures shown after the count, e.g. ``loss=0.1234`` (bar and plain lines)."""
        self._postfix = ", ".join(f"{k}={v}" for k, v in values.items())
        if self._bar is not None:
            self._bar.set_postfix(**values)

    def _maybe_line(self) -> None:
        now = self._clock()
        if now - self._t0 < LINE_MIN_S:
            return
        step = self._last_step
        if self.total:
            step = math.floor(self.n / self.total / LINE_FRACTION_STEP + 1e-9)
        if step > self._last_step or now - self._last_line_t >= LINE_EVERY_S:
            self._last_step = max(step, self._last_step)
            self._line(now)

    def _line(self, now: float, done: bool = False) -> None:
        elapsed = now - self._t0
        if self.total:
            pct = 100.0 * self.n / self.total
            text = f"{self.desc}: {self.n}/{self.total} {_plural(self.unit)} ({pct:.0f}%), {_seconds(elapsed)}"
            if not done and 0 < self.n < self.total:
                text += f", about {_seconds(elapsed * (self.total - self.n) / self.n)} left"
        else:
            text = f"{self.desc}: {self.n} {_plural(self.unit)}, {_seconds(elapsed)}"
        if done:
            text += ", done"
        if self._postfix:
            text += f" ({self._postfix})"
        self.stream.write(text + "\n")
        with contextlib.suppress(AttributeError, ValueError, OSError):
            self.stream.flush()
        self.lines += 1
        self._last_line_t = now
        self._last_line_n = self.n

    def close(self) -> None:
        """End the report: close the bar, or write the last plain line (if the loop ran long enough to report)."""
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self.mode == "lines":
            now = self._clock()
            if now - self._t0 >= LINE_MIN_S and (self.lines == 0 or self._last_line_n != self.n):
                self._line(now, done=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_iter(
    iterable: Iterable[T],
    desc: str = "",
    unit: str = "it",
    enabled: bool = True,
    *,
    total: int | None = None,
    leave: bool = False,
    stream: IO[str] | None = None,
) -> Iterator[T]:
    """Yield the items of ``iterable`` while reporting progress (see :class:`Progress`); ``total`` defaults to
    ``len(iterable)`` when it has one."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    with Progress(total, desc, unit, enabled, leave=leave, stream=stream) as bar:
        for item in iterable:
            yield item
            bar.update(1)


__all__ = [
    "LINE_EVERY_S",
    "LINE_FRACTION_STEP",
    "LINE_MIN_S",
    "PROGRESS_ENV",
    "Progress",
    "progress_iter",
    "progress_mode",
    "quiet",
]
