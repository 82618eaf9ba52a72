"""QD grasp detection and clutter clearing: the computing half (pure numpy/torch, no simulator)."""
import os as _os

# numba's OpenMP worker threads otherwise spin between parallel regions, stealing one of this
# machine's two cores from the (single-threaded) simulation and from other jobs; a user can
# still set the variable to anything else before importing the package.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# numba would try TBB first and warn that the installed one is too old; OpenMP is what we use.
_os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")

__version__ = "0.1.0"
