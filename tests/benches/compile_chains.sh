#!/usr/bin/env bash
# Compile times of the generated chain pose controllers alone: for each
# joint count, the module (tests/examples/chain_module.rs) in a crate of its
# own with tfa-runtime and libm, built in release (opt-level 3, debuginfo
# 1) and in debug (the dev profile, full debug info; no RUST_MIN_STACK).
# The dependencies are built first, so the times are the module's.
#   bash tests/benches/compile_chains.sh [6 12 24 48]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "${work}"' EXIT
sizes=("$@")
[ "${#sizes[@]}" -gt 0 ] || sizes=(6 12 24 48)
mkdir -p "${work}/src"
cat > "${work}/Cargo.toml" <<TOML
[package]
name = "chain-compile"
version = "0.1.0"
edition = "2024"
publish = false
[dependencies]
tfa-runtime = { path = "${root}/runtime", default-features = false }
libm = "0.2"
[workspace]
[profile.release]
debug = 1
TOML
cp "${root}/Cargo.lock" "${work}/Cargo.lock"
export CARGO_TARGET_DIR="${work}/target"
printf '#![no_std]\n' > "${work}/src/lib.rs"
(cd "${work}" && cargo build -q --release && cargo build -q)
echo "| joints | lets (evaluate functions) | release | debug | peak memory (release) |"
echo "| --- | --- | --- | --- | --- |"
for n in "${sizes[@]}"; do
  info="$(cd "${root}" && cargo run -q --release -p tfa-tests --example chain_module -- "${n}" "${work}")"
  printf '#![no_std]\n#[allow(dead_code, clippy::all)]\npub mod chain { include!("../chain%s.rs"); }\n' "${n}" > "${work}/src/lib.rs"
  rel="$( { /usr/bin/time -f '%e %M' bash -c "cd '${work}' && cargo build -q --release" ; } 2>&1 | tail -1)"
  dbg="$( { /usr/bin/time -f '%e %M' bash -c "cd '${work}' && cargo build -q" ; } 2>&1 | tail -1)"
  lets="$(echo "${info}" | sed -E 's/.*: ([0-9]+) lets in ([0-9]+) .*/\1 (\2)/')"
  echo "| ${n} | ${lets} | ${rel%% *} s | ${dbg%% *} s | $(( ${rel##* } / 1024 )) MB |"
done
