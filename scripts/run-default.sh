#!/usr/bin/env bash
# One command for a new machine: install what is missing, then run the embedded default case.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
cd "$here"
exec .venv/bin/sphflume run "$@"
