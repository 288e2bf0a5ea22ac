"""numba's on-disk cache keys a compiled function on its own source file only; kernels that compile in functions
from other modules would keep running old code after those modules change. :func:`depend_on` folds the content of
those modules into the stamp numba checks. (:mod:`swarm_relay_env.numba_cache` is the same guard for the env's
kernels; the two packages do not import each other.)

:func:`compile_on_fresh_stack` runs each compile that a call from Python starts on a fresh chunk of CPython's frame
stack: CPython 3.11-3.12 free a 16 KB chunk as soon as its first frame returns, so numba's deep recursions could map
and unmap memory at every crossing of a chunk's end (CPython issue gh-142183), at a cost of 1-5 s of CPU per cold
compile depending on the caller's stack depth. (The same as the env's ``swarm_relay_env.numba_cache``.)"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

from numba.core.dispatcher import Dispatcher as _Dispatcher

__all__ = ["compile_on_fresh_stack", "depend_on"]


def depend_on(kernels: Iterable[Any], modules: Iterable[ModuleType]) -> None:
    """Invalidate the cached ``kernels`` whenever one of ``modules`` changes (numba internals; a no-op if they
    differ)."""
    stamp = hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in modules if m.__file__)).hexdigest()
    for kernel in kernels:
        cache_file = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = (cache_file._source_stamp, stamp)


#: value-stack slots of :func:`_on_fresh_stack`'s frame: more than a 16 KB chunk holds, so the frame starts a new
#: 256 KB chunk and the compile it calls has about 120 KB of it (a larger stack size than needed is always safe)
FRESH_STACK_SLOTS = 17_000


def _on_fresh_stack(compile_for_args: Any, /, *args: Any, **kwargs: Any) -> Any:
    return compile_for_args(*args, **kwargs)


_on_fresh_stack.__code__ = _on_fresh_stack.__code__.replace(
    co_stacksize=max(_on_fresh_stack.__code__.co_stacksize, FRESH_STACK_SLOTS))


def compile_on_fresh_stack(namespace: Mapping[str, Any]) -> None:
    """Wrap the ``_compile_for_args`` of the odneat dispatchers among ``namespace``'s values (a module's
    ``globals()``; numba looks it up on the instance only when a call from Python matches no compiled version) so
    that their compiles run from :func:`_on_fresh_stack`. Idempotent; nothing where numba's internals differ."""
    for obj in list(namespace.values()):
        if not isinstance(obj, _Dispatcher) or "_compile_for_args" in vars(obj):
            continue
        module = getattr(getattr(obj, "py_func", None), "__module__", None) or ""
        bound = getattr(obj, "_compile_for_args", None)
        if module.split(".", 1)[0] == "odneat" and callable(bound):
            obj._compile_for_args = functools.partial(_on_fresh_stack, bound)
