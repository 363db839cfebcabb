"""SigLIP image and text towers (Hugging Face transformers) from a local folder.

The paper's visual embedding is SigLIP-so400m (``google/siglip-so400m-patch14-384``, 1152-d). Point
:class:`SiglipEncoder` at a local copy of it (or any SigLIP checkpoint folder with ``config.json``, weights,
a tokenizer and ``preprocessor_config.json``); nothing is downloaded.

Text is tokenised as SigLIP was trained: padding to ``max_length`` (64 for so400m), and only ``input_ids`` go
to the text tower (SigLIP's text tower was trained without an attention mask).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval._deps import MissingDependencyError
from frame_retrieval.encoders.base import (
    EncoderError,
    check_texts,
    folder_fingerprint,
    l2_normalize,
    progress_enabled,
    require,
    set_offline_env,
)
from frame_retrieval.encoders.sentence import check_model_folder

logger = logging.getLogger(__name__)

_LOCK = threading.Lock()
#: resolved folder -> (model, tokenizer, image_processor, fingerprint)
_LOADED: dict[str, tuple[Any, Any, Any, str]] = {}


def _features(out: Any) -> Any:
    """``get_*_features`` returns a tensor (transformers 4) or an output with ``pooler_output`` (transformers 5)."""
    torch = require("torch")
    if isinstance(out, torch.Tensor):
        return out
    pooled = getattr(out, "pooler_output", None)
    if pooled is None:
        raise EncoderError(f"Unexpected SigLIP feature output of type {type(out).__name__} (no pooler_output).")
    return pooled


def _load(path: Path) -> tuple[Any, Any, Any, str]:
    key = str(path)
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        set_offline_env()
        transformers = require("transformers")
        require("torch")
        logger.info("loading SigLIP model from %s", path)
        try:
            model = transformers.AutoModel.from_pretrained(str(path), local_files_only=True)
        except Exception as exc:
            raise EncoderError(
                f"Could not load a SigLIP model from '{path}': {type(exc).__name__}: {exc}. The folder must hold "
                "config.json and the weights of a SigLIP checkpoint (e.g. google/siglip-so400m-patch14-384)."
            ) from exc
        if not (hasattr(model, "get_text_features") and hasattr(model, "get_image_features")):
            raise EncoderError(
                f"The model in '{path}' ({type(model).__name__}) has no text and image towers; "
                "SiglipEncoder needs a SigLIP (or CLIP-like) dual encoder checkpoint."
            )
        model.eval()
        try:
            tokenizer = transformers.AutoTokenizer.from_pretrained(str(path), local_files_only=True)
        except ImportError as exc:
            raise MissingDependencyError(
                getattr(exc, "name", None) or "sentencepiece", "encoders", f"the SigLIP tokenizer in '{path}'",
                detail=f"{exc}; SigLIP's sentencepiece tokenizer needs `pip install sentencepiece`",
            ) from exc
        except Exception as exc:
            raise EncoderError(
                f"Could not load the tokenizer from '{path}': {type(exc).__name__}: {exc}. The folder must hold the "
                "checkpoint's tokenizer files (tokenizer.json or spiece.model, tokenizer_config.json)."
            ) from exc
        image_processor: Any = None
        if (path / "preprocessor_config.json").is_file():
            try:
                image_processor = transformers.AutoImageProcessor.from_pretrained(str(path), local_files_only=True)
            except Exception as exc:
                raise EncoderError(
                    f"Could not load the image processor from '{path}/preprocessor_config.json': "
                    f"{type(exc).__name__}: {exc}."
                ) from exc
        fp = folder_fingerprint(path)
        _LOADED[key] = (model, tokenizer, image_processor, fp)
        return _LOADED[key]


class SiglipEncoder:
    """A SigLIP dual encoder from a local folder: ``encode_text`` and ``encode_images`` into one joint space.

    Args:
        path: the checkpoint folder (``config.json``, weights, tokenizer files, ``preprocessor_config.json``).
        max_length: text length in tokens; default the tokenizer's ``model_max_length`` capped at the text tower's
            ``max_position_embeddings`` (64 for so400m).

    Attributes:
        name: ``"siglip:<folder name>@<fingerprint>"``.
        dim: the joint embedding dimension (1152 for so400m).

    Raises:
        EncoderError: the path is missing or not a model folder, or a component does not load.
    """

    def __init__(self, path: str | Path, max_length: int | None = None) -> None:
        self.path = check_model_folder(path, kind="SigLIP")
        self._model, self._tokenizer, self._image_processor, fp = _load(self.path)
        self.name = f"siglip:{self.path.name}@{fp}"
        cfg = self._model.config
        text_cfg = getattr(cfg, "text_config", cfg)
        self._model_type = str(getattr(cfg, "model_type", ""))
        max_pos = int(getattr(text_cfg, "max_position_embeddings", 64))
        if max_length is None:
            tok_max = getattr(self._tokenizer, "model_max_length", None)
            max_length = int(tok_max) if isinstance(tok_max, int) and 0 < tok_max <= max_pos else max_pos
        if not 1 <= max_length <= max_pos:
            raise EncoderError(f"max_length must be between 1 and {max_pos} for '{self.path}', got {max_length}.")
        self.max_length = max_length
        self.dim = int(self.encode_text(["dimension probe"]).shape[1])

    # ------------------------------------------------------------------ text
    def encode_text(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        """Encode texts with the text tower into ``[n_texts, dim]`` float32 unit rows."""
        items = check_texts(texts)
        if batch_size < 1:
            raise EncoderError(f"batch_size must be >= 1, got {batch_size}.")
        if not items:
            return np.zeros((0, self.dim), dtype=np.float32)
        torch = require("torch")
        from frame_retrieval._progress import progress_iter

        out: list[np.ndarray] = []
        siglip_style = self._model_type.startswith("siglip")
        for start in progress_iter(
            range(0, len(items), batch_size), f"encode {self.name} text", "batch", enabled=progress_enabled(progress)
        ):
            batch = items[start : start + batch_size]
            enc = self._tokenizer(
                batch,
                padding="max_length" if siglip_style else True,
                max_length=self.max_length,
                truncation=True,
                return_tensors="pt",
            )
            kwargs = {"input_ids": enc["input_ids"]}
            if not siglip_style and "attention_mask" in enc:
                kwargs["attention_mask"] = enc["attention_mask"]
            with torch.inference_mode():
                feats = _features(self._model.get_text_features(**kwargs))
            out.append(feats.float().cpu().numpy())
        return l2_normalize(np.concatenate(out, axis=0))

    # ---------------------------------------------------------------- images
    def encode_images(self, images: Sequence[Any], batch_size: int = 32, progress: bool = False) -> np.ndarray:
        """Encode images with the image tower into ``[n_images, dim]`` float32 unit rows.

        Args:
            images: PIL images (any mode; converted to RGB) or ``[H, W, 3]`` uint8 arrays.
            batch_size: images per forward pass.
            progress: show a progress bar (only on a terminal).
        """
        if self._image_processor is None:
            raise EncoderError(
                f"'{self.path}' has no preprocessor_config.json, so images cannot be encoded; copy the checkpoint's "
                "preprocessor_config.json into the folder."
            )
        if batch_size < 1:
            raise EncoderError(f"batch_size must be >= 1, got {batch_size}.")
        prepared = [_as_rgb(img, i) for i, img in enumerate(images)]
        if not prepared:
            return np.zeros((0, self.dim), dtype=np.float32)
        torch = require("torch")
        from frame_retrieval._progress import progress_iter

        out: list[np.ndarray] = []
        for start in progress_iter(
            range(0, len(prepared), batch_size), f"encode {self.name} images", "batch",
            enabled=progress_enabled(progress),
        ):
            inputs = self._image_processor(images=prepared[start : start + batch_size], return_tensors="pt")
            with torch.inference_mode():
                feats = _features(self._model.get_image_features(**dict(inputs)))
            out.append(feats.float().cpu().numpy())
        return l2_normalize(np.concatenate(out, axis=0))

    def text_encoder(self) -> SiglipTextEncoder:
        """This model's text tower as a :class:`~frame_retrieval.encoders.base.TextEncoder`."""
        return SiglipTextEncoder(self)

    def __repr__(self) -> str:
        return f"SiglipEncoder(path='{self.path}', name='{self.name}', dim={self.dim})"


class SiglipTextEncoder:
    """The text tower of a :class:`SiglipEncoder` behind the ``TextEncoder`` protocol (name ends in ``"/text"``)."""

    def __init__(self, siglip: SiglipEncoder) -> None:
        self.siglip = siglip
        self.name = f"{siglip.name}/text"
        self.dim = siglip.dim

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        """Encode ``texts`` into ``[n_texts, dim]`` float32 unit rows in SigLIP's joint space."""
        return self.siglip.encode_text(texts, batch_size=batch_size, progress=progress)

    def __repr__(self) -> str:
        return f"SiglipTextEncoder(name='{self.name}', dim={self.dim})"


def _as_rgb(img: Any, index: int) -> Any:
    """A PIL image or ``[H, W, 3]`` uint8 array -> an RGB input the image processor accepts."""
    if isinstance(img, np.ndarray):
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise EncoderError(
                f"Image {index} must be an [H, W, 3] uint8 array or a PIL image; got an array of shape {img.shape} "
                f"and dtype {img.dtype}."
            )
        return img
    if hasattr(img, "convert") and hasattr(img, "size"):
        return img.convert("RGB")
    raise EncoderError(f"Image {index} must be an [H, W, 3] uint8 array or a PIL image; got {type(img).__name__}.")
