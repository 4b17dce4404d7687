"""Where the benchmark scripts write: a user-cache folder, never the repository.

``cache_dir(...)`` is ``$XDG_CACHE_HOME/auvsync/benchmarks/...`` (default
``~/.cache``); ``tree_fmus(root)`` the folder of the FMUs built from the
sources of the tree at ``root`` (one per tree, so that ``bench.py --before``
measures each tree with its own FMUs), built there when missing;
``use_tree(root)`` imports the packages of the tree at ``root`` before any installed copy.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.util
import os
import sys
import tomllib
from pathlib import Path


def cache_dir(*parts: str) -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = base.joinpath("auvsync", "benchmarks", *parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def tree_fmus(root: Path) -> Path:
    root = Path(root).resolve()
    return cache_dir("fmus", f"{root.name}-{hashlib.sha1(str(root).encode()).hexdigest()[:10]}")


class _TreeFinder(importlib.abc.MetaPathFinder):
    """Finds the top-level packages of one tree under the import names its pyproject.toml gives its folders."""

    def __init__(self, folders: dict):
        self.folders = folders

    def find_spec(self, fullname, path=None, target=None):
        folder = self.folders.get(fullname)
        if folder is None or not (folder / "__init__.py").is_file():
            return None
        return importlib.util.spec_from_file_location(fullname, folder / "__init__.py", submodule_search_locations=[str(folder)])


def use_tree(root: Path) -> None:
    """Import auvsync's packages from the tree at ``root`` (its package-dir: ``orchestrator/`` is ``auvsync_orchestrator``).

    Works for a tree of any age: one without the mapping (before the import names started with
    ``auvsync``) is found through its ``src/`` and its root on ``sys.path``, as then."""
    root = Path(root).resolve()
    setuptools = tomllib.loads((root / "pyproject.toml").read_text()).get("tool", {}).get("setuptools", {})
    package_dir = setuptools.get("package-dir", {"": "src"})
    sys.path[:0] = [str(root / package_dir.get("", "src")), str(root)]
    sys.meta_path.insert(0, _TreeFinder({name: root / folder for name, folder in package_dir.items() if name}))
