#!/usr/bin/env bash
# MPI, PETSc and petsc4py into the project's .venv, for the PETSc backend (`make mpi`).
#
# PETSC_DIR set (a cluster's PETSc module, your own build): that PETSc is used.
# Otherwise, as root on Debian/Ubuntu: Debian's petsc-dev (PETSc with hypre and MUMPS,
# OpenMPI) is installed from the distribution.  petsc4py is then built against it; its
# version must match PETSc's major.minor.
set -euo pipefail
PY=${1:-.venv/bin/python}
if [ -z "${PETSC_DIR:-}" ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq petsc-dev >/dev/null
    fi
    PETSC_DIR=$(ls -d /usr/lib/petscdir/petsc*/*-real 2>/dev/null | head -1 || true)
    if [ -z "$PETSC_DIR" ]; then
        echo "no PETSc found: install PETSc (Debian: apt-get install petsc-dev, as root) or set PETSC_DIR" >&2
        exit 2
    fi
fi
export PETSC_DIR PETSC_ARCH=${PETSC_ARCH:-}
H="$PETSC_DIR/${PETSC_ARCH:+$PETSC_ARCH/}include/petscversion.h"
[ -f "$H" ] || H="$PETSC_DIR/include/petscversion.h"
MAJOR=$(awk '/define PETSC_VERSION_MAJOR/ {print $3}' "$H")
MINOR=$(awk '/define PETSC_VERSION_MINOR/ {print $3}' "$H")
echo "PETSc $MAJOR.$MINOR at $PETSC_DIR"
"$PY" -m pip install -q wheel setuptools "cython<3.1" mpi4py
"$PY" -m pip install -q --no-build-isolation "petsc4py==$MAJOR.$MINOR.*"
"$PY" -c "import petsc4py; petsc4py.init(); from petsc4py import PETSc; print('petsc4py', petsc4py.__version__, 'with PETSc', PETSc.Sys.getVersion())"
