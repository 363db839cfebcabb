"""The method registry: names -> factories, with the paper's grouping and helpful failures.

Method modules register themselves at import time, with the facts the harness and the report read without
building the method (mteb's model metadata)::

    from frame_retrieval.methods.registry import register
    register("frame-vis", FrameRetriever, group=ATTRIBUTE_COMPOSITIONAL, paper_name="FRAME-Vis",
             description="learned probes on visual embeddings, lexicon decomposition",
             needs=frozenset({"visual", "probes"}), input_kind="visual")

A spec's ``needs`` must equal the ``needs`` of the method its factory makes (the conformance test checks it for
every registered method). The order of the methods (``list_methods``, the report's tables) is the paper's table
3: group by group (:data:`GROUPS`), the paper's methods in its order (:data:`frame_retrieval.vocab.PAPER_MAIN_TABLE`),
then ours by name; it does not depend on which module was imported first.

Every module and sub-package of :mod:`frame_retrieval.methods` (except ``base`` and ``registry``) is imported the
first time the registry is queried, so dropping a new module into ``methods/`` is enough to make it available.
Module imports must stay cheap (torch and encoders are imported inside ``fit``), as the package rules require.

``get_method("frame-vsi")`` fails with ``Unknown method 'frame-vsi'. Did you mean 'frame-vis'? Available: ...``.
"""

from __future__ import annotations

import difflib
import importlib
import logging
import pkgutil
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from frame_retrieval.methods.base import ARRAY_NEEDS, RESOURCE_NEEDS, Retriever
from frame_retrieval.vocab import PAPER_MAIN_TABLE

logger = logging.getLogger(__name__)

#: The paper's table 3 groups ("retrieval approach"), in its order.
ZERO_SHOT = "Zero-shot embedding retrieval"
LEARNED_EMBEDDING = "Learned embedding retrieval"
LLM_RANKING = "LLM-mediated ranking"
LLM_RERANKING = "Retrieval-then-LLM reranking"
ATTRIBUTE_COMPOSITIONAL = "Attribute-compositional"
GROUPS: tuple[str, ...] = (ZERO_SHOT, LEARNED_EMBEDDING, LLM_RANKING, LLM_RERANKING, ATTRIBUTE_COMPOSITIONAL)

#: What a method's object side reads, which decides the memories ``frame bench`` runs it on by default:
#: ``"visual"`` (visual embeddings, perhaps captions too: memories with visual embeddings), ``"caption"`` (caption
#: embeddings only, the paper's own caption methods: every memory), ``"text-only"`` (the caption-only variant of a
#: visual method, e.g. ``biencoder-t``: text-only memories only).
INPUT_KINDS: tuple[str, ...] = ("visual", "caption", "text-only")
#: Order within a group of a method the paper's table 3 does not have (after the paper's; ties sort by name).
OURS_ORDER = 100
#: Order within a group of the paper's methods: their position in its table 3.
PAPER_ORDER: dict[str, int] = {name: i for i, name in enumerate(PAPER_MAIN_TABLE)}

_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_.\-]*$")
_SKIP_MODULES = frozenset({"base", "registry", "settings"})


@dataclass(frozen=True)
class MethodSpec:
    """One registered method.

    Attributes:
        name: the registry and CLI name (lower case, e.g. ``"frame-vis"``); also the result-file folder name.
        factory: called with keyword arguments to make an unfitted method (a class or a function).
        group: one of :data:`GROUPS`.
        paper_name: the name the paper's tables use (``"FRAME-Vis"``), or ours for methods beyond the paper.
        description: one line for ``--help`` and reports.
        needs: the scene arrays (:data:`~frame_retrieval.methods.base.ARRAY_NEEDS`) and resources
            (:data:`~frame_retrieval.methods.base.RESOURCE_NEEDS`) the method reads; equal to its instances' needs.
        input_kind: one of :data:`INPUT_KINDS`; ``"visual"`` exactly when ``needs`` holds ``"visual"``.
        order: position within the group (:data:`PAPER_ORDER` for the paper's methods, :data:`OURS_ORDER` else).
    """

    name: str
    factory: Callable[..., Retriever]
    group: str
    paper_name: str
    description: str
    needs: frozenset[str]
    input_kind: str
    order: int = OURS_ORDER

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ValueError(
                f"Method name {self.name!r} is not allowed: use lower-case letters, digits, '-', '_' or '.', "
                "starting with a letter or digit (e.g. 'frame-vis')."
            )
        if self.group not in GROUPS:
            raise ValueError(
                f"Method {self.name!r}: group {self.group!r} is not one of the paper's groups: {', '.join(GROUPS)}."
            )
        if not callable(self.factory):
            raise TypeError(
                f"Method {self.name!r}: factory must be callable (a class or function); "
                f"got {type(self.factory).__name__}."
            )
        unknown = sorted(set(self.needs) - ARRAY_NEEDS - RESOURCE_NEEDS)
        if unknown:
            raise ValueError(
                f"Method {self.name!r}: unknown needs {unknown}; allowed: {sorted(ARRAY_NEEDS | RESOURCE_NEEDS)}."
            )
        if self.input_kind not in INPUT_KINDS:
            raise ValueError(
                f"Method {self.name!r}: input_kind must be one of {', '.join(INPUT_KINDS)}; got {self.input_kind!r}."
            )
        if (self.input_kind == "visual") != ("visual" in self.needs):
            raise ValueError(
                f"Method {self.name!r}: input_kind {self.input_kind!r} does not match its needs {sorted(self.needs)} "
                "(input_kind 'visual' exactly when it needs the 'visual' array)."
            )

    @property
    def sort_key(self) -> tuple[int, int, str]:
        """(group position, order, name): the order of :func:`list_methods` and of the report's tables."""
        return GROUPS.index(self.group), self.order, self.name


_REGISTRY: dict[str, MethodSpec] = {}
_builtins_loaded = False


def register(
    name: str,
    factory: Callable[..., Retriever],
    group: str,
    paper_name: str,
    description: str,
    *,
    needs: frozenset[str],
    input_kind: str,
    order: int | None = None,
    replace: bool = False,
) -> MethodSpec:
    """Register a method under ``name``.

    Args:
        name: lower-case name (letters, digits, ``-``, ``_``, ``.``).
        factory: makes an unfitted method from keyword arguments.
        group: the paper's grouping, one of :data:`GROUPS`.
        paper_name: display name (the paper's where the paper has the method).
        description: one-line description.
        needs: what the method reads (as its instances' ``needs``).
        input_kind: one of :data:`INPUT_KINDS`.
        order: position within the group (default: :data:`PAPER_ORDER`, else :data:`OURS_ORDER`).
        replace: allow re-registering an existing name (otherwise a duplicate is an error).

    Returns:
        The stored :class:`MethodSpec`.
    """
    spec = MethodSpec(name=name, factory=factory, group=group, paper_name=paper_name, description=description,
                      needs=frozenset(needs), input_kind=input_kind,
                      order=PAPER_ORDER.get(name, OURS_ORDER) if order is None else order)
    if name in _REGISTRY and not replace:
        raise ValueError(f"Method {name!r} is already registered; pass replace=True to override it.")
    _REGISTRY[name] = spec
    logger.debug("registered method %s (%s)", name, group)
    return spec


def unregister(name: str) -> None:
    """Remove ``name`` from the registry (for tests and plugins); unknown names are ignored."""
    _REGISTRY.pop(name, None)


def _load_builtins() -> None:
    """Import every module of :mod:`frame_retrieval.methods` once, so that each registers its methods."""
    global _builtins_loaded
    if _builtins_loaded:
        return
    _builtins_loaded = True
    import frame_retrieval.methods as pkg

    for info in pkgutil.iter_modules(pkg.__path__):
        if info.name in _SKIP_MODULES or info.name.startswith("_"):
            continue
        module = f"{pkg.__name__}.{info.name}"
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ImportError(
                f"Could not import method module {module} ({exc}). Method modules must import only numpy at module "
                "level and load optional dependencies inside fit()."
            ) from exc


def _unknown_message(name: str) -> str:
    names = list_methods()
    close = difflib.get_close_matches(name, names, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    available = ", ".join(names) if names else "none registered"
    return f"Unknown method {name!r}.{hint} Available: {available}."


class UnknownMethodError(KeyError):
    """An unknown method name; the message suggests the closest registered name and lists all of them."""

    def __str__(self) -> str:  # KeyError would repr() the message, quoting it
        return str(self.args[0]) if self.args else ""


def get_spec(name: str) -> MethodSpec:
    """The :class:`MethodSpec` of ``name``; :class:`UnknownMethodError` (a KeyError) with a suggestion otherwise."""
    _load_builtins()
    if name not in _REGISTRY:
        raise UnknownMethodError(_unknown_message(name))
    return _REGISTRY[name]


def get_method(name: str, /, **kwargs: Any) -> Retriever:
    """A new, unfitted instance of method ``name``, made by its factory with ``kwargs``."""
    return get_spec(name).factory(**kwargs)


def list_methods(group: str | None = None) -> list[str]:
    """Registered method names in the paper's order: by group (:data:`GROUPS`), then :attr:`MethodSpec.order`,
    then name.

    Args:
        group: only the methods of this group.
    """
    _load_builtins()
    if group is not None and group not in GROUPS:
        raise ValueError(f"Unknown group {group!r}; the groups are: {', '.join(GROUPS)}.")
    specs = sorted(_REGISTRY.values(), key=lambda s: s.sort_key)
    return [s.name for s in specs if group is None or s.group == group]


def all_specs() -> list[MethodSpec]:
    """The specs of :func:`list_methods`, in the same order."""
    return [_REGISTRY[n] for n in list_methods()]


def parse_method_list(text: str) -> list[str]:
    """Split a comma-separated ``--methods`` value and check every name (unknown names fail with a suggestion)."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise ValueError(f"No method names in {text!r}; give a comma-separated list, e.g. 'frame-vis,zs-visual'.")
    for n in names:
        get_spec(n)
    return names


__all__ = [
    "ATTRIBUTE_COMPOSITIONAL",
    "GROUPS",
    "INPUT_KINDS",
    "LEARNED_EMBEDDING",
    "LLM_RANKING",
    "LLM_RERANKING",
    "OURS_ORDER",
    "PAPER_ORDER",
    "ZERO_SHOT",
    "MethodSpec",
    "UnknownMethodError",
    "all_specs",
    "get_method",
    "get_spec",
    "list_methods",
    "parse_method_list",
    "register",
    "unregister",
]
