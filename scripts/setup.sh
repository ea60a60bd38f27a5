#!/usr/bin/env bash
# Installs everything sphflume needs on a Debian machine (as root, or with sudo), into a
# virtual environment at .venv beside this folder. Safe to run again: it only installs what
# is missing. Source it or run it; afterwards `.venv/bin/sphflume` works.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"

need=()
have_header() { [ -e "$1" ]; }
command -v g++ >/dev/null 2>&1 || need+=(g++)
command -v python3 >/dev/null 2>&1 || need+=(python3)
have_header /usr/include/eigen3/Eigen/Core || need+=(libeigen3-dev)
have_header /usr/include/doctest/doctest.h || need+=(doctest-dev)
if command -v python3 >/dev/null 2>&1; then
  python3 -c "import venv, ensurepip" >/dev/null 2>&1 || need+=(python3-venv)
  inc="$(python3 -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
  have_header "$inc/Python.h" || need+=(python3-dev)
fi
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${need[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
echo "setup: building and installing sphflume (C++ engine included; the first build takes ~1 min)"
.venv/bin/python -m pip install -q ".[test]" cmake ninja
echo "setup: done ($(.venv/bin/sphflume --version))"
