"""Serial and threaded builds of the same numba kernels, and the choice between them.

A kernel is written once with ``prange`` over its outer loop; ``KernelSet`` compiles it
without (``prange`` is then ``range``) or with numba's threading.  Each build compiles its
own copy of the Python function under its own qualified name: numba's on-disk cache is
keyed by the function's name and signature, not by the ``parallel`` flag, so two builds of
one function object would share (and swap) their cached machine code.
"""
import types

import numba


class KernelSet:
    """The functions ``namespace['_' + name]`` for ``name`` in ``names``, compiled one way
    (serial or threaded), as attributes ``name``.  Those in ``reassociating`` may add their
    float sums in any order (fastmath 'reassoc'), which lets LLVM vectorise a reduction (a dot
    product) that it must otherwise add one term after the other; the sums change at round-off."""

    def __init__(self, namespace, names, parallel, reassociating=()):
        self.parallel = parallel
        suffix = "_parallel" if parallel else "_serial"
        for name in names:
            function = namespace["_" + name]
            build = types.FunctionType(function.__code__, function.__globals__, function.__name__ + suffix)
            build.__qualname__ = function.__qualname__ + suffix
            fastmath = {"reassoc"} if name in reassociating else False
            setattr(self, name, numba.njit(parallel=parallel, cache=True, fastmath=fastmath)(build))


def threaded():
    """True when numba may use more than one thread: the threaded builds pay for their
    fork/join only then (measured in bench/profile_step.py)."""
    return numba.get_num_threads() > 1
