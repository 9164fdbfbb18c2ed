#!/usr/bin/env bash
# Install pldem and everything it needs on a fresh Debian 12 machine.
#   bash scripts/install.sh          # system libraries + pldem[cholmod]
#   bash scripts/install.sh --test   # ... plus the test tools (ParaView, xvfb, pytest, Sphinx, ...) and PETSc
#   bash scripts/install.sh --petsc  # ... plus PETSc/MPI (petsc-dev, petsc4py, mpi4py): pldem.parallel
set -euo pipefail
cd "$(dirname "$0")/.."
want_test=0
want_petsc=0
for arg in "$@"; do
  case "$arg" in
    --test) want_test=1; want_petsc=1 ;;  # the PETSc/MPI tests must run (not skip) in CI
    --petsc) want_petsc=1 ;;
    *) echo "usage: bash scripts/install.sh [--test] [--petsc]" >&2; exit 2 ;;
  esac
done

SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
# SuiteSparse 5.12 (Debian) pairs with scikit-sparse<0.5; OpenBLAS (pthread) makes CHOLMOD's
# supernodal factorisation ~3.6x faster than the reference BLAS.
pkgs=(libsuitesparse-dev libopenblas0-pthread)
# paraview + xvfb for the ParaView test; the X/GL libraries the gmsh wheel loads (.geo meshing)
# (pvpython is in python3-paraview and xvfb-run needs xauth: both only recommended, so named)
[ "$want_test" = 1 ] && pkgs+=(paraview python3-paraview xvfb xauth libglu1-mesa libxcursor1
                               libxft2 libxinerama1 libopengl0)
# Debian's PETSc 3.18 is built with Open MPI, MUMPS and PT-Scotch; openmpi-bin has mpirun
[ "$want_petsc" = 1 ] && pkgs+=(petsc-dev openmpi-bin)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  $SUDO apt-get update
  # with recommends: that is how the ParaView stack (GL drivers for Xvfb) was verified
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y "${missing[@]}"
fi

if [ "$want_petsc" = 1 ]; then
  # petsc4py must be built against the system PETSc (no wheel for it): PETSC_DIR from the
  # Debian layout, the petsc4py release matching the Debian PETSc version, Cython < 3 (the
  # 3.18 sources do not build with Cython 3), no build isolation so that the pinned Cython
  # and the installed numpy are the ones used.  Skipped when already importable.
  if ! python3 -c "import petsc4py; petsc4py.init(); from petsc4py import PETSc" 2>/dev/null; then
    petsc_dir=$(ls -d /usr/lib/petscdir/petsc*/*-real 2>/dev/null | sort -V | tail -n 1)
    [ -n "$petsc_dir" ] || { echo "install.sh: no PETSc under /usr/lib/petscdir" >&2; exit 1; }
    petsc_version=$(dpkg-query -W -f='${Version}' petsc-dev | sed 's/[+~-].*//')
    python3 -m pip install "cython<3" wheel setuptools numpy
    PETSC_DIR="$petsc_dir" python3 -m pip install --no-build-isolation "petsc4py==${petsc_version}"
  fi
  # mpi4py must talk to the same MPI as PETSc: a wheel that loads another MPI is rebuilt
  if ! python3 -c "from mpi4py import MPI; assert 'Open MPI' in MPI.Get_library_version()" \
      2>/dev/null; then
    python3 -m pip install --no-binary mpi4py --force-reinstall "mpi4py>=3.1"
  fi
fi

extras="cholmod"
[ "$want_test" = 1 ] && extras="cholmod,test,docs"  # docs: the Sphinx build is a test
[ "$want_petsc" = 1 ] && extras="${extras},petsc"
python3 -m pip install --upgrade-strategy only-if-needed -e ".[${extras}]"
python3 -c "import pldem.linear_solvers as s; assert s.cholmod_available(), 'CHOLMOD did not install'"
if [ "$want_petsc" = 1 ]; then
  python3 -c "from pldem.petsc_solver import has_mumps; assert has_mumps(), 'PETSc without MUMPS'"
fi
