"""The settings of one benchmark run that every method's ``fit`` sees: frozen, validated once, typed.

* :class:`FitSettings` (``TrainingData.config``): the run-wide fit settings (epochs override, ``--quick``, progress,
  torch threads);
* :class:`Resources` (``TrainingData.resources``): the shared objects the harness builds once (encoders, decomposer,
  LLM client, probe cache folder). It reads like a mapping of the resources it holds (``"text_encoder" in res``,
  ``res.get("decomposer")``, ``set(res)``), so a method's ``needs`` can be checked against it.

Both validate in ``__post_init__`` (lerobot's config manners) and are built from plain mappings with
:meth:`FitSettings.from_mapping` / :meth:`Resources.from_mapping`, which reject unknown keys.

Precedence of a setting that a method also takes as a constructor argument (today: ``epochs``), resolved by
:meth:`FitSettings.epochs_for`:

1. the method's own argument (``get_method("biencoder", epochs=5)``, ``BenchConfig.method_kwargs``);
2. the run setting (``FitSettings.epochs``: ``frame bench --epochs N``, or :data:`QUICK_EPOCHS` under ``--quick``);
3. the method's default (its paper value: probes 80, ``ProbeConfig.epochs``; BiEncoder and CrossEncoder 60,
   ``TrainConfig.epochs``).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

#: Epochs of every learned method under ``--quick`` (``BenchConfig(quick=True)``), unless ``epochs`` is given.
QUICK_EPOCHS = 30


def check_epochs(value: object, where: str) -> int:
    """``value`` as an epoch count, or a ValueError naming ``where`` it came from (0, negatives, floats, bools)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{where}: epochs must be an integer >= 1; got {value!r}.")
    return value


def _unknown_keys(cls: type, given: Mapping[str, Any]) -> None:
    names = {f.name for f in fields(cls)}
    extra = sorted(set(given) - names)
    if extra:
        raise ValueError(f"Unknown {cls.__name__} key(s) {extra}; allowed: {sorted(names)}.")


@dataclass(frozen=True)
class FitSettings:
    """Run-wide fit settings (``TrainingData.config``).

    Attributes:
        epochs: epochs of every learned method that is not given its own (None: each method's default).
        quick: the run is a ``--quick`` smoke run (recorded; the epochs it implies are already in ``epochs``).
        progress: report training progress (a bar on a terminal, lines in a log).
        threads: torch CPU threads while training (None: leave torch's setting).
    """

    epochs: int | None = None
    quick: bool = False
    progress: bool = False
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.epochs is not None:
            check_epochs(self.epochs, "FitSettings")
        if self.threads is not None and (isinstance(self.threads, bool) or not isinstance(self.threads, int)
                                         or self.threads < 1):
            raise ValueError(f"FitSettings.threads must be None or an integer >= 1; got {self.threads!r}.")
        for name in ("quick", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"FitSettings.{name} must be True or False; got {getattr(self, name)!r}.")

    @classmethod
    def from_mapping(cls, given: Mapping[str, Any]) -> FitSettings:
        """From a plain mapping (``{"epochs": 2, "progress": False}``); unknown keys are an error."""
        _unknown_keys(cls, given)
        return cls(**dict(given))

    def epochs_for(self, own: int | None, default: int, method: str) -> int:
        """The epochs of ``method``: its own argument ``own``, else the run's :attr:`epochs`, else ``default``."""
        value = own if own is not None else self.epochs if self.epochs is not None else default
        where = f"Method {method!r}" + (" (its epochs argument)" if own is not None else "")
        return check_epochs(value, where)

    def record(self) -> dict[str, Any]:
        """What a result file records of the settings: ``quick``, ``progress``, and ``epochs``/``threads`` when set."""
        out: dict[str, Any] = {"quick": self.quick, "progress": self.progress}
        out.update({k: v for k, v in (("epochs", self.epochs), ("threads", self.threads)) if v is not None})
        return out


@dataclass(frozen=True)
class Resources(Mapping[str, Any]):
    """The shared resources of a run (``TrainingData.resources``); a method reads only those in its ``needs``.

    As a mapping it holds the names of the fields that are set (not None).

    Attributes:
        text_encoder: the configured query/caption :class:`~frame_retrieval.encoders.TextEncoder` (bundled MiniLM
            by default).
        visual_text_encoder: a TextEncoder mapping text into the visual embedding space (the embedded world's
            simulated text tower; SigLIP's text tower on real data).
        decomposer: the query decomposer (the lexicon by default).
        llm: an OpenAI-compatible chat client (``chat_text``), for the LLM-mediated baselines.
        probes_dir: where trained probes are cached (and shared by the FRAME variants).
    """

    text_encoder: Any = None
    visual_text_encoder: Any = None
    decomposer: Any = None
    llm: Any = None
    probes_dir: Path | None = None

    def __post_init__(self) -> None:
        if self.probes_dir is not None:
            if not isinstance(self.probes_dir, str | os.PathLike):
                raise ValueError(f"Resources.probes_dir must be a folder path; got {type(self.probes_dir).__name__}.")
            object.__setattr__(self, "probes_dir", Path(self.probes_dir))

    @classmethod
    def from_mapping(cls, given: Mapping[str, Any]) -> Resources:
        """From a plain mapping (``{"text_encoder": enc}``); unknown keys are an error."""
        _unknown_keys(cls, given)
        return cls(**dict(given))

    def __getitem__(self, name: str) -> Any:
        value = getattr(self, name, None) if name in _RESOURCE_FIELDS else None
        if value is None:
            raise KeyError(name)
        return value

    def __iter__(self) -> Iterator[str]:
        return (n for n in _RESOURCE_FIELDS if getattr(self, n) is not None)

    def __len__(self) -> int:
        return sum(1 for _ in self)


_RESOURCE_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Resources))

__all__ = ["QUICK_EPOCHS", "FitSettings", "Resources", "check_epochs"]
