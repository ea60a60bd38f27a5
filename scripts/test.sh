#!/usr/bin/env bash
# One command for the whole test suite: install what is missing, build and run the C++ unit
# tests (doctest through CTest), lint (ruff) and type-check (mypy) the package, then pytest
# without the slow-marked runs.
# Extra arguments go to pytest (e.g. `-m slow` for the long physics runs).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
cd "$here"
export PATH="$here/.venv/bin:$PATH"
echo "test: building the C++ unit tests"
cmake -S . -B build/cpp -G Ninja -DCMAKE_BUILD_TYPE=Release -DSPHFLUME_BUILD_TESTS=ON \
  -DSPHFLUME_BUILD_BENCHMARKS=ON -DSPHFLUME_WERROR=ON >/dev/null
cmake --build build/cpp -j 2
ctest --test-dir build/cpp --output-on-failure
echo "test: the same C++ tests built without OpenMP (it is optional at build time)"
cmake -S . -B build/cpp-serial -G Ninja -DCMAKE_BUILD_TYPE=Release -DSPHFLUME_BUILD_TESTS=ON \
  -DSPHFLUME_BUILD_BENCHMARKS=OFF -DSPHFLUME_WERROR=ON -DSPHFLUME_OPENMP=OFF >/dev/null
cmake --build build/cpp-serial -j 2
ctest --test-dir build/cpp-serial --output-on-failure
echo "test: ruff (lint) and mypy (types) on the package"
ruff check python/sphflume tests benchmarks
mypy
echo "test: pytest"
if [ $# -eq 0 ]; then set -- -m "not slow"; fi
python -m pytest "$@"
