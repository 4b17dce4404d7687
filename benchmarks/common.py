"""Where the benchmark scripts write: a user-cache folder, never the repository.

``cache_dir(...)`` is ``$XDG_CACHE_HOME/auvsync/benchmarks/...`` (default
``~/.cache``); ``tree_fmus(root)`` the folder of the FMUs built from the
sources of the tree at ``root`` (one per tree, so that ``bench.py --before``
measures each tree with its own FMUs), built there when missing.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_dir(*parts: str) -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = base.joinpath("auvsync", "benchmarks", *parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def tree_fmus(root: Path) -> Path:
    root = Path(root).resolve()
    return cache_dir("fmus", f"{root.name}-{hashlib.sha1(str(root).encode()).hexdigest()[:10]}")
