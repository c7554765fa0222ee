#!/usr/bin/env python3
"""No panic path in the machine code of a generated tick.

    python3 no_panic.py <elf> <root> [<root> ...]

Disassembles the linked firmware (arm-none-eabi-objdump -d -C), builds the
call graph from direct branches (bl, b, b.w, cbz/cbnz and conditional
branches to another function's symbol: calls and tail calls) and walks it
from every function whose demangled name ends with one of the roots (e.g.
`contour_scenario2::Controller::step`). Prints, per root, how many
functions it reaches and every path to a function whose name contains
`panic` (core::panicking::*, panic_bounds_check, ...); exits 1 if any is
reachable, 2 if a root is missing or the tool fails.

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
BRANCH = re.compile(r"^\s*[0-9a-f]+:\s+(b[a-z.]*|cbn?z)\s+(?:r\d+,\s*)?[0-9a-f]+\s+<(.+?)(\+0x[0-9a-f]+)?>\s*$")
INDIRECT = re.compile(r"^\s*[0-9a-f]+:\s+(blx|bx)\s+(r\d+|ip|r1[0-2])\s*$")


def graph(elf):
    out = subprocess.run(
        ["arm-none-eabi-objdump", "-d", "-C", "--no-show-raw-insn", elf],
        check=True, capture_output=True, text=True,
    ).stdout
    calls, indirect = {}, {}
    current = None
    for line in out.splitlines():
        m = FUNC.match(line)
        if m:
            current = m.group(2)
            calls.setdefault(current, set())
            indirect.setdefault(current, 0)
            continue
        if current is None:
            continue
        m = BRANCH.match(line)
        if m and m.group(2) != current:
            calls[current].add(m.group(2))
            continue
        m = INDIRECT.match(line)
        # `bx lr` is a return.
        if m and m.group(2) != "lr":
            indirect[current] += 1
    return calls, indirect


def main():
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    elf, roots = sys.argv[1], sys.argv[2:]
    try:
        calls, indirect = graph(elf)
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"no_panic.py: {e}", file=sys.stderr)
        return 2
    failed = False
    for root in roots:
        starts = [f for f in calls if f.endswith(root)]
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
        panics = sorted(f for f in parent if "panic" in f)
        blind = sorted(f for f in parent if indirect.get(f, 0))
        print(f"{root}: {len(parent)} functions reachable, {len(panics)} panic functions, "
              f"{len(blind)} with indirect calls")
        for p in panics:
            path, f = [], p
            while f is not None:
                path.append(f)
                f = parent[f]
            print("  panic path: " + " -> ".join(reversed(path)))
        for f in blind:
            print(f"  indirect call in: {f} ({indirect[f]})")
        failed |= bool(panics or blind)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
