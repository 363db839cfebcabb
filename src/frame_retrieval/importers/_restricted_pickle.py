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

Allowed callables can still be asked for a lot of memory (``bytearray(10**11)``, an 8 TB ``ndarray``,
``list(range(3 * 10**7))`` in a 74-byte file), so the unpickler (the pure-Python one, whose opcodes can be checked)
checks every call, ``BUILD`` and counted-length opcode against :class:`frame_retrieval.limits.InputLimits` before
anything is allocated, and a gzip stream is decompressed chunk by chunk up to ``max_input_bytes``; a refusal raises
:class:`PickleLimitError` naming the limit and how to raise it.
"""

from __future__ import annotations

import _codecs
import _compat_pickle
import collections
import io
import logging
import operator
import os
import pickle
import struct
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from frame_retrieval.limits import InputLimitError, InputLimits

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


class PickleLimitError(RestrictedUnpicklingError, InputLimitError):
    """The pickle (or its gzip stream) asks for more than an :class:`~frame_retrieval.limits.InputLimits` allows."""


#: Encodings ``_codecs.encode`` may be asked for (protocol-2 pickles store bytes as latin-1 text).
_CODECS_ENCODINGS = frozenset({"latin1", "latin-1", "latin_1", "iso-8859-1", "iso8859-1", "l1", "utf-8", "utf8", "ascii"})
_CONTAINERS = (dict, list, tuple, set, frozenset, collections.OrderedDict, collections.defaultdict, bytes, bytearray)
_SIZED = (range, list, tuple, set, frozenset, dict, str, bytes, bytearray)


def _n_items(shape: Any) -> int | None:
    """The element count of an array shape (an int or a sequence of ints), or None when it is not one."""
    try:
        dims = [operator.index(shape)] if not isinstance(shape, tuple | list) else [operator.index(d) for d in shape]
    except TypeError:
        return None
    n = 1
    for d in dims:
        n *= max(d, 0)
    return n


def _itemsize(dtype: Any) -> int:
    try:
        return int(np.dtype(dtype).itemsize)
    except (TypeError, ValueError):
        return 1


def _has_object(dtype: Any) -> bool:
    try:
        return bool(np.dtype(dtype).hasobject)
    except (TypeError, ValueError):
        return False


class _Budget:
    """What one pickle has asked to allocate so far, against the limits."""

    def __init__(self, limits: InputLimits, size: int) -> None:
        self.limits = limits
        self.size = size  # bytes of the (decompressed) pickle
        self.elements = 0
        self.array_bytes = 0

    def add_elements(self, n: int, what: str) -> None:
        self.elements += n
        if self.elements > self.limits.max_elements:
            raise PickleLimitError(str(self.limits.refuse("max_elements", f"the pickle asks {what} to build a container "
                                                          f"of {n:,} items", self.elements)))

    def add_bytes(self, n: int, what: str) -> None:
        self.array_bytes += n
        if self.array_bytes > self.limits.max_array_bytes:
            raise PickleLimitError(str(self.limits.refuse("max_array_bytes", f"the pickle asks {what}",
                                                          self.array_bytes)))

    def array(self, shape: Any, dtype: Any, what: str) -> None:
        n = _n_items(shape)
        if n is not None:
            self.add_bytes(n * _itemsize(dtype), f"{what} of shape {tuple(shape) if isinstance(shape, list) else shape}")
            if _has_object(dtype):
                self.add_elements(n, what)

    def check_call(self, func: Any, args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
        """Refuse a call an allowed global would make expensive, before it is made."""
        name = getattr(func, "__qualname__", getattr(func, "__name__", repr(func)))
        if func is _MA._reconstruct and len(args) >= 3:
            self.array(args[1], args[2], "numpy to allocate an array")
        elif func is np.ndarray:
            shape = args[0] if args else kwargs.get("shape")
            dtype = args[1] if len(args) > 1 else kwargs.get("dtype", float)
            self.array(shape, dtype, "numpy.ndarray to allocate an array")
        elif func is _frombuffer and len(args) >= 3:
            self.array(args[2], args[1], "numpy to view a buffer as an array")
        elif func is _codecs.encode:
            enc = args[1] if len(args) > 1 else kwargs.get("encoding", "utf-8")
            if not isinstance(enc, str) or enc.lower() not in _CODECS_ENCODINGS:
                raise RestrictedUnpicklingError(
                    f"refusing _codecs.encode(..., {enc!r}): only text encodings ({', '.join(sorted(_CODECS_ENCODINGS))}) "
                    "are used by genuine data pickles"
                )
        elif func in _CONTAINERS:
            for a in (*args, *kwargs.values()):
                if func in (bytes, bytearray) and isinstance(a, int) and not isinstance(a, bool):
                    self.add_bytes(max(a, 0), f"builtins.{name} for a {a:,}-byte buffer")
                elif isinstance(a, _SIZED):
                    self.add_elements(len(a), f"{getattr(func, '__module__', 'builtins')}.{name}")

    def check_build(self, inst: Any, state: Any) -> None:
        """Refuse an ``ndarray.__setstate__`` whose shape asks for more than the limits allow."""
        if isinstance(inst, np.ndarray) and isinstance(state, tuple) and len(state) in (4, 5):
            shape, dtype = (state[1], state[2]) if len(state) == 5 else (state[0], state[1])
            self.array(shape, dtype, "numpy to fill an array")

    def check_length(self, n: int, opcode: str) -> None:
        """A counted-length opcode may not claim more bytes than the pickle has."""
        if n > self.size:
            raise RestrictedUnpicklingError(
                f"not a readable pickle: {opcode} claims {n:,} bytes but the whole pickle has {self.size:,} "
                "(a truncated or forged file)"
            )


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


#: The pure-Python unpickler (its opcode table can be changed, the C one's cannot); typed as Any on purpose.
_PyUnpickler: Any = pickle._Unpickler


class RestrictedUnpickler(_PyUnpickler):
    """A pure-Python :class:`pickle.Unpickler` whose ``find_class`` only resolves :data:`ALLOWED_GLOBALS`.

    Every call of an allowed global (``REDUCE``, ``NEWOBJ``, ``INST``/``OBJ``), every ``BUILD`` of an array and every
    counted-length opcode is checked against ``limits`` (see :class:`_Budget`) before it runs.

    Args:
        file: a binary file object positioned at the pickle.
        placeholders: module names (``"omegaconf"`` covers ``omegaconf.dictconfig`` too) whose globals become
            :class:`Placeholder` subclasses instead of being refused.
        limits: element and array-size limits (default: :meth:`InputLimits.from_env`).
        size: bytes of the pickle (a counted-length opcode may not claim more); default: unknown (no such check).
    """

    dispatch: ClassVar[dict[int, Callable[..., None]]] = dict(_PyUnpickler.dispatch)

    def __init__(
        self, file: Any, placeholders: Iterable[str] = (), limits: InputLimits | None = None, size: int | None = None
    ) -> None:
        super().__init__(file)
        self._placeholder_modules = tuple(placeholders)
        #: ``"<module>.<name>"`` -> how many times it was replaced by a placeholder.
        self.placeholders_used: collections.Counter[str] = collections.Counter()
        self._placeholder_classes: dict[str, type[Placeholder]] = {}
        self.budget = _Budget(limits or InputLimits.from_env(), size if size is not None else 2**63)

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

    # --- checked opcodes (the pure-Python Unpickler dispatches on the opcode byte) -----------------------------
    def _call(self, func: Callable[..., Any], args: Any, kwargs: Any = None) -> Any:
        kwargs = dict(kwargs or {})
        self.budget.check_call(func, tuple(args), kwargs)
        return func(*args, **kwargs)

    def load_reduce(self) -> None:
        args = self.stack.pop()
        self.stack[-1] = self._call(self.stack[-1], args)

    def load_newobj(self) -> None:
        args = self.stack.pop()
        cls = self.stack.pop()
        self.budget.check_call(cls, tuple(args), {})
        self.append(cls.__new__(cls, *args))

    def load_newobj_ex(self) -> None:
        kwargs = self.stack.pop()
        args = self.stack.pop()
        cls = self.stack.pop()
        self.budget.check_call(cls, tuple(args), dict(kwargs))
        self.append(cls.__new__(cls, *args, **kwargs))

    def _instantiate(self, klass: Any, args: Any) -> None:
        self.budget.check_call(klass, tuple(args), {})
        super()._instantiate(klass, args)

    def load_build(self) -> None:
        state = self.stack[-1]
        inst = self.stack[-2]
        self.budget.check_build(inst, state)
        super().load_build()

    def _counted(self, fmt: str, opcode: str) -> int:
        (n,) = struct.unpack(fmt, self.read(struct.calcsize(fmt)))
        self.budget.check_length(n, opcode)
        return int(n)

    def load_bytearray8(self) -> None:
        n = self._counted("<Q", "BYTEARRAY8")
        self.budget.add_bytes(n, "a BYTEARRAY8 opcode")
        b = bytearray(n)
        self.readinto(b)
        self.append(b)

    def load_binbytes8(self) -> None:
        self.append(self.read(self._counted("<Q", "BINBYTES8")))

    def load_binunicode8(self) -> None:
        self.append(str(self.read(self._counted("<Q", "BINUNICODE8")), "utf-8", "surrogatepass"))

    def load_binbytes(self) -> None:
        self.append(self.read(self._counted("<I", "BINBYTES")))

    def load_binunicode(self) -> None:
        self.append(str(self.read(self._counted("<I", "BINUNICODE")), "utf-8", "surrogatepass"))

    def load_frame(self) -> None:
        self._unframer.load_frame(self._counted("<Q", "FRAME"))

    dispatch[pickle.REDUCE[0]] = load_reduce
    dispatch[pickle.NEWOBJ[0]] = load_newobj
    dispatch[pickle.NEWOBJ_EX[0]] = load_newobj_ex
    dispatch[pickle.BUILD[0]] = load_build
    dispatch[pickle.BYTEARRAY8[0]] = load_bytearray8
    dispatch[pickle.BINBYTES8[0]] = load_binbytes8
    dispatch[pickle.BINUNICODE8[0]] = load_binunicode8
    dispatch[pickle.BINBYTES[0]] = load_binbytes
    dispatch[pickle.BINUNICODE[0]] = load_binunicode
    dispatch[pickle.FRAME[0]] = load_frame


def read_limited(path: str | os.PathLike[str], limits: InputLimits | None = None) -> bytes:
    """The bytes of ``path``, gunzipped when it starts with the gzip magic, refused beyond ``max_input_bytes``.

    A gzip stream is inflated chunk by chunk and refused as soon as it passes the limit, so a small file that
    expands to gigabytes costs no more than the limit; a plain file is refused by its size before it is read.

    Raises:
        PickleLimitError: more than ``limits.max_input_bytes`` bytes (after decompression).
        RestrictedUnpicklingError: a corrupt or truncated gzip stream.
        OSError: the file cannot be read.
    """
    p = Path(path)
    with open(p, "rb") as fh:
        return _read_stream(fh, "the file", os.fstat(fh.fileno()).st_size, limits or InputLimits.from_env())


def _read_stream(fh: Any, name: str, size: int, limits: InputLimits) -> bytes:
    cap = limits.max_input_bytes
    head = fh.read(2)
    fh.seek(0)
    if head != _GZIP_MAGIC:
        if size > cap:
            raise PickleLimitError(str(limits.refuse("max_input_bytes", f"{name} is too large", size)))
        return bytes(fh.read())
    out = bytearray()
    d = zlib.decompressobj(16 + zlib.MAX_WBITS)
    pending = b""
    while True:
        chunk = d.unconsumed_tail or pending or fh.read(1 << 20)
        pending = b""
        if not chunk:
            if not d.eof:
                raise RestrictedUnpicklingError("not a readable gzip stream (it ends early); the file may be truncated")
            break
        try:
            out += d.decompress(chunk, cap + 1 - len(out))  # never more than one byte past the limit
        except zlib.error as exc:
            raise RestrictedUnpicklingError(f"not a readable gzip stream ({exc}); the file may be corrupt") from None
        if len(out) > cap:
            raise PickleLimitError(str(limits.refuse(
                "max_input_bytes", f"{name} expands to more than {cap:,} bytes when decompressed", len(out))))
        if d.eof:  # another gzip member may follow (gzip files can be concatenated); other trailing bytes end it
            rest = d.unused_data or fh.read(1 << 20)
            if rest[:2] != _GZIP_MAGIC:
                break
            d, pending = zlib.decompressobj(16 + zlib.MAX_WBITS), rest
    return bytes(out)


def _unpickle(
    data: bytes, placeholders: Iterable[str], limits: InputLimits | None = None
) -> tuple[Any, collections.Counter[str]]:
    """Unpickle ``data`` (already read within ``max_input_bytes``; gunzipped here when it is gzip)."""
    limits = limits or InputLimits.from_env()
    if data[:2] == _GZIP_MAGIC:
        data = _read_stream(io.BytesIO(data), "the gzip stream", len(data), limits)
    unpickler = RestrictedUnpickler(io.BytesIO(data), placeholders=placeholders, limits=limits, size=len(data))
    try:
        obj = unpickler.load()
    except RestrictedUnpicklingError:
        raise
    except MemoryError:  # a last resort: every allocation an allowed global can be asked for is checked first
        raise RestrictedUnpicklingError(
            "the pickle asks for more memory than this machine has; it is not a plain data file"
        ) from None
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError,
            struct.error, OverflowError, RecursionError) as exc:
        raise RestrictedUnpicklingError(f"not a readable pickle ({type(exc).__name__}: {exc})") from exc
    if unpickler.placeholders_used:
        logger.info("placeholders used for %s", dict(unpickler.placeholders_used))
    return obj, unpickler.placeholders_used


def loads(data: bytes, *, placeholders: Iterable[str] = (), limits: InputLimits | None = None) -> Any:
    """Unpickle ``data`` (gzip-compressed or not) with :class:`RestrictedUnpickler` within ``limits``.

    Raises:
        RestrictedUnpicklingError: a forbidden global, or bytes that are not a pickle.
        PickleLimitError: the data asks for more than ``limits`` allow (default :meth:`InputLimits.from_env`).
    """
    return _unpickle(data, placeholders, limits)[0]


def load_with_placeholders(
    path: str | os.PathLike[str], placeholders: Iterable[str], limits: InputLimits | None = None
) -> tuple[Any, collections.Counter[str]]:
    """Like :func:`load`, also returning ``"<module>.<name>"`` -> how often it became a :class:`Placeholder`."""
    p = Path(path)
    if p.is_dir():
        raise FileNotFoundError(f"Pickle file {p} is a folder; pass the path of a pcd_saves/full_pcd_*.pkl.gz file.")
    if not p.is_file():
        raise FileNotFoundError(f"Pickle file {p} does not exist; pass the path of a pcd_saves/full_pcd_*.pkl.gz file.")
    limits = limits or InputLimits.from_env()
    try:
        return _unpickle(read_limited(p, limits), placeholders, limits)
    except RestrictedUnpicklingError as exc:
        raise type(exc)(f"{p}: {exc}") from None


def load(
    path: str | os.PathLike[str], *, placeholders: Iterable[str] = (), limits: InputLimits | None = None
) -> Any:
    """Read a ``.pkl`` or ``.pkl.gz`` file with :class:`RestrictedUnpickler` (gzip is detected by its magic bytes).

    Args:
        path: the pickle file.
        placeholders: modules whose globals become inert :class:`Placeholder` s instead of an error
            (default: none, so every global outside :data:`ALLOWED_GLOBALS` is refused).

        limits: size limits (default :meth:`InputLimits.from_env`, i.e. the ``FRAME_MAX_*`` variables).

    Raises:
        FileNotFoundError: no such file.
        RestrictedUnpicklingError: a forbidden global (the message names it), or not a pickle; the message
            starts with the path.
        PickleLimitError: the file asks for more than ``limits`` allow (a subclass of the above).
    """
    return load_with_placeholders(path, placeholders, limits)[0]


__all__ = [
    "ALLOWED_GLOBALS",
    "CONCEPTGRAPHS_PLACEHOLDERS",
    "PickleLimitError",
    "Placeholder",
    "RestrictedUnpickler",
    "RestrictedUnpicklingError",
    "load",
    "load_with_placeholders",
    "loads",
    "read_limited",
]
