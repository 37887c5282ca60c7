#!/usr/bin/env bash
# One-time, idempotent set-up of a Debian 12 machine for this project (run as root).
#
# Everything the project imports comes from Debian: YADE 2023.02a is built against Debian's
# numpy 1.24, so pip never installs into Debian's python and can never replace it (its one use
# here puts VTK's XDMF reader, for the tests, in a folder of its own; see below).  The project
# is made importable by a .pth file in Debian's site directory, which also adds YADE's real
# module folder: the python3-yade package ships a broken link in dist-packages, so without it
# `import yade` fails under /usr/bin/python3.
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
packages=(
    yade
    python3-numpy python3-scipy python3-h5py python3-mpi4py python3-numba
    python3-matplotlib python3-pytest python3-hypothesis
    openmpi-bin
    iproute2      # `ss`, used by the test that no run listens on the network
    python3-vtk9  # VTK readers (those ParaView uses): the tests read our output back with them
    python3-pip   # only to put the vtk wheel's XDMF reader in its own folder (below)
)

missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing from Debian: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

yade_py=/usr/lib/x86_64-linux-gnu/yade-double/py
[ -f "$yade_py/yade/__init__.py" ] || { echo "setup: YADE's python modules not found in $yade_py" >&2; exit 1; }

site_dir=$(/usr/bin/python3 -c 'import site; print(site.getsitepackages()[0])')
mkdir -p "$site_dir"
printf '%s\n%s\n' "$repo_root" "$yade_py" > "$site_dir/invert_abrasion.pth"

# VTK's XDMF 2 reader (vtkXdmfReader, ParaView's "XDMF Reader"), with which the tests read
# run.xdmf back: Debian's python3-vtk9 has none.  The PyPI wheel goes, without its dependencies,
# into a folder of its own that only the tests' child processes put on PYTHONPATH, so Debian's
# numpy and vtk stay as they are.
vtk_xdmf=/opt/vtk-xdmf
if [ ! -d "$vtk_xdmf/vtkmodules" ]; then
    echo "setup: installing the vtk wheel (for its XDMF reader) into $vtk_xdmf"
    /usr/bin/python3 -m pip install -q --root-user-action=ignore --no-deps --target "$vtk_xdmf" 'vtk==9.7.*'
fi
PYTHONPATH=$vtk_xdmf /usr/bin/python3 -c 'from vtkmodules.vtkIOXdmf2 import vtkXdmfReader'

# Prove it: the project and YADE import from Debian's python, with Debian's numpy.
OMP_NUM_THREADS=1 /usr/bin/python3 - <<'PY'
import numpy, scipy, h5py, mpi4py, numba, matplotlib
import fluid, coupling, yade_scripts
from yade import O
assert numpy.__version__.startswith("1.24"), numpy.__version__
print(f"setup: ok (numpy {numpy.__version__}, numba {numba.__version__}, YADE importable, project at {fluid.__path__[0].rsplit('/', 1)[0]})")
PY
