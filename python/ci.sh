#!/usr/bin/env bash
# The Python package's CI (issue 17 item 1): fmt and clippy of the python/
# crates, then into a fresh virtual environment `pip install ./python`
# (maturin from PyPI builds the extension module, release profile), pytest,
# numpy and matplotlib; the Rust test vectors
# (tests/examples/python_vectors.rs), the pytest suite against them, and
# the experiment-1 figure example.
# Fails loudly on the first error. Usage: bash python/ci.sh [VENV_DIR]
#
# Shares the main build's target dir (CARGO_TARGET_DIR, default the
# repository's target/): the python/ workspace starts from the main lock
# file and release profile, so the dependencies the main build compiled
# with the same features are reused (pyo3's proc macros turn on features of
# syn, and with them serde's and thiserror's derives, so the crates above
# those are compiled again once for python/).
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
venv="${1:-target/python-venv}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-${repo}/target}"
case "${CARGO_TARGET_DIR}" in /*) ;; *) CARGO_TARGET_DIR="${repo}/${CARGO_TARGET_DIR}" ;; esac

if [ ! -x "${venv}/bin/python" ]; then
  python3 -m venv "${venv}"
fi
py="$(cd "$(dirname "${venv}/bin/python")" && pwd)/python"
# pyo3's build script finds Python through PYO3_PYTHON: the same
# interpreter for maturin and clippy keeps one pyo3 configuration.
export PYO3_PYTHON="${py}"

echo "== fmt and clippy (python/ crates)"
cargo fmt --manifest-path python/Cargo.toml --all --check
cargo clippy --manifest-path python/Cargo.toml --workspace --all-targets --release -q -- -D warnings

echo "== pip install ./python (the README's command)"
"${py}" -m pip install --quiet --disable-pip-version-check ./python pytest matplotlib
"${py}" -c 'import tfa, numpy; print("tfa", tfa.__file__)'

echo "== Rust test vectors (tfa-generated and the Rust interpreter)"
# The example binary of the main workspace's test build (a no-op after
# `cargo test --workspace --release`; the same features, nothing rebuilt).
cargo test --workspace --release --no-run -q
vectors="$(mktemp -d)/vectors.json"
"${CARGO_TARGET_DIR}/release/examples/python_vectors" "${vectors}"

echo "== pytest python/tests"
# Run from outside python/ so that the installed package is imported, not
# the source folder.
(cd "$(mktemp -d)" && TFA_VECTORS="${vectors}" "${py}" -m pytest -q "${repo}/python/tests")

echo "== example: experiment 1's figure"
png="$(mktemp -d)/exp1.png"
"${py}" python/examples/exp1_figure.py "${png}"
test -s "${png}" || { echo "exp1_figure.py wrote no figure" >&2; exit 1; }
echo "python OK"
