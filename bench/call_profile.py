"""Where the batch kernel's time goes, instruction by instruction (issue 31, round 5,
docs/BENCHMARKS.md): ``perf`` samples of one kernel call, mapped onto its machine code.

numba's compiled code has no symbols perf can read, so the child process runs the kernel (60
whole 5 s missions at dt = 1e-4, N = 5, one thread, compiled code from the cache), then copies
the executable memory that holds it to a file. The parent reads perf's samples, finds the ones
in that memory, disassembles it (objdump) and prints: the share of the samples in the compiled
code and in libm (by function), and the call sites whose argument passing (the run of moves
before a call) holds the most samples. Needs ``perf`` and ``objdump``. One JSON line.

    python bench/call_profile.py [--sets '{"channel.p_fail": 0.3, "channel.noise_var": 0.5}']
"""

import argparse
import bisect
import collections
import json
import os
import re
import subprocess
import sys
import tempfile

CHILD = """
import json, sys, numba
from conn_maint.cli import bench
from conn_maint.core import config
from conn_maint.sim import kernel
numba.set_num_threads(1)
cfg = config.load(None, {"robots": 5, "dt": 1e-4, "duration": 5.0, **json.loads(sys.argv[1])})
bench._time_batch(cfg, 4, 1)  # loads (or compiles) the kernel before perf's samples count
bench._time_batch(cfg, 60, 1)
(cres,) = kernel.advance.overloads.values()
entry = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
for line in open("/proc/self/maps"):
    span, perms = line.split()[:2]
    lo, hi = (int(x, 16) for x in span.split("-"))
    if "x" in perms and lo <= entry < hi:
        with open("/proc/self/mem", "rb") as mem:
            mem.seek(lo)
            code = mem.read(hi - lo)
        open(sys.argv[2], "wb").write(code)
        print(json.dumps([lo, hi]))
"""

ARGUMENT_MOVE = re.compile(r"(mov|lea|vmov|movz)")


def instructions(code_file: str, lo: int) -> list[list]:
    """[address, text, samples] of every instruction of the dumped code."""
    asm = subprocess.run(
        ["objdump", "-D", "-b", "binary", "-mi386:x86-64", f"--adjust-vma={lo}", code_file],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    found = []
    for line in asm.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\t(?:[0-9a-f]{2} )+\s*\t?(.*)", line)
        if m and m.group(2).strip():
            found.append([int(m.group(1), 16), m.group(2).strip(), 0])
    return found


def samples(perf_data: str) -> list[tuple[int, str, str]]:
    """(instruction pointer, symbol, object) of every perf sample."""
    out = subprocess.run(
        ["perf", "script", "-i", perf_data, "-F", "ip,sym,dso"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    fields = (line.split() for line in out.splitlines())
    return [(int(f[0], 16), " ".join(f[1:-1]), f[-1]) for f in fields if len(f) >= 2]


def call_sites(code: list[list], top: int, total: int) -> list[dict]:
    """The call sites whose argument moves hold the most samples (share: of ``total``)."""
    sites = []
    for k, (address, text, _) in enumerate(code):
        if not text.startswith("call"):
            continue
        j, moves, held = k - 1, 0, 0
        while j > 0 and ARGUMENT_MOVE.match(code[j][1]):
            moves, held, j = moves + 1, held + code[j][2], j - 1
        sites.append(dict(call=hex(address), argument_moves=moves, share=round(held / total, 3)))
    return sorted(sites, key=lambda s: -s["share"])[:top]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", default="{}", help="config overrides, JSON")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        code_file, perf_data = os.path.join(tmp, "code.bin"), os.path.join(tmp, "perf.data")
        child = subprocess.run(
            ["perf", "record", "-q", "-o", perf_data, sys.executable, "-c", CHILD]
            + [args.sets, code_file],
            capture_output=True,
            text=True,
            check=True,
        )
        lo, hi = json.loads(child.stdout.strip().splitlines()[-1])
        code = instructions(code_file, lo)
        where = [c[0] for c in code]
        libm = collections.Counter()
        for ip, symbol, dso in samples(perf_data):
            if lo <= ip < hi:
                code[bisect.bisect_right(where, ip) - 1][2] += 1
            elif "libm" in dso:
                libm[symbol] += 1
    kernel = sum(c[2] for c in code) + sum(libm.values())
    print(
        json.dumps(
            dict(
                sets=json.loads(args.sets),
                kernel_samples=kernel,
                libm_share=round(sum(libm.values()) / kernel, 3),
                libm_functions={f: round(n / kernel, 3) for f, n in libm.most_common(6)},
                call_sites=call_sites(code, 4, kernel),
            )
        )
    )


if __name__ == "__main__":
    main()
