"""Trust non-regression of a discovered version against the original model.

Where the model has a trust study (:mod:`seatwin.trust`), the study is assessed twice: on the
original model (the study's own ``[model]``) and on the discovered version (the same study, the
model built by :func:`seatwin.discovery.version.build_version` from ``version.json``); the two
assessments are compared by the trust module's non-regression rule
(:func:`seatwin.trust.compare.non_regression`, change "addition": a sub-model was added, so
validation is required again; the verdict is "pass" when no check regressed).

Both assessments validate against the same reference data: the held-out recordings (points no
fit used), mapped onto the study's outputs and inputs by their model variable names
(:func:`holdout_reference`), so that the comparison asks whether the new version is at least as
trustworthy as the old one *on today's machine*; the study's own reference data describe the
machine as commissioned, which the discovered effect has changed.
"""

from __future__ import annotations

from pathlib import Path


def holdout_reference(study: str | Path, setup, rec):
    """The recordings ``rec`` as trust reference data of ``study`` (a frame with output,
    condition, value, u_meas, status, source), or None when the study names none of the
    channels. Channels and conditions are matched to the study's outputs and inputs by model
    variable / parameter name; the condition is written ``"input=value,..."``."""
    import tomllib

    import pandas as pd

    with open(study, "rb") as fh:
        raw = tomllib.load(fh)
    outs = {t.get("model_name"): n for n, t in raw.get("outputs", {}).items()}
    ins = {t.get("model_name"): n for n, t in raw.get("inputs", {}).items()}
    cond_names = {c.name: ins.get(c.parameter) for c in setup.conditions}
    if any(v is None for v in cond_names.values()):
        return None
    # the trust module's reference statuses: generated recordings (that carry their noise-free
    # values) are "synthetic", recorded ones the machine's "published" data
    status = "synthetic" if any(c.endswith("_true") for c in rec.labels.columns) else "published"
    rows = []
    for i in rec.ids:
        at = ",".join(f"{cond_names[c]}={rec.conditions.at[i, c]:.12g}" for c in cond_names)
        for ch in rec.channels:
            out = outs.get(setup.channel(ch).variable)
            if out is None:
                continue
            rows.append(
                {
                    "output": out,
                    "condition": at,
                    "value": float(rec.values.at[i, ch]),
                    "u_meas": float(rec.sigma.at[i, ch]),
                    "status": status,
                    "source": f"held-out recording {i} ({rec.source})",
                }
            )
    return pd.DataFrame(rows) if rows else None


def trust_nonregression(
    study: str | Path, version: str | Path, out_dir: str | Path, reference=None
) -> dict:
    """Assess ``study`` on the original model and on the version (both against ``reference``
    when given, see :func:`holdout_reference`); compare. Returns the comparison's verdict and
    reason with the two trust verdicts."""
    from seatwin.assembly.evaluation import ModelSpec
    from seatwin.trust.assess import assess
    from seatwin.trust.compare import non_regression

    out = Path(out_dir)
    kw = {"workers": 0, "progress": False, "overwrite": True, "reference_override": reference}
    old = assess(study, None, out / "trust_old", **kw)
    new_model = ModelSpec(
        "seatwin.assembly.evaluation:model_evaluator",
        {
            "builder": "seatwin.discovery.version:build_version",
            "builder_kwargs": {"version": str(Path(version).resolve())},
        },
    )
    new = assess(study, new_model, out / "trust_new", **kw)
    cmp = non_regression(old, new, change="addition", old_file="original", new_file="discovered")
    d = cmp.to_json_dict()
    return {
        "verdict": d["verdict"],
        "reason": d["reason"],
        "old_trust": old.verdict,
        "new_trust": new.verdict,
        "counts": d.get("counts"),
        "study": str(study),
        "reference": "held-out recordings" if reference is not None else "the study's",
    }
