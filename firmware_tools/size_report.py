"""Flash, static RAM and worst-case stack of an AVR ELF against the ATmega2560's 256 KB / 8 KB.

    make -C firmware avr
    python3 -m firmware_tools.size_report firmware/build/avr/rover_core.elf
        [--ram-budget-pct 50] [--su-dir DIR]

Flash = .text + .data (the initialisers live in flash), static RAM = .data + .bss + .noinit
(what avr-size -C calls Program and Data). With --su-dir (the objects' -fstack-usage files) it
also bounds the stack: every function's frame (GCC's .su figure, return address included; for
the hand-written libgcc/libm routines without one, their pushes and `rcall .+0` allocations in
the disassembly) added up along the deepest call chain from main, plus the deepest interrupt
handler (they do not nest). A bound, not a measurement: it counts paths the code never takes
(the bench in simavr measures the high-water mark of one run).

Prints the human lines, the largest RAM symbols, and one JSON line; exits 1 when static RAM
exceeds the budget (default 50 % of 8192 bytes, the rest is left to the stack) or static RAM
plus the stack bound exceeds the RAM, or when the ELF holds the MAVLink library's per-channel
tables (m_mavlink_*: 300 B a channel; the firmware passes its own status instead); 2 when the
ELF cannot be read.
"""

from __future__ import annotations

import argparse
import bisect
import json
import re
import subprocess
import sys
from pathlib import Path

# flash bytes, RAM bytes, bytes a call pushes (the return address: 3 on a 22-bit PC)
MCUS = {"atmega2560": (256 * 1024, 8 * 1024, 3)}


def sections(size_tool: str, elf: str) -> dict[str, int]:
    """Section sizes from `avr-size -A` (SysV format: name, size, address)."""
    text = subprocess.run([size_tool, "-A", elf], check=True, capture_output=True, text=True).stdout
    out: dict[str, int] = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0].startswith(".") and parts[1].isdigit():
            out[parts[0]] = int(parts[1])
    return out


def ram_symbols(nm_tool: str, elf: str) -> list[tuple[str, int]]:
    """The .data/.bss symbols (avr-nm -S), largest first."""
    try:
        text = subprocess.run(
            [nm_tool, "-S", "--size-sort", "-r", elf], check=True, capture_output=True, text=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return []
    syms = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "bBdD":
            syms.append((parts[3], int(parts[1], 16)))
    return syms


# ---- worst-case stack ------------------------------------------------------------------------

INSN = re.compile(r"^\s*([0-9a-f]+):\t(?:[0-9a-f]{2} )+\s*\t(\S+)\s*([^;]*)(?:;\s*0x([0-9a-f]+))?")
HEADER = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
FRAME_ALLOC = re.compile(r"r28, 0x([0-9a-f]+)", re.I)  # sbiw/subi r28, N after in r28, SPL
FRAME_ALLOC_HIGH = re.compile(r"r29, 0x([0-9a-f]+)", re.I)  # sbci r29, N right after subi r28


def stack_usage(su_dir: Path) -> dict[str, tuple[int, str]]:
    """GCC's -fstack-usage figures by function name: (bytes, qualifier). A static function that
    two sources both define keeps the larger figure."""
    out: dict[str, tuple[int, str]] = {}
    for path in sorted(su_dir.glob("*.su")):
        for line in path.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) != 3:
                continue
            name = parts[0].rsplit(":", 1)[-1]
            size, qual = int(parts[1]), parts[2]
            if name not in out or size > out[name][0]:
                out[name] = (size, qual)
    return out


def disassembly(objdump: str, elf: str) -> dict[str, dict]:
    """Per code symbol: its address, the instructions' mnemonics, and its control transfers
    (kind, target address)."""
    text = subprocess.run([objdump, "-d", elf], check=True, capture_output=True, text=True).stdout
    funcs: dict[str, dict] = {}
    cur = None
    for line in text.splitlines():
        h = HEADER.match(line)
        if h:
            cur = {"addr": int(h.group(1), 16), "ops": [], "xfer": []}
            funcs[h.group(2)] = cur
            continue
        m = INSN.match(line)
        if not m or cur is None:
            continue
        op, args, target = m.group(2), m.group(3).strip(), m.group(4)
        cur["ops"].append((op, args))
        if target and (op in ("call", "rcall", "jmp", "rjmp") or op.startswith("br")):
            if op == "rcall" and args == ".+0":
                continue  # pushes the PC as a 3-byte stack allocation, counted as a frame
            cur["xfer"].append(("call" if op.endswith("call") else "jump", int(target, 16)))
    return funcs


def asm_frame(ops: list[tuple[str, str]], pc_bytes: int) -> int:
    """Stack a routine without a .su figure takes: its return address, every push, every
    `rcall .+0`, and a frame pointer allocation (in r28, SPL; sbiw/subi r28, N)."""
    size = pc_bytes
    saw_spl = False
    high_byte_next = False
    for op, args in ops:
        if op == "push":
            size += 1
        elif op == "rcall" and args == ".+0":
            size += pc_bytes
        elif op == "in" and args.startswith("r28, 0x3d"):
            saw_spl = True
        elif saw_spl and op in ("sbiw", "subi") and args.startswith("r28,"):
            m = FRAME_ALLOC.search(args)
            size += int(m.group(1), 16) if m else 0
            saw_spl = False
            high_byte_next = op == "subi"
        elif high_byte_next and op == "sbci" and args.startswith("r29,"):
            m = FRAME_ALLOC_HIGH.search(args)
            size += 256 * int(m.group(1), 16) if m else 0
            high_byte_next = False
        else:
            high_byte_next = False
    return size


def stack_bound(objdump: str, elf: str, su_dir: Path, pc_bytes: int) -> dict:
    """Deepest stack from main and from the interrupt handlers, with the chains that reach it."""
    su = stack_usage(su_dir)
    funcs = disassembly(objdump, elf)
    names = sorted((f["addr"], n) for n, f in funcs.items())
    starts = [a for a, _ in names]

    def owner(addr: int) -> str:
        return names[bisect.bisect_right(starts, addr) - 1][1]

    notes: set[str] = set()
    frame: dict[str, int] = {}
    for name, f in funcs.items():
        if name in su:
            size, qual = su[name]
            if "dynamic" in qual and "bounded" not in qual:
                notes.add(f"{name}: unbounded dynamic stack (alloca/VLA): not counted")
            frame[name] = size
        else:
            frame[name] = asm_frame(f["ops"], pc_bytes)
        for op, _ in f["ops"]:
            if op in ("icall", "eicall"):
                notes.add(f"{name}: indirect call, callee not counted")
            elif op in ("ijmp", "eijmp") and name != "__tablejump2__":
                notes.add(f"{name}: indirect jump, target not counted")

    memo: dict[str, tuple[int, list[str]]] = {}
    active: set[str] = set()

    def depth(name: str) -> tuple[int, list[str]]:
        if name in memo:
            return memo[name]
        active.add(name)
        own = frame[name]
        best, chain = own, [name]
        for kind, target in funcs[name]["xfer"]:
            callee = owner(target)
            if callee == name:
                continue
            if callee in active:
                # compiled code calling back up its chain recurses; the assembler float
                # routines share tails (a branch into another's middle), counted once
                if kind == "call" and name in su and callee in su:
                    notes.add(f"{name} -> {callee}: recursion, bounded once")
                continue
            d, c = depth(callee)
            # a call nests the callee's frame in ours; a jump from compiled code leaves after
            # the epilogue (sibling call); a jump between assembler routines may keep pushes
            if kind == "call" or name not in su:
                d += own if kind == "call" else own - pc_bytes
            if d > best:
                best, chain = d, [name, *c]
        active.discard(name)
        memo[name] = (best, chain)
        return memo[name]

    main_depth, main_chain = depth("main")
    isrs = [n for n in funcs if re.fullmatch(r"__vector_\d+", n)]
    isr_depth, isr_chain = max((depth(n) for n in isrs), default=(0, []))
    return {
        "main": main_depth,
        "main_chain": main_chain,
        "isr": isr_depth,
        "isr_chain": isr_chain,
        "total": main_depth + isr_depth,
        "notes": sorted(notes),
    }


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("elf")
    ap.add_argument("--mcu", default="atmega2560", choices=sorted(MCUS))
    ap.add_argument("--ram-budget-pct", type=float, default=50.0)
    ap.add_argument("--su-dir", type=Path, help="the objects' -fstack-usage files: bound the stack")
    ap.add_argument("--size-tool", default="avr-size")
    ap.add_argument("--nm-tool", default="avr-nm")
    ap.add_argument("--objdump-tool", default="avr-objdump")
    args = ap.parse_args(argv)

    flash_total, ram_total, pc_bytes = MCUS[args.mcu]
    try:
        sec = sections(args.size_tool, args.elf)
        stack = (
            stack_bound(args.objdump_tool, args.elf, args.su_dir, pc_bytes) if args.su_dir else None
        )
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"size_report: cannot read {args.elf}: {exc}", file=sys.stderr)
        return 2
    if stack is not None and not any(args.su_dir.glob("*.su")):
        print(f"size_report: no .su files in {args.su_dir}", file=sys.stderr)
        return 2
    text, data = sec.get(".text", 0), sec.get(".data", 0)
    bss, noinit = sec.get(".bss", 0), sec.get(".noinit", 0)
    flash = text + data
    ram = data + bss + noinit
    budget = int(ram_total * args.ram_budget_pct / 100.0)
    syms = ram_symbols(args.nm_tool, args.elf)
    channel_tables = [(n, b) for n, b in syms if n.startswith("m_mavlink_")]
    problems = []
    if ram > budget:
        problems.append(
            f"static RAM {ram} B exceeds the budget of {budget} B "
            f"({args.ram_budget_pct:g} % of {ram_total} B)"
        )
    if flash > flash_total:
        problems.append(f"flash {flash} B exceeds {flash_total} B")
    if stack is not None and ram + stack["total"] > ram_total:
        problems.append(
            f"static RAM {ram} B + worst-case stack {stack['total']} B exceed {ram_total} B"
        )
    if channel_tables:
        problems.append(
            "the MAVLink library's channel tables are linked in ("
            + ", ".join(f"{n} {b} B" for n, b in channel_tables)
            + "): a *_pack/_send/parse_char call without _status/_buffer"
        )

    print(f"avr size: {args.elf} ({args.mcu})")
    print(
        f"  flash      {flash:6d} B  {100.0 * flash / flash_total:5.2f} % of {flash_total} B"
        f"  (.text {text} + .data {data})"
    )
    print(
        f"  static RAM {ram:6d} B  {100.0 * ram / ram_total:5.2f} % of {ram_total} B"
        f"  (.data {data} + .bss {bss} + .noinit {noinit});"
        f" budget {budget} B ({args.ram_budget_pct:g} %): {'OK' if ram <= budget else 'OVER'}"
    )
    if stack is not None:
        free = ram_total - ram - stack["total"]
        print(
            f"  stack      {stack['total']:6d} B  worst case: main {stack['main']} B"
            f" + interrupt {stack['isr']} B; {free} B of RAM never used"
        )
        print("    deepest: " + " > ".join(stack["main_chain"]))
        for note in stack["notes"]:
            print(f"    ({note})")
    if syms:
        print("  largest static RAM symbols: " + ", ".join(f"{s} {n} B" for s, n in syms[:8]))
    result = {
        "elf": args.elf,
        "mcu": args.mcu,
        "flash_bytes": flash,
        "flash_total_bytes": flash_total,
        "flash_pct": round(100.0 * flash / flash_total, 2),
        "ram_static_bytes": ram,
        "ram_total_bytes": ram_total,
        "ram_static_pct": round(100.0 * ram / ram_total, 2),
        "ram_budget_bytes": budget,
        "sections": {"text": text, "data": data, "bss": bss, "noinit": noinit},
        "ram_symbols": dict(syms[:8]),
    }
    if stack is not None:
        result["stack_bound_bytes"] = stack["total"]
        result["stack_bound"] = stack
        result["ram_unused_worst_case_bytes"] = ram_total - ram - stack["total"]
    result["ok"] = not problems
    print(json.dumps(result))
    for p in problems:
        print(f"size_report: FAIL: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
