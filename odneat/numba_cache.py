"""numba's on-disk cache keys a compiled function on its own source file only; kernels that compile in functions
from other modules would keep running old code after those modules change. :func:`depend_on` folds the content of
those modules into the stamp numba checks. (:mod:`swarm_relay_env.numba_cache` is the same guard for the env's
kernels; the two packages do not import each other.)"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["depend_on"]


def depend_on(kernels: Iterable[Any], modules: Iterable[ModuleType]) -> None:
    """Invalidate the cached ``kernels`` whenever one of ``modules`` changes (numba internals; a no-op if they
    differ)."""
    stamp = hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in modules if m.__file__)).hexdigest()
    for kernel in kernels:
        cache_file = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = (cache_file._source_stamp, stamp)
