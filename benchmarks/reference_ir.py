"""The floating-point code a kernel compiles to for the reference target, per function, without running it.

    PYTHONPATH=<tree>/src python benchmarks/reference_ir.py --out A.json [--entry run_batch] [--pair elfiqi:elfiqi]
    python benchmarks/reference_ir.py --compare A.json B.json

The identity fixtures hold the bits of code compiled for ``skylake-avx512`` (src/shepherding/_target.py) and skip
on a host that cannot run it (AVX2 only, ARM). There this script still tells whether a change keeps the reference
build's floating-point operations: it compiles one entry point of a (flock, strategy) pair for ``skylake-avx512``
with the AVX-512 features, in a cache folder of its own, and never calls it. For each function of the optimised
LLVM IR it records a digest of the whole body and of its floating-point instructions in order (``fadd``, ``fmul``,
``fcmp``, ``select`` of floats, conversions, ``llvm.fma``/``sqrt`` and the like), after renaming what changes
from one compile to the next (Numba's serial numbers in symbols and variables, block labels, addresses).
``--compare`` lists the functions whose floating-point instructions differ between two trees. Same
instructions in the same order, with the same operands' names, is the same arithmetic: the bits do not move.
(The machine code's register allocation varies between two compiles of the same tree, so the IR is compared,
not the assembly.) It checks the IR, not the run: a change it passes should still meet the identity fixtures on
a host that runs them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import sys
import tempfile
from pathlib import Path

FEATURES = (
    "avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx2", "avx", "fma", "f16c", "bmi", "bmi2", "lzcnt",
    "movbe", "popcnt", "sse4.2", "sse4.1", "ssse3", "sse3", "sse2", "sse", "adx", "xsave", "cx16", "sahf", "aes",
    "pclmul", "rdrnd", "fsgsbase", "prfchw", "xsavec", "xsaveopt", "xsaves", "clflushopt", "clwb", "rdseed",
    "invpcid",
)  # fmt: skip
FP = re.compile(
    r"\b(fadd|fsub|fmul|fdiv|frem|fneg|fcmp|sitofp|uitofp|fptosi|fptoui|fpext|fptrunc)\b"
    r"|@llvm\.(fma|fmuladd|sqrt|exp|log|pow|minnum|maxnum|fabs|floor|ceil|copysign|vector\.reduce\.f)"
    r"|select .*(double|float)"
)


def _normalise(line: str) -> str:
    line = re.sub(r"(__gufunc__\.)?_ZN[0-9A-Za-z_.$]+", "SYM", line)
    line = re.sub(r"0x[0-9a-f]{6,}", "ADDR", line)
    line = re.sub(r"_v\d+", "_vN", line)
    line = re.sub(r"\bB\d+", "B", line)
    return line.rstrip()


def _name(define: str) -> str:
    """A readable, compile-independent name from a ``define`` line: the mangled name's path and function."""
    m = re.search(r'@"?([^"( ]+)', define)
    name = m.group(1) if m else define
    at = name.find("_ZN")
    if at < 0:
        return name[:80]
    i, path = at + 3, []
    while i < len(name) and name[i].isdigit():  # <length><text>, until Numba's B<n>v<serial> suffix
        j = i
        while name[j].isdigit():
            j += 1
        word = name[j : j + int(name[i:j])]
        path.append(re.sub(r"(_[0-9a-f]{16,}|_0x[0-9a-f]+|_?H?B\d+v\d+\w*)$", "", word))
        i = j + len(word)
    prefix = name[:at].rstrip(".")
    return ".".join(([prefix] if prefix else []) + path) or name[:80]


def digest(ir: str) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    body: list[str] | None = None
    name = ""
    for line in ir.splitlines():
        if line.startswith("define "):
            name, body = _name(line), []
        elif body is not None and line.startswith("}"):
            fp = [ln for ln in body if FP.search(ln)]
            key, k = name, 1
            while key in out:
                k += 1
                key = f"{name}#{k}"
            out[key] = {
                "ir": hashlib.sha256("\n".join(body).encode()).hexdigest()[:16],
                "fp": hashlib.sha256("\n".join(fp).encode()).hexdigest()[:16],
                "fp_count": str(len(fp)),
            }
            body = None
        elif body is not None:
            body.append(_normalise(line))
    return out


def record(entry: str, pair: str, out: str) -> None:
    os.environ["NUMBA_CPU_NAME"] = "skylake-avx512"
    os.environ["NUMBA_CPU_FEATURES"] = ",".join("+" + f for f in FEATURES)
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="reference-ir-")
    from shepherding import registry
    from shepherding.kernels import entry_signatures, kernel_for

    flock, strategy = pair.split(":")
    module = kernel_for(registry.flock(flock), registry.strategy(strategy))
    sig = entry_signatures("float64", (entry,))[entry]
    fn = getattr(module, entry)
    fn.compile(sig)
    funcs = digest(fn.inspect_llvm(sig))
    with open(out, "w", encoding="utf-8") as f:
        json.dump({"entry": entry, "pair": pair, "functions": funcs}, f, indent=1, sort_keys=True)
    print(f"{len(funcs)} functions of {pair} {entry} (skylake-avx512) -> {out}")


def compare(a_path: str, b_path: str) -> int:
    a, b = (json.loads(Path(p).read_text(encoding="utf-8")) for p in (a_path, b_path))
    fa, fb = a["functions"], b["functions"]
    moved = 0
    for name in sorted(set(fa) | set(fb)):
        x, y = fa.get(name), fb.get(name)
        if x is None or y is None:
            print(f"{'only in ' + (a_path if y is None else b_path):<40} {name}")
            continue
        if x["fp"] != y["fp"]:
            moved += 1
            verdict = f"FLOATING-POINT CODE DIFFERS ({x['fp_count']} -> {y['fp_count']} instructions)"
        else:
            verdict = "same IR" if x["ir"] == y["ir"] else f"same floating-point code ({x['fp_count']}), other IR"
        print(f"{verdict:<40} {name}")
    print(f"{moved} function(s) with other floating-point code")
    return 1 if moved else 0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", help="write this tree's digests here")
    p.add_argument("--entry", default="run_batch", help="run_batch (simulate) or advance_batch (the stepping core)")
    p.add_argument("--pair", default="elfiqi:elfiqi", help="flock:strategy")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two recorded digests")
    args = p.parse_args()
    if args.compare:
        sys.exit(compare(*args.compare))
    if not args.out:
        p.error("give --out (record) or --compare A B")
    record(args.entry, args.pair, args.out)


if __name__ == "__main__":
    main()
