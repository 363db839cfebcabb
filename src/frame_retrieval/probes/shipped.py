"""The caption probes shipped with the package: ``frame query`` on a captioned memory with no ``--probes``.

They are FRAME-T probes (input ``"t"``: the l2-normalised caption embedding, ``[n_objects, 384]``) over the bundled
all-MiniLM-L6-v2 caption encoder, trained on the embedded world's captions and stored as float16
(``frame_retrieval/data/caption-probes/``, 12.1 MB). How they were made, and how they transfer to real captions
(measured on the ten hssd-mini houses, beside probes trained there and zero-shot caption similarity, which they
beat), is in docs/probes.md ("Out-of-the-box caption probes"); ``scripts/make_caption_probes.py`` rebuilds them.

They only fit memories whose ``"text"`` array was made by the same encoder: :func:`check_fits` says why not
otherwise (another ``--text-encoder``, no captions).
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Final, Literal

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.probes.model import ProbeSet

if TYPE_CHECKING:
    from frame_retrieval.retrieval import Answer

#: Folder of the shipped probes inside the package.
SHIPPED_NAME = "caption-probes"

#: What ``frame query`` answers with when no ``--probes`` is given on a captioned memory: ``"probes"`` (the shipped
#: caption probes) or ``"zero-shot"`` (cosine between the query's and each caption's embedding). Set by the transfer
#: measurement of docs/probes.md ("Out-of-the-box caption probes").
DEFAULT_WITHOUT_PROBES: Final[Literal["probes", "zero-shot"]] = "probes"


def shipped_probes_dir() -> Path:
    """The folder holding the shipped probes (``manifest.json``, ``probes.safetensors``)."""
    return Path(str(resources.files("frame_retrieval") / "data" / SHIPPED_NAME))


@lru_cache(maxsize=1)
def shipped_probes() -> ProbeSet:
    """The shipped caption probes (loaded once; numpy only).

    Raises:
        FileNotFoundError: the package was installed without its data files (reinstall it).
    """
    d = shipped_probes_dir()
    if not (d / "manifest.json").is_file():
        raise FileNotFoundError(
            f"The shipped caption probes are missing from the installation ({d}). Fix: reinstall frame-retrieval "
            "(pip install --force-reinstall frame-retrieval), or pass --probes DIR from `frame probes train`."
        )
    return ProbeSet.load(d)


def describe(probes: ProbeSet) -> str:
    """One line naming the shipped probes, for the command's output."""
    src = probes.extra.get("trained_on", "the embedded world's captions")
    return (f"shipped caption probes ({probes.n_attributes} attributes over {probes.encoders.get('text', '?')}, "
            f"trained on {src}; hash {probes.hash[:12]})")


def check_fits(scene: Scene, probes: ProbeSet) -> None:
    """Raise a ValueError naming the problem and the fix when ``probes`` cannot read ``scene``'s captions."""
    if "text" not in scene.arrays:
        raise ValueError(
            f"Scene {scene.scene_id!r} has no caption embeddings ('text' array), so the shipped caption probes have "
            "nothing to read. Fix: import captions (e.g. frame import ... with captions and the default text "
            "encoder), or train probes on your memory and pass --probes DIR."
        )
    want = probes.encoders.get("text")
    have = scene.meta.get("text_encoder")
    dim = int(scene.arrays["text"].shape[1])
    if dim != probes.input_dim or (want and have and have != want):
        raise ValueError(
            f"Scene {scene.scene_id!r} has captions encoded by {have or 'an unrecorded encoder'} (d={dim}); the shipped "
            f"caption probes read {want} (d={probes.input_dim}). Fix: import with the default text encoder (no "
            "--text-encoder), or train probes on this memory and pass --probes DIR."
        )


def _encoder_for(scene: Scene) -> object:
    """The text encoder that made ``scene``'s captions (the bundled MiniLM, mpnet, or ``hashing:D`` in tests)."""
    from frame_retrieval.encoders import EncoderError, load_text_encoder
    from frame_retrieval.encoders.loader import spec_of_recorded

    recorded = str(scene.meta.get("text_encoder") or "")
    try:
        spec = spec_of_recorded(recorded)
    except EncoderError as exc:
        raise ValueError(
            f"Scene {scene.scene_id!r}: zero-shot caption similarity needs the query in the captions' space. {exc} "
            "Or pass --probes DIR, or import with the default text encoder."
        ) from exc
    enc = load_text_encoder(spec)
    if recorded and getattr(enc, "name", recorded) != recorded:
        raise ValueError(
            f"Scene {scene.scene_id!r} has captions from {recorded!r} but this installation's encoder is "
            f"{getattr(enc, 'name', '?')!r}; query and captions must share one embedding space. Fix: re-import "
            "the memory with this installation, or pass --probes DIR."
        )
    return enc


def caption_similarity_answer(scene: Scene, text: str, top_k: int | None = 5) -> Answer:
    """Zero-shot caption similarity (the ``zs-caption`` method): objects ranked by ``cos(E(query), e_text(o))``.

    Scores ``[n_objects]`` are the cosine between the query embedding and each row of ``scene.arrays["text"]``
    ``[n_objects, d]``; there is no decomposition, so every object's evidence is empty.

    Raises:
        ValueError: the scene has no captions, or they come from an encoder this installation cannot load.
    """
    from frame_retrieval.probes.inputs import l2norm
    from frame_retrieval.retrieval import Answer, RankedObject, rank

    if "text" not in scene.arrays:
        raise ValueError(
            f"Scene {scene.scene_id!r} has no caption embeddings ('text' array), so there is nothing to compare the "
            "query with. Fix: import captions, or train probes on your memory and pass --probes DIR."
        )
    if top_k is not None and top_k < 1:
        raise ValueError(f"top_k must be a positive integer or None; got {top_k!r}.")
    enc = _encoder_for(scene)
    q = np.asarray(enc.encode([text]), dtype=np.float32).reshape(1, -1)  # type: ignore[attr-defined]
    X = l2norm(scene.arrays["text"])
    if q.shape[1] != X.shape[1]:
        raise ValueError(f"Scene {scene.scene_id!r}: captions are {X.shape[1]}-d, the query encoder gives "
                         f"{q.shape[1]}-d. Fix: re-import the memory with the default text encoder.")
    scores = X @ l2norm(q)[0]
    ranked = [RankedObject(object_id=scene.objects[i].object_id, row=int(i), score=float(scores[i]), evidence={})
              for i in rank(scores, top_k)]
    return Answer(ranked=ranked, note="zero-shot caption similarity (no attribute decomposition)",
                  scene_id=scene.scene_id)


__all__ = [
    "DEFAULT_WITHOUT_PROBES",
    "SHIPPED_NAME",
    "caption_similarity_answer",
    "check_fits",
    "describe",
    "shipped_probes",
    "shipped_probes_dir",
]
