"""numba's on-disk cache for the DEM kernels, keyed by all their sources.

numba checks a cached function against the source file it is defined in.  The
DEM kernels inline functions of their sibling modules (the contact law of
``_contact`` into the force loop of ``_forces``, ...), so an edit of one
module must invalidate the machine code cached for the others.  The locator
below gives every function of a ``voxperm/dem/_*.py`` module one source stamp:
the hash of all those modules together.  Nothing is written at import; numba
writes its cache files when it compiles, as usual, and recompiles when the
stamp differs.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

from numba.core import caching

HERE = Path(__file__).resolve().parent
# numba 0.68 made these public; older releases have them with a leading underscore
_InTree = getattr(caching, "InTreeCacheLocator", None) or getattr(caching, "_InTreeCacheLocator")
_IMPL = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)


def kernel_sources(folder: Path = HERE) -> list[Path]:
    """The kernel modules of ``folder``: its ``_*.py`` files, sorted.

    Parameters
    ----------
    folder : Path
        Folder to look in (default ``voxperm/dem``).

    Returns
    -------
    list of Path
    """
    return sorted(p for p in folder.glob("_*.py") if p.name != "__init__.py")


def sources_digest(paths) -> str:
    """SHA-256 over the names and contents of ``paths``, in order.

    Parameters
    ----------
    paths : iterable of Path

    Returns
    -------
    str
        Hex digest.
    """
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


@lru_cache(maxsize=None)
def _digest() -> str:
    return sources_digest(kernel_sources())


class KernelHashLocator(_InTree):
    """In-tree cache (``__pycache__``) whose source stamp is :func:`sources_digest`
    of all DEM kernel modules; used for those modules only."""

    def get_source_stamp(self):
        return _digest()

    @classmethod
    def from_function(cls, py_func, py_file):
        from numba.core import config
        p = Path(py_file).resolve()
        if config.CACHE_DIR or p.parent != HERE or not p.name.startswith("_"):
            return None
        return super().from_function(py_func, py_file)


def register() -> bool:
    """Put :class:`KernelHashLocator` first in numba's locator list (once).

    Returns
    -------
    bool
        False when this numba has no such list (the kernels then use numba's
        own per-file stamp).
    """
    classes = getattr(_IMPL, "_locator_classes", None)
    if not isinstance(classes, list):
        return False
    if KernelHashLocator not in classes:
        classes.insert(0, KernelHashLocator)
    return True
