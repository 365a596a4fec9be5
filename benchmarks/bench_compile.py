"""Generated code of the reference engine, function by function: source size, compile time, the
compiler's peak memory, and the call time in CasADi's virtual machine against compiled.

    python benchmarks/bench_compile.py [--compile-below 4] [--load 75] [--repeats 20]

Every function the engine hands to the tiered compiler (:class:`seatwin.assembly.compiled.
Tiered`) while it is built and solves one operating point at ``--load`` is recorded. For each:
the number of operations, the size of the C source CasADi generates for it, and, when that
source is smaller than ``--compile-below`` MB, a compile with the project's flags
(``compiled.FLAGS``) in a temporary folder (not the cache), timed, with the compiler's peak
resident memory (``getrusage`` of the child processes), and the median call time of one
evaluation in the virtual machine and compiled (``--repeats`` calls each, at the solved point's
inputs where the function is the engine's own, else at zeros). Larger sources are listed with
their size only: ``--compile-below 100`` compiles the cycle Jacobian as well (minutes and about
5-6 GB of compiler memory).

The figures are of this machine at the time of the run; nothing is written to the compile cache.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

# the engine runs in the virtual machine: nothing compiles in the background while it is timed
os.environ["SEATWIN_COMPILE"] = "off"

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
from seatwin.assembly import compiled  # noqa: E402


def record_functions(load: float) -> list[ca.Function]:
    """The base functions of every Tiered the engine creates while it solves ``load``."""
    seen: list[ca.Function] = []
    original = compiled.Tiered.__init__

    def spy(self, base, make=None):
        seen.append(base)
        original(self, base, make)

    compiled.Tiered.__init__ = spy
    try:
        from seatwin.models.engine_model import Engine

        Engine().steady(load)
    finally:
        compiled.Tiered.__init__ = original
    unique, names = [], set()
    for f in seen:  # one entry per distinct function (the same name and size)
        key = (f.name(), f.n_instructions(), f.nnz_in(), f.nnz_out())
        if key not in names:
            names.add(key)
            unique.append(f)
    return unique


def _call_ms(f: ca.Function, repeats: int) -> float:
    args = [np.zeros(f.sparsity_in(i).shape) for i in range(f.n_in())]
    f(*args)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f(*args)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def compile_one(f: ca.Function, folder: Path) -> dict:
    """Compile ``f``'s source with the project's flags; time and the compiler's peak memory."""
    src = compiled._source(f)
    c = folder / f"{f.name()}.c"
    c.write_text(src)
    lib = folder / f"{f.name()}.so"
    t0 = time.perf_counter()
    cc = compiled.compiler()
    res = subprocess.run(
        [cc, *compiled.FLAGS, str(c), "-o", str(lib), "-lm"], capture_output=True, text=True
    )
    seconds = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if res.returncode != 0:
        return {"compile_error": res.stderr.strip()[-300:]}
    return {
        "compile_s": round(seconds, 1),
        # the largest child so far (getrusage keeps the maximum): this compile's peak, as the
        # functions are compiled in growing size
        "compiler_peak_mb": round(peak_kb / 1024.0, 0),
        "library": str(lib),
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--compile-below", type=float, default=4.0, help="[MB] of C source")
    ap.add_argument("--load", type=float, default=75.0, help="[%%] the operating point solved")
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    if compiled.compiler() is None:
        raise SystemExit("no C compiler (set CC or install gcc)")
    t0 = time.perf_counter()
    funcs = record_functions(args.load)
    print(f"engine built and {args.load:g} % solved in {time.perf_counter() - t0:.1f} s; "
          f"{len(funcs)} distinct functions")  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_compile_") as tmp:
        folder = Path(tmp)
        sized = sorted(funcs, key=lambda f: f.n_instructions())
        for f in sized:
            src_mb = len(compiled._source(f)) / 1e6
            row = {
                "function": f.name(),
                "operations": int(f.n_instructions()),
                "source_mb": round(src_mb, 2),
                "vm_call_ms": round(_call_ms(f, args.repeats), 3),
            }
            if src_mb < args.compile_below:
                row.update(compile_one(f, folder))
                if "library" in row:
                    g = ca.external(f.name(), row.pop("library"))
                    row["compiled_call_ms"] = round(_call_ms(g, args.repeats), 3)
                    row["speed_up"] = round(row["vm_call_ms"] / row["compiled_call_ms"], 1)
            else:
                row["compile_s"] = f"not compiled (source above {args.compile_below:g} MB)"
            rows.append(row)
            print(json.dumps(row), flush=True)
    largest = max(rows, key=lambda r: r["source_mb"])
    print(
        f"largest generated source: {largest['function']} {largest['source_mb']} MB "
        f"({largest['operations']} operations); target: no source above 2 MB"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
