"""Everything that runs inside YADE: materials, gravel clumps, the concrete invert, the
abrasion engine and the bridge that moves body state to numpy and forces back.

Importing this package before `yade` sets the OpenMP thread count (libgomp reads it only
once, at YADE's import): one thread unless the user asked for more with OMP_NUM_THREADS or
`yade -jN`.  More threads than free cores collapses YADE's OpenMP barriers.
"""
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
# numba's OpenMP threading layer shares libgomp with YADE: a threaded numba kernel followed by a
# YADE step crashed the step (docs/yade.md).  Its own pool (workqueue) does not.
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")
if "numba" in sys.modules:
    sys.modules["numba"].config.THREADING_LAYER = os.environ["NUMBA_THREADING_LAYER"]
