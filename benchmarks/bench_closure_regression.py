"""The closure's sparse regression against PySINDy's STLSQ, on closure-shaped data.

Run: ``pip install -e ".[bench]" && python benchmarks/bench_closure_regression.py [--points 9 36]``.

Per trial, ``n`` points with a mass flow m in [5, 16] kg/s and a temperature difference dT in
[300, 450] K (independent), the candidate features of :mod:`seatwin.discovery.closure`
(1, m^, dT^, m^ dT^, m^^2, dT^^2), a true strength s = 0.3 - 0.1 m^ and measurement
uncertainties u_i in [0.005, 0.02] (weights 1 / u_i); 200 trials, seed 0. Printed: how often each
regression keeps exactly the true support {1, m^}, and whether the magnitude-threshold form
(``closure.stlsq``, threshold 0.02) gives PySINDy's ``STLSQ(threshold=0.02, alpha=0)`` on the
weighted data.

This is why discovery keeps its own regression. The magnitude form is PySINDy's STLSQ, with
the same coefficients in every trial. The closure uses ``closure.sparse_t`` instead, which
thresholds each term on its significance with the known measurement uncertainties; PySINDy's
optimisers threshold on magnitude.
"""

from __future__ import annotations

import argparse

import numpy as np
from seatwin.discovery.closure import _features, sparse_t, stlsq


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="*", default=[9, 36])
    ap.add_argument("--trials", type=int, default=200)
    args = ap.parse_args(argv)
    try:
        import pysindy as ps
    except ImportError:
        ps = None
        print("pysindy is not installed (pip install -e '.[bench]'): only the own forms are run")
    true = np.array([0.3, -0.1, 0.0, 0.0, 0.0, 0.0])
    support = tuple(true != 0.0)
    for n in args.points:
        rng = np.random.default_rng(0)
        right = {"sparse_t": 0, "stlsq": 0, "pysindy STLSQ": 0}
        same = 0
        for _ in range(args.trials):
            m, dT = rng.uniform(5.0, 16.0, n), rng.uniform(300.0, 450.0, n)
            X = _features(m, dT)
            u = rng.uniform(0.005, 0.02, n)
            y = X @ true + rng.normal(0.0, u)
            w = 1.0 / u
            fits = {"sparse_t": sparse_t(X, y, w), "stlsq": stlsq(X, y, w, threshold=0.02)}
            if ps is not None:
                opt = ps.STLSQ(threshold=0.02, alpha=0.0)
                opt.fit(X * w[:, None], (y * w)[:, None])
                fits["pysindy STLSQ"] = opt.coef_.ravel()
                same += bool(np.allclose(fits["stlsq"], fits["pysindy STLSQ"], 1e-8, 1e-12))
            for k, xi in fits.items():
                right[k] += tuple(xi != 0.0) == support
        for k, v in right.items():
            if k in ("sparse_t", "stlsq") or ps is not None:
                share = 100 * v / args.trials
                print(f"{n} points: {k}: the true support in {share:.0f} % of trials")
        if ps is not None:
            print(f"{n} points: stlsq equals pysindy's STLSQ in {100 * same / args.trials:.0f} %")


if __name__ == "__main__":
    main()
