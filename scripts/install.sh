#!/usr/bin/env bash
# Install pldem and everything it needs on a fresh Debian 12 machine.
#   bash scripts/install.sh          # system libraries + pldem[cholmod]
#   bash scripts/install.sh --test   # ... plus the test tools (ParaView, xvfb, pytest, ...)
set -euo pipefail
cd "$(dirname "$0")/.."
want_test=0
[ "${1:-}" = "--test" ] && want_test=1

SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
# SuiteSparse 5.12 (Debian) pairs with scikit-sparse<0.5; OpenBLAS (pthread) makes CHOLMOD's
# supernodal factorisation ~3.6x faster than the reference BLAS.
pkgs=(libsuitesparse-dev libopenblas0-pthread)
[ "$want_test" = 1 ] && pkgs+=(paraview xvfb)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
fi

extras="cholmod"
[ "$want_test" = 1 ] && extras="cholmod,test"
python3 -m pip install --upgrade-strategy only-if-needed -e ".[${extras}]"
python3 -c "import pldem.linear_solvers as s; assert s.cholmod_available(), 'CHOLMOD did not install'"
