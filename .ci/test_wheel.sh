#!/usr/bin/env bash
# Test a built wheel as a user without Rust gets it: installed into a clean virtual environment
# with the Rust toolchain off PATH, it imports, runs a tiny built-in scene (.ci/smoke_wheel.py),
# passes the Python test suite, and builds the documentation site strictly.
#   bash .ci/test_wheel.sh dist/activefiber-*.whl
set -euo pipefail
cd "$(dirname "$0")/.."
wheel="$(realpath "$1")"
root="$PWD"
clean="$(mktemp -d)"
trap 'rm -rf "$clean"' EXIT
PATH="$(printf %s "$PATH" | tr : '\n' | grep -v -e '/\.cargo/bin' -e '/\.rustup' | paste -sd: -)"
export PATH
if command -v cargo || command -v rustc; then
  echo "a Rust toolchain is still on PATH" >&2
  exit 1
fi
python3 -m venv "$clean/venv"
# shellcheck disable=SC1091
. "$clean/venv/bin/activate"
python -m pip install --quiet --upgrade pip
pip install --quiet "$wheel[test,docs]"
(cd "$clean" && python "$root/.ci/smoke_wheel.py")
pytest
mkdocs build --strict --site-dir "$clean/site"
