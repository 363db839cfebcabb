"""Optional dependencies: one install hint for every extra, and one error type for a missing package.

The core install (``pip install -e .`` or ``pip install frame-retrieval``) is the numpy-only query path. Training,
encoders, report plots and the HTTP service live in extras. A missing package raises :class:`MissingDependencyError`
(an ``ImportError``) whose message names the package, what needs it, and the pip lines that install the extra both
from a checkout of the repository and from a package index. The extras that contain torch (``train``, ``encoders``,
``all``) tell the user to install the CPU build of torch first: an unpinned ``torch`` from PyPI pulls a multi-GB
CUDA build. The CLI prints the message as one ``Error:`` line block and exits with code 1 (no traceback).
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: The torch release the project is tested with (CI installs exactly this CPU build first).
TORCH_VERSION = "2.13.0"
#: The PyTorch wheel index that serves CPU-only builds.
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"
#: Extras that pull torch (and so need the CPU-torch step first).
TORCH_EXTRAS = frozenset({"train", "encoders", "all", "test"})
EXTRAS = ("train", "encoders", "bench", "service", "postgres", "all", "test")


def install_hint(extra: str) -> str:
    """The pip lines that install ``extra``, from a checkout and from a package index.

    Example (``extra="bench"``)::

        Install the 'bench' extra: from a checkout of the repository, pip install -e '.[bench]'; from a package
        index, pip install 'frame-retrieval[bench]'.
    """
    if extra not in EXTRAS:
        raise ValueError(f"Unknown extra {extra!r}; the extras are {', '.join(EXTRAS)}.")
    if extra in TORCH_EXTRAS:
        torch = f"torch=={TORCH_VERSION}"
        return (
            f"Install the '{extra}' extra, with the CPU build of torch first (an unpinned torch pulls a multi-GB "
            f"CUDA build): from a checkout of the repository, pip install {torch} && pip install -e '.[{extra}]'; "
            f"from a package index, pip install {torch} --index-url {TORCH_CPU_INDEX} && "
            f"pip install 'frame-retrieval[{extra}]'."
        )
    return (
        f"Install the '{extra}' extra: from a checkout of the repository, pip install -e '.[{extra}]'; "
        f"from a package index, pip install 'frame-retrieval[{extra}]'."
    )


class MissingDependencyError(ImportError):
    """An optional package is not installed; the message says what needs it and how to install it.

    Attributes:
        module: the package that failed to import (e.g. ``"torch"``).
        extra: the project extra that provides it (e.g. ``"train"``).
    """

    def __init__(self, module: str, extra: str, purpose: str, detail: str = "") -> None:
        why = f" ({detail})" if detail else ""
        super().__init__(
            f"The Python package '{module}' is not installed{why}; it is needed for {purpose}. {install_hint(extra)}",
            name=module,
        )
        self.module = module
        self.extra = extra


def require(module: str, extra: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingDependencyError` with the install hint for ``extra``.

    Args:
        module: the module to import (``"torch"``, ``"sentence_transformers"``, ...).
        extra: the project extra that installs it.
        purpose: what needs it, after "needed for" ("probe training", "the text encoders").
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if isinstance(exc, MissingDependencyError):
            raise
        missing = (getattr(exc, "name", None) or module).split(".")[0]
        detail = "" if missing == module.split(".")[0] else f"{module!r} imports it"
        raise MissingDependencyError(missing, extra, purpose, detail) from exc


__all__ = ["TORCH_CPU_INDEX", "TORCH_VERSION", "MissingDependencyError", "install_hint", "require"]
