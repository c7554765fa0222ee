#!/usr/bin/env python3
"""No panic path in the machine code of a generated tick.

    python3 no_panic.py <elf> <root> [<root> ...]

Disassembles the linked firmware (arm-none-eabi-objdump -d -C), builds the
call graph from direct branches (bl, b, b.w, cbz/cbnz and conditional
branches to another function's symbol: calls and tail calls; functions are
told apart by address, since the instances of a generic function share
their name) and walks it from every function whose demangled name ends
with one of the roots (e.g. `contour_scenario2::Controller::step`). Prints,
per root, how many functions it reaches, their bytes of code (symbol sizes
from arm-none-eabi-nm, shared functions such as memcpy included) and every
path to a function whose name contains `panic` (core::panicking::*,
panic_bounds_check, ...); exits 1 if any is reachable, 2 if a root is
missing or the tool fails.

Indirect calls (blx rN, a register loaded with a function address) cannot
be followed; they are counted and listed per function, and a reachable one
fails the check too, since the tick's code must not depend on what it
cannot be shown to call.
"""
import re
import subprocess
import sys

FUNC = re.compile(r"^([0-9a-f]+) <(.+)>:$")
# A branch with a symbolic target: `<sym>` or `<sym+0x12>`.
BRANCH = re.compile(r"^\s*[0-9a-f]+:\s+(b[a-z.]*|cbn?z)\s+(?:r\d+,\s*)?([0-9a-f]+)\s+<(.+?)(\+0x[0-9a-f]+)?>\s*$")
INDIRECT = re.compile(r"^\s*[0-9a-f]+:\s+(blx|bx)\s+(r\d+|ip|r1[0-2])\s*$")


def graph(elf):
    """Functions by start address: names, direct callees, indirect calls."""
    out = subprocess.run(
        ["arm-none-eabi-objdump", "-d", "-C", "--no-show-raw-insn", elf],
        check=True, capture_output=True, text=True,
    ).stdout
    # By address, not by name: the instances of a generic function (one per
    # type) share their demangled name.
    names, calls, indirect = {}, {}, {}
    current = None
    for line in out.splitlines():
        m = FUNC.match(line)
        if m:
            current = int(m.group(1), 16)
            names[current] = m.group(2)
            calls.setdefault(current, set())
            indirect.setdefault(current, 0)
            continue
        if current is None:
            continue
        m = BRANCH.match(line)
        if m:
            # `<sym+0x12>`: the function that holds the target starts 0x12 before it.
            target = int(m.group(2), 16) - int(m.group(4) or "+0x0", 16)
            if target != current:
                calls[current].add(target)
                names.setdefault(target, m.group(3))
            continue
        m = INDIRECT.match(line)
        # `bx lr` is a return.
        if m and m.group(2) != "lr":
            indirect[current] += 1
    return names, calls, indirect


def code_sizes(elf):
    """Bytes of each function (its symbol's size, literal pools included), by address."""
    out = subprocess.run(
        ["arm-none-eabi-nm", "-S", "--defined-only", elf],
        check=True, capture_output=True, text=True,
    ).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tTwW":
            # Thumb symbols have bit 0 set.
            sizes[int(parts[0], 16) & ~1] = int(parts[1], 16)
    return sizes


def main():
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    elf, roots = sys.argv[1], sys.argv[2:]
    try:
        names, calls, indirect = graph(elf)
        sizes = code_sizes(elf)
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"no_panic.py: {e}", file=sys.stderr)
        return 2
    failed = False
    for root in roots:
        starts = [f for f in calls if names[f].endswith(root)]
        if not starts:
            print(f"{root}: no such function in {elf} (inlined? call it through an #[inline(never)] wrapper)")
            return 2
        # Breadth-first from the root, remembering how each function was reached.
        parent = {s: None for s in starts}
        queue = list(starts)
        while queue:
            f = queue.pop(0)
            for g in sorted(calls.get(f, ())):
                if g not in parent:
                    parent[g] = f
                    queue.append(g)
        panics = sorted((f for f in parent if "panic" in names[f]), key=names.get)
        blind = sorted((f for f in parent if indirect.get(f, 0)), key=names.get)
        code = sum(sizes.get(f, 0) for f in parent)
        print(f"{root}: {len(parent)} functions reachable ({code} bytes of code), "
              f"{len(panics)} panic functions, {len(blind)} with indirect calls")
        for p in panics:
            path, f = [], p
            while f is not None:
                path.append(names[f])
                f = parent[f]
            print("  panic path: " + " -> ".join(reversed(path)))
        for f in blind:
            print(f"  indirect call in: {names[f]} ({indirect[f]})")
        failed |= bool(panics or blind)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
