"""MPI start-up (fluid/parallel.launched_ranks): a process no launcher started runs serially
without loading MPI; a launcher whose ranks MPI does not see as one world, or one this code
cannot identify while MPI sees one rank, stops the run with an error that names it (instead of N
serial copies writing over each other's output).  Each case runs in a fresh interpreter, with
the launcher variables of the test's own environment removed."""
import os
import subprocess
import sys

import pytest

from fluid.parallel import _LAUNCHER_HINTS, _LAUNCHER_SIZES

PROBE = """
import sys
from fluid.parallel import LauncherError, launched_ranks
try:
    print(launched_ranks(), "mpi4py" in sys.modules)
except LauncherError as err:
    print("LauncherError:", err)
"""


def probe(**launcher_env):
    env = {key: value for key, value in os.environ.items()
           if key not in _LAUNCHER_SIZES and not key.startswith(_LAUNCHER_HINTS)}
    env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", **launcher_env)
    result = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_without_a_launcher_the_run_is_serial_and_mpi_is_not_loaded():
    assert probe() == "(0, 1) False"


@pytest.mark.parametrize("variable", list(_LAUNCHER_SIZES))
def test_a_launcher_of_another_mpi_fails_loudly(variable):
    """The launcher announces 2 ranks, mpi4py's MPI starts as a singleton (it is not that
    launcher's library): the error names the variable and MPI's count."""
    out = probe(**{variable: "2"})
    assert out.startswith("LauncherError:") and f"{variable}=2" in out and "sees 1" in out, out


def test_an_unidentified_launcher_with_one_mpi_rank_fails_loudly():
    out = probe(PMIX_RANK="0")
    assert out.startswith("LauncherError:") and "cannot identify" in out and "PMIX_RANK" in out, out
