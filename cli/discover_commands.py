"""``seatwin discover``: discrepancy discovery on recordings (see docs/discovery.md).

::

    seatwin discover (MODEL | --model PKG.MOD:CALLABLE --setup FILE) --recordings FILE --out DIR

``MODEL`` is a registered model (its set-up file ``<builder module>_discovery.toml`` is found
next to its builder). A Python builder of the user's own is imported and run only when given
explicitly with ``--model`` (with its ``--setup`` file); nothing typed as ``MODEL`` or written
in a file is imported.
"""

from __future__ import annotations

import json
import sys


def cmd_discover(args) -> int:
    from seatwin.discovery import SetupError, discover, read_setup, save, setup_for
    from seatwin.discovery.report import write_report
    from seatwin.models.recordings import read_recordings

    if (args.model is None) == (args.builder is None):
        raise SetupError(
            "give a registered MODEL, or your own builder explicitly with --model "
            "PKG.MOD:CALLABLE and its --setup FILE (not both)"
        )
    if args.builder is not None:
        if not args.setup:
            raise SetupError(
                f"--model {args.builder} needs its discovery set-up: --setup FILE "
                "(see seatwin.discovery.setup)"
            )
        setup = read_setup(args.setup, builder=args.builder)
    else:
        setup = read_setup(args.setup or setup_for(args.model))
    args.model = args.model or args.builder
    rec = read_recordings(args.recordings, setup.schema())
    log = None if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    result = discover(
        setup,
        rec,
        parameter_file=args.params,
        holdout=args.holdout,
        seed=args.seed,
        alpha=args.alpha,
        log=log,
    )
    save(result, args.out, args.params)
    study = None if args.no_trust else (args.trust_study or _trust_study(args.model))
    if study is not None and result.get("version") and result["verdict"] != "sensor fault":
        from seatwin.discovery.trust_check import holdout_reference, trust_nonregression

        if log:
            log(f"trust non-regression on {study} (original and discovered version)")
        ref = None
        if result.get("holdout_ids"):
            held = rec.subset([i for i in rec.ids if str(i) in set(result["holdout_ids"])])
            ref = holdout_reference(study, setup, held)
        trust = trust_nonregression(study, f"{args.out}/version.json", args.out, ref, setup)
        result["nonregression"] = {**(result.get("nonregression") or {}), "trust": trust}
        if trust["verdict"] != "pass":
            result["nonregression"]["verdict"] = "fail"
        save(result, args.out, args.params)
    write_report(result, args.out)
    keys = ("detected", "chi2", "dof", "verdict", "ranking", "adopted", "nonregression")
    short = {k: result.get(k) for k in keys}
    short["ranking"] = [
        {
            k: r[k]
            for k in (
                "hypothesis",
                "location",
                "score",
                "aliased_with",
                "coefficient",
                "uncertainty",
            )
        }
        for r in result["ranking"]
    ]
    if result.get("experiment"):
        short["experiment"] = result["experiment"]
    ho = result.get("holdout")
    short["holdout"] = (
        {k: ho[k] for k in ("chi2_before", "chi2_after", "rms_before", "rms_after")} if ho else None
    )
    if args.json:
        from seatwin.discovery.pipeline import jsonable

        print(json.dumps(jsonable(short), default=str, allow_nan=False))
    else:
        print(f"verdict: {result['verdict']} (chi2 {result['chi2']:.1f} on {result['dof']} values)")
        if result.get("adopted"):
            a = result["adopted"]
            print(
                f"adopted: {a['hypothesis']} at {a['location']}: {a['coefficient']:.4g} ± "
                f"{a['uncertainty']:.2g} {a['unit']}"
            )
        if ho:
            print(f"held out: chi2 {ho['chi2_before']:.1f} -> {ho['chi2_after']:.1f}")
        exp = result.get("experiment") or {}
        if exp.get("sensors"):
            s = exp["sensors"][0]
            print(
                f"to tell {' from '.join(exp['between'])}: record {s['variable']} "
                f"(sigma {s['sigma']:.3g} {s['unit']}, expected chi2 separation "
                f"{s['expected_chi2_separation']:.3g})"
            )
        print(f"report: {args.out}/index.html")
    return 0


def _trust_study(model: str):
    """The registered model's trust study file, or None."""
    if ":" in model:
        return None
    from seatwin.models.registry import MODELS

    entry = MODELS.get(model)
    return getattr(entry, "study", None) if entry is not None else None


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "discover",
        help="locate a model/recordings mismatch, name and model the missing physics",
    )
    p.add_argument("model", nargs="?", help="registered model name (seatwin models)")
    p.add_argument(
        "--model",
        dest="builder",
        metavar="PKG.MOD:CALLABLE",
        help="your own builder of a System: imports and runs this Python code (needs --setup)",
    )
    p.add_argument("--recordings", required=True, help="recordings file (.csv or .parquet)")
    p.add_argument("--params", help="parameter file of the model (commissioning values)")
    p.add_argument("--setup", help="discovery set-up TOML (default: next to the model's builder)")
    p.add_argument("--holdout", type=float, default=0.25, help="fraction of conditions held out")
    p.add_argument("--seed", type=int, default=0, help="seed of the held-out choice")
    p.add_argument("--alpha", type=float, default=0.01, help="false-alarm level of the tests")
    p.add_argument("--out", required=True, help="output directory (JSON, HTML report, version)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--no-trust",
        action="store_true",
        help="skip the trust non-regression (run when the model has a trust study)",
    )
    p.add_argument(
        "--trust-study",
        metavar="FILE",
        help="trust study of the non-regression instead of the registered model's (e.g. one "
        "cut down to fewer loads and samples)",
    )
    p.set_defaults(func=cmd_discover)
