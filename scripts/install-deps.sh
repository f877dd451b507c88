#!/usr/bin/env bash
# Installs every Debian package gpmpc needs to build, test, benchmark and plot.
# Idempotent: apt-get skips what is already installed. Run as root (or with sudo available).
set -euo pipefail

packages=(
  build-essential cmake pkg-config git
  libeigen3-dev          # linear algebra (the numerics are Eigen templates)
  libboost-dev           # Boost.Math (header-only): the normal quantile of the chance constraints
  coinor-libipopt-dev    # NMPC reference solver (NL-Taylor, NL-EM); optional: GPMPC_WITH_IPOPT
  libsuitesparse-dev     # CHOLMOD: the sparse QP solver gpmpc::cholmod; optional: GPMPC_WITH_CHOLMOD
  libgtest-dev libgmock-dev  # unit tests
  libbenchmark-dev       # benchmarks
  libsleef-dev           # SLEEF's vector exp, compared with ours in moments_benchmark (optional)
  nlohmann-json3-dev     # model files (gpmpc.gp/1) and JSON output
  libcli11-dev           # command-line parsing of the gpmpc tool
  liblbfgspp-dev         # L-BFGS for marginal-likelihood training
  libopenblas-dev        # LAPACK for the O(N^3) factorisations of training
  python3 python3-matplotlib python3-numpy  # plotting scripts of the examples
  python3-sklearn        # scripts/import_sklearn.py (scikit-learn GP models) and its test
  pybind11-dev python3-pybind11 python3-dev  # the Python package gpmpc (python/, docs/python.md)
  python3-pytest         # the Python package's tests (ctest python_*)
  gawk                   # data generation in the quickstart script
  liborocos-kdl-dev      # rigid-body dynamics of the QArm example (H(q), Coriolis, gravity)
  clang-14 libclang-rt-14-dev  # libFuzzer + sanitizer runtimes of the fuzz preset (fuzz/)
  clang-format-14        # the formatting check of the C++ sources (ctest test clang_format)
  doxygen                # the API reference from the public headers (target docs, ctest api_reference)
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

as_root=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: run as root (missing: ${missing[*]})" >&2; exit 1; }
  as_root=(sudo)
fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${as_root[@]}" apt-get update -qq
"${as_root[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
