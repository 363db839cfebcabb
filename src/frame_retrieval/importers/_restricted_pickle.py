"""A restricted unpickler for third-party pickles (ConceptGraphs ``pcd_saves/*.pkl.gz``): data only, no code.

Plain :func:`pickle.load` runs whatever the file asks for (``os.system``, ``builtins.eval``, ...). This module
resolves only an allow-list of globals that rebuild plain data:

- numpy arrays, dtypes and scalars (``numpy.core.multiarray._reconstruct`` / ``numpy._core.multiarray._reconstruct``,
  ``numpy.ndarray``, ``numpy.dtype``, ``numpy.core.multiarray.scalar`` / ``numpy._core.multiarray.scalar``, and
  ``numpy(._)core.numeric._frombuffer`` for protocol-5 pickles);
- builtin containers and scalars (``dict``, ``list``, ``tuple``, ``set``, ``frozenset``, ``str``, ``bytes``,
  ``bytearray``, ``int``, ``float``, ``complex``, ``bool``, ``slice``, ``range``), ``collections.OrderedDict``,
  ``collections.defaultdict`` and ``_codecs.encode`` (how protocol-2 pickles store bytes).

Every other global raises :class:`RestrictedUnpicklingError` (``refusing to load <module>.<name>: ...``) unless its
module is listed in ``placeholders``: then it becomes :class:`Placeholder`, an inert class that records the
arguments and state it is given and runs no code. The ConceptGraphs importer uses this for the run configuration
ConceptGraphs saves beside the objects (an ``omegaconf`` ``DictConfig`` holding ``pathlib`` paths, or an
``argparse.Namespace``), which it never reads. Nothing here ever imports a module named by the file: the allowed callables are looked up in a fixed table.
"""

from __future__ import annotations

import _codecs
import _compat_pickle
import collections
import gzip
import io
import logging
import os
import pickle
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

_GZIP_MAGIC = b"\x1f\x8b"


def _numpy_core_multiarray() -> Any:
    """numpy's ``multiarray`` module without touching the deprecated ``numpy.core`` alias on numpy 2."""
    try:
        from numpy._core import multiarray  # numpy >= 2

        return multiarray
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core import multiarray  # type: ignore[no-redef]

        return multiarray


_MA = _numpy_core_multiarray()
try:  # numpy >= 2
    from numpy._core import numeric as _numeric
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core import numeric as _numeric  # type: ignore[no-redef]
_frombuffer = _numeric.__dict__["_frombuffer"]

#: (module, name) -> the object it resolves to. Nothing outside this table is ever returned as a real object.
ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy.core.multiarray", "_reconstruct"): _MA._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _MA._reconstruct,
    ("numpy.core.multiarray", "scalar"): _MA.scalar,
    ("numpy._core.multiarray", "scalar"): _MA.scalar,
    ("numpy.core.numeric", "_frombuffer"): _frombuffer,  # protocol-5 arrays
    ("numpy._core.numeric", "_frombuffer"): _frombuffer,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("collections", "defaultdict"): collections.defaultdict,
    ("_codecs", "encode"): _codecs.encode,
    **{
        ("builtins", t.__name__): t
        for t in (dict, list, tuple, set, frozenset, str, bytes, bytearray, int, float, complex, bool, slice, range)
    },
}

#: Modules whose globals the ConceptGraphs importer accepts as :class:`Placeholder` s (the saved run config).
CONCEPTGRAPHS_PLACEHOLDERS: tuple[str, ...] = ("omegaconf", "pathlib", "typing", "argparse")


class RestrictedUnpicklingError(pickle.UnpicklingError):
    """The pickle names a global outside the allow-list (or is not a readable pickle)."""


class Placeholder:
    """An inert stand-in for an allowed-but-unused global (e.g. ``omegaconf.dictconfig.DictConfig``).

    Calling it, ``__new__``/``NEWOBJ`` and ``BUILD`` only record what they are given; no code of the original
    class runs. ``qualname`` is ``"<module>.<name>"`` of the global it replaces.
    """

    qualname: str = "?"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.kwargs = kwargs
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state

    def __repr__(self) -> str:
        return f"<Placeholder {self.qualname}>"


def _in_modules(module: str, modules: Iterable[str]) -> bool:
    return any(module == m or module.startswith(m + ".") for m in modules)


class RestrictedUnpickler(pickle.Unpickler):
    """A :class:`pickle.Unpickler` whose ``find_class`` only resolves :data:`ALLOWED_GLOBALS`.

    Args:
        file: a binary file object positioned at the pickle.
        placeholders: module names (``"omegaconf"`` covers ``omegaconf.dictconfig`` too) whose globals become
            :class:`Placeholder` subclasses instead of being refused.
    """

    def __init__(self, file: Any, placeholders: Iterable[str] = ()) -> None:
        super().__init__(file)
        self._placeholder_modules = tuple(placeholders)
        #: ``"<module>.<name>"`` -> how many times it was replaced by a placeholder.
        self.placeholders_used: collections.Counter[str] = collections.Counter()
        self._placeholder_classes: dict[str, type[Placeholder]] = {}

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 names in protocol 0-2 pickles (``__builtin__.set``): renamed only, then checked like any other.
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        elif module in _compat_pickle.IMPORT_MAPPING:
            module = _compat_pickle.IMPORT_MAPPING[module]
        key = (module, name)
        if key in ALLOWED_GLOBALS:
            return ALLOWED_GLOBALS[key]
        qual = f"{module}.{name}"
        if _in_modules(module, self._placeholder_modules):
            self.placeholders_used[qual] += 1
            cls = self._placeholder_classes.get(qual)
            if cls is None:
                cls = type(f"Placeholder[{qual}]", (Placeholder,), {"qualname": qual})
                self._placeholder_classes[qual] = cls
            return cls
        allowed = ", ".join(sorted(f"{m}.{n}" for m, n in ALLOWED_GLOBALS))
        raise RestrictedUnpicklingError(
            f"refusing to load {qual}: only plain data (numpy arrays/scalars and builtin containers) may be "
            f"unpickled here, and this file asks for a global outside the allow-list ({allowed}). A file that "
            "references code such as os.system or builtins.eval may be malicious; do not open it with plain "
            "pickle. If it is a genuine ConceptGraphs file, re-save its objects with numpy arrays only (e.g. "
            "torch tensors converted with .cpu().numpy())."
        )


def _unpickle(data: bytes, placeholders: Iterable[str]) -> tuple[Any, collections.Counter[str]]:
    if data[:2] == _GZIP_MAGIC:
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError) as exc:
            raise RestrictedUnpicklingError(f"not a readable gzip stream ({exc}); the file may be truncated") from exc
    unpickler = RestrictedUnpickler(io.BytesIO(data), placeholders=placeholders)
    try:
        obj = unpickler.load()
    except RestrictedUnpicklingError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
        raise RestrictedUnpicklingError(f"not a readable pickle ({type(exc).__name__}: {exc})") from exc
    if unpickler.placeholders_used:
        logger.info("placeholders used for %s", dict(unpickler.placeholders_used))
    return obj, unpickler.placeholders_used


def loads(data: bytes, *, placeholders: Iterable[str] = ()) -> Any:
    """Unpickle ``data`` (gzip-compressed or not) with :class:`RestrictedUnpickler`.

    Raises:
        RestrictedUnpicklingError: a forbidden global, or bytes that are not a pickle.
    """
    return _unpickle(data, placeholders)[0]


def load_with_placeholders(
    path: str | os.PathLike[str], placeholders: Iterable[str]
) -> tuple[Any, collections.Counter[str]]:
    """Like :func:`load`, also returning ``"<module>.<name>"`` -> how often it became a :class:`Placeholder`."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"Pickle file {p} does not exist; pass the path of a pcd_saves/full_pcd_*.pkl.gz file.")
    try:
        return _unpickle(p.read_bytes(), placeholders)
    except RestrictedUnpicklingError as exc:
        raise RestrictedUnpicklingError(f"{p}: {exc}") from None


def load(path: str | os.PathLike[str], *, placeholders: Iterable[str] = ()) -> Any:
    """Read a ``.pkl`` or ``.pkl.gz`` file with :class:`RestrictedUnpickler` (gzip is detected by its magic bytes).

    Args:
        path: the pickle file.
        placeholders: modules whose globals become inert :class:`Placeholder` s instead of an error
            (default: none, so every global outside :data:`ALLOWED_GLOBALS` is refused).

    Raises:
        FileNotFoundError: no such file.
        RestrictedUnpicklingError: a forbidden global (the message names it), or not a pickle; the message
            starts with the path.
    """
    return load_with_placeholders(path, placeholders)[0]


__all__ = [
    "ALLOWED_GLOBALS",
    "CONCEPTGRAPHS_PLACEHOLDERS",
    "Placeholder",
    "RestrictedUnpickler",
    "RestrictedUnpicklingError",
    "load",
    "load_with_placeholders",
    "loads",
]
