"""Fail unless the running environment holds exactly the versions pinned in .ci/constraints.txt.

Run by .ci/run after the install; every installed distribution (but the project itself) must be pinned, and every
pin must be installed at its version.
"""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path

from packaging.utils import canonicalize_name


def main() -> int:
    path = Path(__file__).with_name("constraints.txt")
    pins: dict[str, str] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, _, version = line.partition("==")
        pins[canonicalize_name(name)] = version.strip()
    installed = {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions()}
    installed.pop("frame-retrieval", None)
    problems = []
    for name, version in sorted(installed.items()):
        if name not in pins:
            problems.append(f"{name}=={version} is installed but not pinned")
        elif pins[name] != version:
            problems.append(f"{name}: pinned {pins[name]}, installed {version}")
    problems += [f"{name}=={v} is pinned but not installed" for name, v in sorted(pins.items()) if name not in installed]
    if problems:
        print("CI environment differs from .ci/constraints.txt (refresh with .ci/refresh-pins):", file=sys.stderr)
        print("\n".join("  " + p for p in problems), file=sys.stderr)
        return 1
    print(f"pins ok: {len(pins)} distributions match .ci/constraints.txt")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
