"""Keeping numba's on-disk cache (``cache=True``) correct across modules.

numba keys the cache of a compiled function on its own source file only. A kernel
that calls compiled code of another module embeds that code when it is compiled,
so an edit to the other module would leave a stale cache behind. Every module with
compiled kernels that call another module's compiled (or inlined) code calls
:func:`refresh_on_change` once, at the end of its import, naming the modules it
calls into. This is the one place that touches numba's cache internals.

It also holds the runtime options :data:`NO_RUNTIME` and :data:`WITH_RUNTIME` (numba's
private ``_nrt`` flag): numba's runtime (NRT) counts the references of every array a compiled
function is given, copies out of a tuple or creates, with atomic operations, at every call of
a function that is not inlined (a KernelModel alone holds some thirty arrays). Compiled code
that runs once per sample or more and allocates nothing is compiled without the runtime
(``NO_RUNTIME``); its callers allocate the work arrays it uses. numba passes a caller's
runtime flag on to the callees it compiles for it, so compiled code that allocates and can be
called from such code asks for the runtime (``WITH_RUNTIME``) and returns no array (the caller
would never release it: it fills one it is given).

:func:`stack_array` gives compiled code a work array of a size known at compile time on its own
stack: no allocation and no reference counts, and the compiler knows it aliases nothing.

Importing it also makes numba's inliner copy less (:func:`_copy_inlined_ir_once_per_scope`): the
kernels inline their callees (``inline='always'``) several levels deep, and most of their compile
time was numba copying the callees' IR. The compiled code is the same, only made faster.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import sys

import numba
from numba import types
from numba.core import cgutils, inline_closurecall, ir
from numba.core.registry import CPUDispatcher
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

#: options of compiled code that allocates nothing (see the module docstring)
NO_RUNTIME = {"_nrt": False}
#: options of compiled code that allocates and may be called from NO_RUNTIME code
WITH_RUNTIME = {"_nrt": True}


@intrinsic
def stack_array(typingctx, dims, shape):
    """A float64 C-contiguous array on the stack of the compiled function that calls this (the
    function it is inlined into), uninitialised; ``shape`` a literal string of comma-separated
    sizes, ``n`` standing for ``len(dims)`` (a homogeneous tuple, whose length numba knows when it
    compiles), e.g. ``stack_array(km.dims, "2,n")``. It lives until that function returns: it must
    not be returned or stored (it has no numba runtime record, so nothing counts its references).
    The stack slot is reserved once, at the function's entry, however often the call runs."""
    if not (isinstance(dims, types.UniTuple) and isinstance(shape, types.StringLiteral)):
        return None
    sizes = tuple(dims.count if size.strip() == "n" else int(size) for size in shape.literal_value.split(","))
    array_type = types.Array(types.float64, len(sizes), "C")

    def codegen(context, builder, signature, args):
        def intp(value):
            return context.get_constant(types.intp, value)
        data = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=intp(math.prod(sizes)))
        array = make_array(array_type)(context, builder)
        populate_array(array, data=data, shape=[intp(size) for size in sizes],
                       strides=[intp(8 * math.prod(sizes[i + 1:])) for i in range(len(sizes))],
                       itemsize=intp(8), meminfo=None)
        return array._getvalue()
    return array_type(dims, shape), codegen


#: module name -> digest of its source and of the digests of what it depends on
_DIGESTS: dict[str, str] = {}


def source_digest(module) -> str:
    """Digest of a module's source and, transitively, of the modules it was registered with."""
    name = module.__name__
    if name not in _DIGESTS:
        with open(module.__file__, "rb") as f:
            _DIGESTS[name] = hashlib.sha1(f.read()).hexdigest()
    return _DIGESTS[name]


def refresh_on_change(module_name: str, depends_on) -> None:
    """Flush the cache of every compiled function of ``module_name`` if a module in
    ``depends_on`` changed since that cache was written (a stamp is kept beside it)."""
    module = sys.modules[module_name]
    h = hashlib.sha1()
    h.update(source_digest(module).encode())
    for dep in depends_on:
        h.update(source_digest(dep).encode())
    _DIGESTS[module_name] = digest = h.hexdigest()
    dispatchers = [v for v in vars(module).values()
                   if isinstance(v, CPUDispatcher) and v.py_func.__module__ == module_name
                   and v._cache is not None and hasattr(v._cache, "_cache_path")]
    if not dispatchers:
        return
    stamp = os.path.join(dispatchers[0]._cache._cache_path,
                         module_name.rsplit(".", 1)[-1] + ".deps-stamp")
    try:
        with open(stamp) as f:
            if f.read().strip() == digest:
                return
    except OSError:
        pass
    try:
        for d in dispatchers:
            d._cache.flush()
        with open(stamp, "w") as f:
            f.write(digest)
    except OSError:  # pragma: no cover - a read-only cache only costs compile time
        pass


class _BlockCopier:
    """What numba's inliner module sees as the ``copy`` module. Its InlineWorker.inline_ir copies
    the IR of the function it inlines twice, one ``copy.deepcopy(block)`` per block; a block's
    variables refer to the function's scope, which holds every variable of the function, so
    each block's copy copied the whole scope again (quadratic in the function's size, and the
    inlined functions here have inlined callees of their own). Here the blocks of one scope are
    copied with one memo, as ``copy.deepcopy(blocks)`` would copy them: each copy of an IR is
    the same structure as before, its blocks sharing one scope as the original's do."""

    def __init__(self):
        self.memos = {}  # id of a scope being copied -> the memo of its blocks' copies

    def deepcopy(self, block, memo=None):
        if memo is None and isinstance(block, ir.Block):
            memo = self.memos.setdefault(id(block.scope), {})
        return copy.deepcopy(block, memo)


def _copy_inlined_ir_once_per_scope() -> None:
    """Install :class:`_BlockCopier` for numba's InlineWorker.inline_ir, whose memos last one
    call (numba compiles under its compiler lock: one inline_ir at a time). Only for the numba
    it was written for (0.68, where that IR copy is the module's one use of ``copy``); with
    another numba, compiling is only slower."""
    worker = inline_closurecall.InlineWorker
    if not numba.__version__.startswith("0.68.") or inline_closurecall.copy is not copy:
        return
    copier = _BlockCopier()
    inline_ir = worker.inline_ir

    def inline_ir_copying_once(*args, **kwargs):
        try:
            return inline_ir(*args, **kwargs)
        finally:
            copier.memos.clear()
    inline_closurecall.copy = copier
    worker.inline_ir = inline_ir_copying_once


_copy_inlined_ir_once_per_scope()
