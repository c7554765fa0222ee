#!/usr/bin/env bash
# Builds the test firmware (embedded/m4f) and runs it on an emulated
# Cortex-M4F: QEMU's mps2-an386 with semihosting, `-icount shift=0` (the
# virtual clock counts instructions). Prints the flash and RAM figures and
# the firmware's lines; fails (non-zero) on any output that differs from the
# host's, on a timeout and on a QEMU error. Installs what it needs if it is
# missing (rustup target, Debian's qemu-system-arm and binutils-arm-none-eabi).
# No interaction: runs as is under CI=true. See embedded/README.md.
set -euo pipefail
cd "$(dirname "$0")/m4f"

target=thumbv7em-none-eabihf
trap 'echo "embedded/run.sh FAILED at: ${BASH_COMMAND}" >&2' ERR

apt_install() {
  local sudo=()
  if [ "$(id -u)" != 0 ]; then sudo=(sudo); fi
  if [ -z "${apt_updated:-}" ]; then
    "${sudo[@]}" apt-get update -q
    apt_updated=1
  fi
  DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -q "$@"
}

if ! rustup target list --installed 2>/dev/null | grep -qx "${target}"; then
  rustup target add "${target}"
fi
if ! command -v qemu-system-arm >/dev/null; then
  apt_install qemu-system-arm
fi
if command -v arm-none-eabi-size >/dev/null; then
  size_tool=arm-none-eabi-size
else
  apt_install binutils-arm-none-eabi
  size_tool=arm-none-eabi-size
fi
qemu-system-arm --version | head -1

cargo build --release --target "${target}"
elf="${CARGO_TARGET_DIR:-target}/${target}/release/tfa-m4f"
test -f "${elf}" || { echo "no firmware at ${elf}" >&2; exit 1; }

"${size_tool}" "${elf}"
read -r text data bss < <("${size_tool}" "${elf}" | awk 'NR == 2 { print $1, $2, $3 }')
echo "flash (text + data): $((text + data)) bytes; RAM (data + bss): $((data + bss)) bytes" \
  "(statics only: the stack of a tick and the controllers come on top, see below)"

log="$(mktemp)"
if timeout 300 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
  -semihosting-config enable=on,target=native -icount shift=0 -kernel "${elf}" \
  < /dev/null 2>&1 | tee "${log}"; then
  status=0
else
  status="${PIPESTATUS[0]}"
fi
if [ "${status}" = 124 ]; then
  echo "the firmware did not finish within 300 s (QEMU killed)" >&2
  exit 1
fi
if [ "${status}" != 0 ]; then
  echo "QEMU exited with status ${status}: a mismatch, a fault or a QEMU error (above)" >&2
  exit 1
fi
# Belt and braces: exit status 0 must come with the firmware's own verdict.
for line in "contour_scenario2: 100/100 states bitwise equal" \
            "contour_scenario2_f32: 100/100 states bitwise equal" \
            "panda_reach: 100/100 states bitwise equal" "embedded: OK"; do
  grep -q "^${line}" "${log}" || { echo "missing in the output: ${line}" >&2; exit 1; }
done
rm -f "${log}"

# No panic path in the machine code of a tick: the call graph of the linked
# firmware from each generated `step` reaches no panic function (and no
# indirect call it cannot follow). The checker must see the panic paths the
# firmware's own main has (formatting, sorting), or it proves nothing.
echo "no panic path from the generated ticks (call graph of the linked firmware):"
python3 ../no_panic.py "${elf}" "contour_scenario2::Controller::step" \
  "contour_scenario2_f32::Controller::step" "panda_reach::Controller::step"
if python3 ../no_panic.py "${elf}" "tfa_m4f::__cortex_m_rt_main" > /dev/null; then
  echo "no_panic.py found no panic path from the firmware's main, which has some: the check is broken" >&2
  exit 1
fi
