"""numba's on-disk cache and kernels that compile in code from other modules: :func:`depend_on`.

numba keys a cached function on its own source file only (its modification time and size), so a kernel that
calls kernels of another module keeps running their old code after that module changes. :func:`depend_on` folds
the content of those modules into the stamp numba checks, so an edit anywhere a kernel compiles in makes its cache
stale. It relies on numba internals (``dispatcher._cache._cache_file._source_stamp``); where they differ it does
nothing and caching stays as numba does it. (:mod:`odneat.numba_cache` is the same guard for the odneat package,
which does not import this one.)
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["depend_on"]


def depend_on(kernels: Iterable[Any], modules: Iterable[ModuleType]) -> None:
    """Make the cached ``kernels`` stale whenever the source of one of ``modules`` changes."""
    stamp = hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in modules if m.__file__)).hexdigest()
    for kernel in kernels:
        cache_file = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = (cache_file._source_stamp, stamp)
