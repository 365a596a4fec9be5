"""Modelica conformance set: wall time and worst error of each MSL example, and the total.

    python benchmarks/bench_conformance.py

Each case is built, simulated on its reference's time grid and compared (error relative to the
reference column's range; the MSL tolerance is 2e-3), as ``seatwin conformance`` does.
"""

from __future__ import annotations

import time

from seatwin.assembly.conformance import MSL_RELATIVE_TOLERANCE
from seatwin.models.examples import MSL_CASES, run_msl_case


def main() -> None:
    t0 = time.perf_counter()
    print(f"{'case':58s} {'seconds':>8s} {'worst column':>16s} {'error':>9s}")
    for case in sorted(MSL_CASES):
        results, seconds = run_msl_case(case)
        worst = max(results, key=lambda r: r.relative)
        verdict = "pass" if worst.relative <= MSL_RELATIVE_TOLERANCE else "FAIL"
        print(f"{case:58s} {seconds:8.2f} {worst.column:>16s} {worst.relative:9.2e} {verdict}")
    print(f"{len(MSL_CASES)} cases in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
