"""A trained set of attribute probes: stacked weights, numpy inference, safetensors + JSON manifest on disk.

The probes of ``A`` attributes are stored stacked (appendix A: input -> 256 -> 128 -> 1, ReLU; dropout only at
training time):

- ``W1`` ``[A, d, h1]``, ``b1`` ``[A, h1]``
- ``W2`` ``[A, h1, h2]``, ``b2`` ``[A, h2]``
- ``W3`` ``[A, h2, 1]``, ``b3`` ``[A, 1]``

Inference (:meth:`ProbeSet.predict`) is pure numpy: no torch import on the query path.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval._io import atomic_write_text
from frame_retrieval.probes.config import ProbeConfig
from frame_retrieval.probes.inputs import check_input_kind
from frame_retrieval.vocab import ATTRIBUTE_INDEX, ATTRIBUTES

logger = logging.getLogger(__name__)

WEIGHTS_FILE = "probes.safetensors"
MANIFEST_FILE = "manifest.json"
REPORT_FILE = "report.json"
FORMAT_VERSION = 1
_PARAM_NAMES = ("W1", "b1", "W2", "b2", "W3", "b3")


class ProbeFormatError(ValueError):
    """A probe directory's file is unreadable or breaks the format; the message names file, field and fix."""


#: Manifest field -> (check, what it must be). ``hash``, ``attributes``, ``input_kind``, ``input_dim`` and ``config``
#: are required; the rest default to empty values when absent (older manifests).
_MANIFEST_TYPES: dict[str, tuple[Any, str]] = {
    "attributes": (lambda v: isinstance(v, list) and all(isinstance(a, str) for a in v), "a list of attribute names"),
    "input_kind": (lambda v: isinstance(v, str), "a string ('vis', 'vt' or 't')"),
    "input_dim": (lambda v: isinstance(v, int) and not isinstance(v, bool) and v > 0, "a positive integer"),
    "config": (lambda v: isinstance(v, dict), "a JSON object (the training configuration)"),
    "hash": (lambda v: isinstance(v, str), "a sha256 hex string"),
    "vocabulary": (lambda v: isinstance(v, list), "a list of attribute names"),
    "hidden": (lambda v: isinstance(v, list), "a list of two layer widths"),
    "encoders": (lambda v: isinstance(v, dict) and all(isinstance(x, str) for x in v.values()),
                 "a JSON object name -> encoder id"),
    "data_hash": (lambda v: isinstance(v, str), "a string"),
    "counts": (lambda v: isinstance(v, dict) and all(
        isinstance(c, dict) and all(isinstance(n, int) and not isinstance(n, bool) for n in c.values())
        for c in v.values()), 'a JSON object attribute -> {"n_pos": int, "n_neg": int}'),
    "skipped": (lambda v: isinstance(v, dict) and all(isinstance(x, str) for x in v.values()),
                "a JSON object attribute -> reason"),
    "extra": (lambda v: isinstance(v, dict), "a JSON object"),
}
_MANIFEST_DEFAULTS: dict[str, Any] = {"counts": {}, "skipped": {}, "encoders": {}, "data_hash": "", "extra": {}}


def _read_file(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except IsADirectoryError:
        raise ProbeFormatError(f"{path}: the {what} is a folder, not a file. Fix: restore the file or retrain.") from None
    except OSError as e:
        raise ProbeFormatError(f"{path}: the {what} cannot be read ({e.strerror or e}). Fix: check the file.") from None


def _parse_json_file(path: Path, what: str) -> Any:
    from frame_retrieval.limits import InputLimitError, check_json_depth, describe_unicode_error

    raw = _read_file(path, what)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProbeFormatError(
            f"{path}: the {what} is not UTF-8 text ({describe_unicode_error(e)}); it is corrupt. "
            "Fix: restore it, or retrain with `frame probes train`."
        ) from None
    try:
        check_json_depth(text, f"{path}: the {what}", cli=False)
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ProbeFormatError(
            f"{path}: the {what} is not valid JSON ({e.msg} at line {e.lineno} column {e.colno}). "
            "Fix: restore it, or retrain with `frame probes train`."
        ) from None
    except (InputLimitError, RecursionError) as e:
        raise ProbeFormatError(f"{e} Fix: restore the file, or retrain.") from None


def _read_manifest(mpath: Path) -> dict[str, Any]:
    """The validated manifest (absent optional fields filled with their empty defaults)."""
    m = _parse_json_file(mpath, "probe manifest")
    if not isinstance(m, dict) or m.get("format") != "frame-probes":
        raise ProbeFormatError(f"{mpath} is not a frame probe manifest (missing 'format': 'frame-probes').")
    if m.get("format_version") != FORMAT_VERSION:
        raise ProbeFormatError(
            f"{mpath}: unsupported format_version {m.get('format_version')!r}; this code reads {FORMAT_VERSION}."
        )
    required = ("attributes", "input_kind", "input_dim", "config", "hash")
    missing = [k for k in required if k not in m]
    if missing:
        raise ProbeFormatError(f"{mpath} lacks field(s) {missing}. Fix: restore the file or retrain.")
    for key, (ok, what) in _MANIFEST_TYPES.items():
        if key in m and not ok(m[key]):
            raise ProbeFormatError(
                f"{mpath}: field {key!r} must be {what}; got {type(m[key]).__name__} {str(m[key])[:60]!r}. "
                "Fix: restore the file or retrain with `frame probes train`."
            )
    if list(m.get("vocabulary", [])) != list(ATTRIBUTES):
        raise ProbeFormatError(f"{mpath}: the probes were trained on a different attribute vocabulary than this code's.")
    return {**_MANIFEST_DEFAULTS, **m}


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """Numerically stable logistic function, float32."""
    out = np.empty_like(x, dtype=np.float32)
    pos = x >= 0
    out[pos] = 1.0 / (1.0 + np.exp(-x[pos]))
    ex = np.exp(x[~pos])
    out[~pos] = ex / (1.0 + ex)
    return out


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (see :mod:`frame_retrieval._io`)."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


@dataclass
class ProbeSet:
    """Trained probes for ``A`` attributes over one input kind.

    Attributes:
        attributes: the probed attributes, in column order of :meth:`predict`.
        input_kind: ``"vis"``, ``"vt"`` or ``"t"`` (see :mod:`frame_retrieval.probes.inputs`).
        params: ``W1`` ``[A, d, h1]``, ``b1`` ``[A, h1]``, ``W2`` ``[A, h1, h2]``, ``b2`` ``[A, h2]``,
            ``W3`` ``[A, h2, 1]``, ``b3`` ``[A, 1]`` (float32).
        config: the training configuration.
        counts: attribute -> ``{"n_pos": N+, "n_neg": N-}`` over the training objects (unknown labels excluded).
        skipped: attributes without a probe -> reason (e.g. fewer than 30 positives).
        encoders: encoder ids of the input arrays (e.g. ``{"visual": ..., "text": ...}``).
        data_hash: sha256 of the training inputs and labels.
        extra: free-form JSON-serialisable provenance (protocol dir, scenes, ...).
    """

    attributes: list[str]
    input_kind: str
    params: dict[str, np.ndarray]
    config: ProbeConfig = field(default_factory=ProbeConfig)
    counts: dict[str, dict[str, int]] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    encoders: dict[str, str] = field(default_factory=dict)
    data_hash: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_input_kind(self.input_kind)
        for a in self.attributes:
            if a not in ATTRIBUTE_INDEX:
                raise ValueError(f"ProbeSet attribute {a!r} is not in the vocabulary (see frame_retrieval.vocab).")
        if len(set(self.attributes)) != len(self.attributes):
            raise ValueError("ProbeSet attributes must be unique.")
        missing = [k for k in _PARAM_NAMES if k not in self.params]
        if missing:
            raise ValueError(f"ProbeSet params miss {missing}; expected {list(_PARAM_NAMES)}.")
        self.params = {k: np.ascontiguousarray(self.params[k], dtype=np.float32) for k in _PARAM_NAMES}
        n_a = len(self.attributes)
        w1, w2, w3 = self.params["W1"], self.params["W2"], self.params["W3"]
        if w1.ndim != 3 or w1.shape[0] != n_a:
            raise ValueError(f"W1 must be [A={n_a}, d, h1]; got shape {w1.shape}.")
        if w2.ndim != 3 or w3.ndim != 3:
            raise ValueError(f"W2 and W3 must be 3-d ([A, h1, h2] and [A, h2, 1]); got {w2.shape} and {w3.shape}.")
        h1, h2 = w1.shape[2], w2.shape[2]
        expected = {"b1": (n_a, h1), "W2": (n_a, h1, h2), "b2": (n_a, h2), "W3": (n_a, h2, 1), "b3": (n_a, 1)}
        for k, shp in expected.items():
            if self.params[k].shape != shp:
                raise ValueError(f"Probe parameter {k} must have shape {shp}; got {self.params[k].shape}.")
        self._column = {att: i for i, att in enumerate(self.attributes)}
        self._hash: str | None = None
        self._w1_dah: np.ndarray | None = None  # W1 as [d, A, h1], built once for one-GEMM layer 1

    # ------------------------------------------------------------------ properties
    @property
    def input_dim(self) -> int:
        """Input dimension ``d``."""
        return int(self.params["W1"].shape[1])

    @property
    def n_attributes(self) -> int:
        return len(self.attributes)

    def column(self, attribute: str) -> int:
        """Column of ``attribute`` in :meth:`predict`; KeyError when it has no probe."""
        if attribute not in self._column:
            raise KeyError(f"No probe for attribute {attribute!r} (probed: {len(self.attributes)} attributes).")
        return self._column[attribute]

    def manifest(self) -> dict[str, Any]:
        """The JSON manifest (without the hash)."""
        return {
            "format": "frame-probes",
            "format_version": FORMAT_VERSION,
            "vocabulary": list(ATTRIBUTES),
            "attributes": list(self.attributes),
            "input_kind": self.input_kind,
            "input_dim": self.input_dim,
            "hidden": [int(self.params["W1"].shape[2]), int(self.params["W2"].shape[2])],
            "encoders": dict(self.encoders),
            "config": self.config.to_dict(),
            "data_hash": self.data_hash,
            "counts": {a: dict(self.counts.get(a, {})) for a in self.attributes},
            "skipped": dict(self.skipped),
            "extra": self.extra,
        }

    @property
    def hash(self) -> str:
        """sha256 (hex) over the weights (name, shape, bytes) and the canonical manifest."""
        if self._hash is None:
            h = hashlib.sha256()
            h.update(json.dumps(self.manifest(), sort_keys=True, separators=(",", ":")).encode())
            for k in _PARAM_NAMES:
                arr = self.params[k]
                h.update(f"{k}:{arr.dtype.str}:{arr.shape}".encode())
                h.update(arr.tobytes())
            self._hash = h.hexdigest()
        return self._hash

    # ------------------------------------------------------------------ inference
    def subset(self, attributes: Sequence[str]) -> ProbeSet:
        """A ProbeSet with only ``attributes`` (in the given order); used for lazy evaluation."""
        idx = [self.column(a) for a in attributes]
        params = {k: v[idx] for k, v in self.params.items()}
        return ProbeSet(
            attributes=list(attributes),
            input_kind=self.input_kind,
            params=params,
            config=self.config,
            counts={a: self.counts[a] for a in attributes if a in self.counts},
            encoders=self.encoders,
            data_hash=self.data_hash,
            extra=self.extra,
        )

    def logits(self, X: np.ndarray, attributes: Sequence[str] | None = None) -> np.ndarray:
        """Probe logits ``[n, k]`` for inputs ``X`` ``[n, d]`` (``k`` = len(attributes) or all probes)."""
        X = np.asarray(X, dtype=np.float32)
        if X.ndim != 2 or X.shape[1] != self.input_dim:
            raise ValueError(
                f"Probe input must be [n, {self.input_dim}] ({self.input_kind!r}); got shape {X.shape}. "
                f"Check that the memory's arrays match the probes' input kind and encoder."
            )
        p = self.params
        if self._w1_dah is None:
            self._w1_dah = np.ascontiguousarray(p["W1"].transpose(1, 0, 2))
        if attributes is None:
            b1, w2, b2, w3, b3 = (p[k] for k in _PARAM_NAMES[1:])
            w1_dah = self._w1_dah
        else:
            idx = np.array([self.column(a) for a in attributes], dtype=np.int64)
            b1, w2, b2, w3, b3 = (p[k][idx] for k in _PARAM_NAMES[1:])
            w1_dah = self._w1_dah[:, idx, :]
        d, k, h1 = w1_dah.shape
        n = X.shape[0]
        if n == 0 or k == 0:
            return np.zeros((n, k), dtype=np.float32)
        # layer 1 as one GEMM: [n, d] @ [d, k*h1]
        w1cat = w1_dah.reshape(d, k * h1)
        h = (X @ w1cat).reshape(n, k, h1).transpose(1, 0, 2) + b1[:, None, :]  # [k, n, h1]
        np.maximum(h, 0.0, out=h)
        h = np.matmul(h, w2) + b2[:, None, :]  # [k, n, h2]
        np.maximum(h, 0.0, out=h)
        z = np.matmul(h, w3)[:, :, 0] + b3  # [k, n]
        return np.ascontiguousarray(z.T, dtype=np.float32)

    def predict(self, X: np.ndarray, attributes: Sequence[str] | None = None) -> np.ndarray:
        """Sigmoid scores ``s_a(o)`` ``[n, k]`` float32 in [0, 1], pure numpy.

        Args:
            X: ``[n, input_dim]`` probe inputs (see :func:`frame_retrieval.probes.inputs.build_inputs`).
            attributes: evaluate only these probes (lazy mode), in this column order; default all.
        """
        return _sigmoid(self.logits(X, attributes))

    # ------------------------------------------------------------------ persistence
    def half_precision(self) -> ProbeSet:
        """A copy whose weights are rounded to float16 (still held as float32): what :meth:`save` with
        ``half=True`` stores, so its :attr:`hash` is the hash the saved files carry."""
        with np.errstate(over="ignore"):  # an overflow becomes inf, which save(half=True) refuses
            params = {k: self.params[k].astype(np.float16).astype(np.float32) for k in _PARAM_NAMES}
        return ProbeSet(
            attributes=list(self.attributes), input_kind=self.input_kind, params=params,
            config=self.config, counts=dict(self.counts), skipped=dict(self.skipped), encoders=dict(self.encoders),
            data_hash=self.data_hash, extra={**self.extra, "stored_dtype": "float16"},
        )

    def save(self, directory: str | os.PathLike[str], half: bool = False) -> Path:
        """Write ``probes.safetensors`` and ``manifest.json`` into ``directory`` (atomically); returns the dir.

        ``half=True`` stores the weights as float16 (half the bytes; the files then hold :meth:`half_precision`,
        whose weights :meth:`load` returns as float32).
        """
        if half:
            rounded = self.half_precision()
            if not all(np.isfinite(rounded.params[k]).all() for k in _PARAM_NAMES):
                raise ProbeFormatError("Refusing to save probes as float16: some weights overflow float16 (|w| > "
                                       "65504). Fix: save them as float32 (half=False); nothing was written.")
            return rounded._write(directory, np.float16)
        return self._write(directory, np.float32)

    def _write(self, directory: str | os.PathLike[str], dtype: Any) -> Path:
        from safetensors.numpy import save_file

        bad = [k for k in _PARAM_NAMES if not np.isfinite(self.params[k]).all()]
        if bad:
            raise ProbeFormatError(
                f"Refusing to save probes with NaN/inf weights in {bad} (training diverged?). Fix: retrain, e.g. with "
                "a lower learning rate; nothing was written."
            )
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        from frame_retrieval._io import new_file_mode, temp_file_for

        mode = new_file_mode(out / WEIGHTS_FILE)  # from the umask, as open() would
        fd, tmp = temp_file_for(out / WEIGHTS_FILE)
        os.close(fd)
        try:
            tensors = {k: np.ascontiguousarray(v.astype(dtype)) for k, v in self.params.items()}
            save_file(tensors, tmp, metadata={"format": "frame-probes", "hash": self.hash})
            os.chmod(tmp, mode)  # save_file writes a fresh 0600 file
            os.replace(tmp, out / WEIGHTS_FILE)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        manifest = self.manifest()
        manifest["hash"] = self.hash
        write_json_atomic(out / MANIFEST_FILE, manifest)
        logger.info("saved %d probes (%s, d=%d) to %s", self.n_attributes, self.input_kind, self.input_dim, out)
        return out

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> ProbeSet:
        """Load a probe set written by :meth:`save`, validating every file and field.

        Raises:
            FileNotFoundError: the folder or one of its two files is missing.
            ProbeFormatError: a file is unreadable (a folder, not UTF-8, not JSON, not safetensors, truncated), a
                manifest field has the wrong type, a weight is NaN/inf, or the files do not match their hash; the
                message names the file, the field and the fix.
        """
        from safetensors.numpy import load as load_bytes

        d = Path(directory)
        if d.exists() and not d.is_dir():
            raise FileNotFoundError(
                f"{str(d)!r} is a file, not a probe directory (a folder holding {MANIFEST_FILE} and {WEIGHTS_FILE}). "
                "Point at the folder given to `frame probes train --out`."
            )
        if not d.is_dir():
            raise FileNotFoundError(
                f"Probe directory {str(d)!r} does not exist. Train probes with: frame probes train ..."
            )
        mpath, wpath = d / MANIFEST_FILE, d / WEIGHTS_FILE
        for p in (mpath, wpath):
            if not p.exists():
                raise FileNotFoundError(
                    f"{str(d)!r} is not a probe directory: {p.name} is missing (expected {MANIFEST_FILE} and {WEIGHTS_FILE})."
                )
        m = _read_manifest(mpath)
        blob = _read_file(wpath, "weights file")
        try:
            params = load_bytes(blob)
        except Exception as e:  # safetensors raises its own SafetensorError (not a ValueError) on corrupt bytes
            raise ProbeFormatError(
                f"{wpath} is not a readable safetensors file ({type(e).__name__}: {e}); it is truncated or corrupt. "
                "Fix: restore it, or retrain with `frame probes train`."
            ) from None
        missing_keys = [k for k in _PARAM_NAMES if k not in params]
        extra_keys = sorted(set(params) - set(_PARAM_NAMES))
        if missing_keys or extra_keys:
            raise ProbeFormatError(
                f"{wpath} holds tensors {sorted(params)}; expected exactly {list(_PARAM_NAMES)} "
                f"(missing {missing_keys}, unexpected {extra_keys}). Fix: restore the file or retrain."
            )
        for k in _PARAM_NAMES:
            arr = params[k]
            if arr.dtype == np.float16:  # stored with save(half=True); held and scored as float32
                arr = params[k] = arr.astype(np.float32)
            if arr.dtype != np.float32:
                raise ProbeFormatError(
                    f"{wpath}: tensor {k} has dtype {arr.dtype}; probe weights are float32 (or float16). Fix: restore "
                    "or retrain."
                )
            bad = int((~np.isfinite(arr)).sum())
            if bad:
                raise ProbeFormatError(
                    f"{wpath}: tensor {k} has {bad} NaN/inf value(s) of {arr.size}; such probes would rank every "
                    "object at nan or 1.0. Fix: retrain the probes (lower the learning rate if training diverged)."
                )
        try:
            ps = cls(
                attributes=list(m["attributes"]),
                input_kind=m["input_kind"],
                params=params,
                config=ProbeConfig.from_dict(m["config"]),
                counts={a: {k: int(v) for k, v in c.items()} for a, c in m["counts"].items()},
                skipped=dict(m["skipped"]),
                encoders=dict(m["encoders"]),
                data_hash=str(m["data_hash"]),
                extra=dict(m["extra"]),
            )
        except (ValueError, TypeError) as e:
            raise ProbeFormatError(f"{d}: the probe files do not fit together: {e} Fix: restore them or retrain.") from None
        if ps.input_dim != m["input_dim"]:
            raise ProbeFormatError(f"{mpath}: input_dim {m['input_dim']} disagrees with the weights ({ps.input_dim}).")
        if ps.hash != m["hash"]:
            raise ProbeFormatError(
                f"{d}: the probe files do not match their manifest hash (stored {str(m['hash'])[:12]}..., "
                f"computed {ps.hash[:12]}...). The files were modified or mixed; retrain or restore them."
            )
        return ps

    @staticmethod
    def load_report(directory: str | os.PathLike[str]) -> dict[str, Any] | None:
        """The validation report saved beside the probes (``report.json``), or None.

        Raises:
            ProbeFormatError: the report is unreadable or not a JSON object.
        """
        p = Path(directory) / REPORT_FILE
        if not p.exists():
            return None
        rep = _parse_json_file(p, "validation report")
        if not isinstance(rep, dict):
            raise ProbeFormatError(f"{p} must hold a JSON object; got {type(rep).__name__}. Fix: retrain to rewrite it.")
        return rep
