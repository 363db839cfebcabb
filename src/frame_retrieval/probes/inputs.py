"""Probe inputs built from a scene's arrays: ``vis``, ``vt`` and ``t`` (text-only memories)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from frame_retrieval.memory.model import Scene

#: input kind -> (description, scene arrays it reads)
INPUT_KINDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "vis": ("visual embedding", ("visual",)),
    "vt": ("[l2norm(visual); l2norm(text)]", ("visual", "text")),
    "t": ("l2norm(text) (text-only memories)", ("text",)),
}


def check_input_kind(kind: str) -> str:
    """Return ``kind`` if known, else raise a ValueError listing the kinds."""
    if kind not in INPUT_KINDS:
        raise ValueError(f"Unknown probe input kind {kind!r}; allowed: {', '.join(INPUT_KINDS)}.")
    return kind


def l2norm(x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Row-wise l2 normalisation of ``[n, d]`` -> ``[n, d]`` float32 (zero rows stay zero)."""
    x = np.asarray(x, dtype=np.float32)
    n = np.linalg.norm(x, axis=1, keepdims=True)
    return (x / np.maximum(n, eps)).astype(np.float32, copy=False)


def inputs_from_arrays(arrays: dict[str, np.ndarray], kind: str) -> np.ndarray:
    """Probe input ``[n, d]`` float32 from named per-object arrays (``"visual"``, ``"text"``)."""
    check_input_kind(kind)
    need = INPUT_KINDS[kind][1]
    missing = [a for a in need if a not in arrays]
    if missing:
        have = ", ".join(sorted(arrays)) or "none"
        raise KeyError(
            f"Probe input {kind!r} needs array(s) {missing} but only these are present: {have}. "
            f"Text-only memories need --input t; visual memories need 'visual'."
        )
    if kind == "vis":
        return np.ascontiguousarray(arrays["visual"], dtype=np.float32)
    if kind == "vt":
        return np.ascontiguousarray(np.concatenate([l2norm(arrays["visual"]), l2norm(arrays["text"])], axis=1))
    return l2norm(arrays["text"])


def build_inputs(scene: Scene, kind: str) -> np.ndarray:
    """Probe input ``[n_objects, d]`` float32 for one scene.

    ``"vis"`` = ``scene.arrays["visual"]``; ``"vt"`` = ``[l2norm(visual); l2norm(text)]``; ``"t"`` = ``l2norm(text)``.
    """
    try:
        return inputs_from_arrays(scene.arrays, kind)
    except KeyError as e:
        raise KeyError(f"Scene {scene.scene_id!r}: {e.args[0]}") from None
