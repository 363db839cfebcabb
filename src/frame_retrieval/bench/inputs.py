"""Which world and protocol a ``frame bench`` run evaluates: build or reuse them, with one staleness rule.

:func:`resolve_protocol` is the library side of ``frame bench [--world DIR | --protocol DIR] [--quick] [--seed S]``:

* ``--protocol DIR``: that protocol, as it is (a k-fold protocol too);
* ``--world DIR``: the protocol in ``DIR/protocol``, (re)built on that memory when it is missing or not current;
* neither: the embedded synthetic world ``$FRAME_HOME/worlds/<size>-seed<S>`` (``small`` with ``--quick``, else
  ``full``), rebuilt when missing or from another generator version, and its protocol
  ``$FRAME_HOME/protocols/<size>-seed<S>``, (re)built when missing or not current.

A stored protocol is current (:func:`protocol_is_current`) when it was built on this memory (same location), with
this seed, and the memory's content hash is the one it recorded. So ``--world W --seed 1`` does not reuse a
protocol built with seed 0: it rebuilds ``W/protocol`` with seed 1, as the results will record.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from frame_retrieval._io import frame_home

logger = logging.getLogger(__name__)


def protocol_is_current(protocol_dir: Path, memory: Path, seed: int) -> str | None:
    """None when the protocol in ``protocol_dir`` can be reused for ``memory`` and ``seed``; else why not."""
    from frame_retrieval.memory.db import location_key, open_reader
    from frame_retrieval.protocol.model import Protocol

    try:
        p = Protocol.load(protocol_dir)
    except (ValueError, OSError) as exc:
        return f"no readable protocol ({exc})"
    if p.memory_root is None or location_key(p.memory_root) != location_key(memory):
        return "built on another memory"
    if p.seed != seed:
        return f"built with seed {p.seed}, not {seed}"
    if p.memory_hash is not None:
        with open_reader(memory) as store:
            if p.memory_hash != store.content_hash():
                return "built on an earlier version of the memory"
    return None


def ensure_protocol(memory: Path, protocol_dir: Path, seed: int, say: Callable[[str], None] | None = None) -> Path:
    """The protocol of ``memory`` in ``protocol_dir``, built with ``seed`` unless a current one is there."""
    from frame_retrieval.protocol import build_protocol

    why = protocol_is_current(protocol_dir, memory, seed)
    if why is not None:
        (say or logger.info)(f"Building the protocol in {protocol_dir} (seed {seed}; the stored one: {why}) ...")
        build_protocol(memory, protocol_dir, seed=seed)
    return protocol_dir


def ensure_world(size: str, seed: int, world: Path, progress: bool = False,
                 say: Callable[[str], None] | None = None) -> Path:
    """The embedded world of ``size`` and ``seed`` in ``world``, (re)built when missing or of another generator."""
    from frame_retrieval.world import GENERATOR_VERSION
    from frame_retrieval.world.build import build_world, is_world, read_world_meta

    stale = is_world(world) and read_world_meta(world).get("version") != GENERATOR_VERSION
    if not is_world(world) or stale:
        why = " (the stored one is from another generator version)" if stale else ""
        (say or logger.info)(f"Building the embedded synthetic world ({size}, seed {seed}) in {world}{why} ...")
        build_world(size, seed, world, progress=progress, force=True)  # type: ignore[arg-type]
    return world


def resolve_protocol(
    world: Path | None = None,
    protocol: Path | None = None,
    quick: bool = False,
    seed: int = 0,
    progress: bool = False,
    say: Callable[[str], None] | None = None,
) -> Path:
    """The protocol folder a ``frame bench`` run evaluates (see the module docstring); builds what is missing.

    Args:
        world: a world or memory folder (its protocol lives in ``world/protocol``).
        protocol: a protocol folder, used as it is.
        quick: with neither, the small embedded world instead of the full one.
        seed: seed of the world and protocol built (and checked on the stored ones).
        progress: progress of a world build.
        say: where to tell what is being built (default: the log).

    Raises:
        ValueError: both ``world`` and ``protocol`` given, or ``world`` is not a memory folder.
    """
    if world is not None and protocol is not None:
        raise ValueError("Give either --world or --protocol, not both.")
    if protocol is not None:
        return Path(protocol)
    if world is not None:
        from frame_retrieval.memory.db import is_memory

        if not is_memory(world):
            raise ValueError(f"{world} is not a world or memory folder (no memory.db or memory.json). Build one with "
                             "`frame world build`.")
        return ensure_protocol(Path(world), Path(world) / "protocol", seed, say)
    size = "small" if quick else "full"
    home = frame_home()
    built = ensure_world(size, seed, home / "worlds" / f"{size}-seed{seed}", progress, say)
    return ensure_protocol(built, home / "protocols" / f"{size}-seed{seed}", seed, say)


__all__ = ["ensure_protocol", "ensure_world", "frame_home", "protocol_is_current", "resolve_protocol"]
