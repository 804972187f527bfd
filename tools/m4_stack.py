"""Worst-case stack per function of a linked Cortex-M image, libm included: ``python -m tools.m4_stack ELF ROOT...``.

``-fstack-usage`` sees only the frames of what it compiles; newlib's libm comes prebuilt. This reads the
image's disassembly (``arm-none-eabi-objdump -d``): each function's frame from its prologue (``push``,
``stmdb sp!``, ``vpush``, ``sub sp``), its callees from ``bl`` and tail-call ``b.w`` instructions, and
prints, for each ROOT, its own frame and the deepest chain below it [bytes]. A tail call is counted as
a call from the caller's frame (an over-estimate by that frame); an indirect call (``blx rN``) is not
followed, and is reported.
"""

from __future__ import annotations

import re
import subprocess
import sys
from functools import lru_cache

_FUNC = re.compile(r"^[0-9a-f]+ <([^>]+)>:$")
_CALL = re.compile(r"\t(?:bl|b\.w|b)\s+[0-9a-f]+ <([^>+]+)>")


def _regs(text: str) -> int:
    n = 0
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"([a-z]+)(\d+)-[a-z]+(\d+)", part)
        n += int(m.group(3)) - int(m.group(2)) + 1 if m else (1 if part else 0)
    return n


def analyse(elf: str) -> tuple[dict[str, int], dict[str, set[str]], set[str]]:
    """Frames [bytes], callees and the functions with an indirect call, by name."""
    dump = subprocess.run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", elf], capture_output=True, text=True,
                          check=True).stdout
    frame: dict[str, int] = {}
    calls: dict[str, set[str]] = {}
    indirect: set[str] = set()
    name = None
    for line in dump.splitlines():
        m = _FUNC.match(line)
        if m:
            name = m.group(1)
            frame[name], calls[name] = 0, set()
            continue
        if name is None or "\t" not in line:
            continue
        op = line.split("\t", 1)[1]
        if m := re.match(r"(?:push|stmdb\s+sp!,)\s*\{([^}]*)\}", op):
            frame[name] += 4 * _regs(m.group(1))
        elif m := re.match(r"vpush\s*\{([^}]*)\}", op):
            size = 8 if m.group(1).strip().startswith("d") else 4
            frame[name] += size * _regs(m.group(1))
        elif m := re.match(r"sub(?:\.w)?\s+sp,\s*(?:sp,\s*)?#(\d+)", op):
            frame[name] += int(m.group(1))
        elif re.match(r"blx\s+r\d+", op):
            indirect.add(name)
        if m := _CALL.search("\t" + op):
            if m.group(1) != name:
                calls[name].add(m.group(1))
    return frame, calls, indirect


def main(argv: list[str]) -> int:
    elf, roots = argv[0], argv[1:]
    frame, calls, indirect = analyse(elf)

    @lru_cache(maxsize=None)
    def depth(f: str, seen: frozenset[str] = frozenset()) -> int:
        below = [depth(c, seen | {f}) for c in calls.get(f, ()) if c not in seen and c in frame]
        return frame.get(f, 0) + max(below, default=0)

    for root in roots:
        if root not in frame:
            print(f"  {root}: not in {elf}")
            continue
        note = " (an indirect call below it is not followed)" if indirect & _reach(root, calls) else ""
        print(f"  {root:28s} frame {frame[root]:4d}, deepest chain {depth(root):4d}{note}")
    return 0


def _reach(root: str, calls: dict[str, set[str]]) -> set[str]:
    seen, todo = set(), [root]
    while todo:
        f = todo.pop()
        if f not in seen:
            seen.add(f)
            todo += list(calls.get(f, ()))
    return seen


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
