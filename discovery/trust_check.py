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

An engine (set-up ``[model] kind = "engine"``) is assessed through the engine's study
evaluator, as ``seatwin trust w8l50df`` does, not the generic steady-state one: the original is
:func:`seatwin.models.engine_study.engine_evaluator` with the version's base parameter file
(the model discovery started from; the project's calibrated file is named ``"calibrated"``, the
study's own ``[model]``), the version :func:`seatwin.discovery.engine_version.
version_evaluator` (the edited System as ``Engine(system=edited, parent=unedited)``).
"""

from __future__ import annotations

import json
from pathlib import Path


def holdout_reference(study: str | Path, setup, rec):
    """The recordings ``rec`` as trust reference data of ``study`` (a frame with output,
    condition, value, u_meas, status, source), or None when the study names none of the
    channels. Channels and conditions are matched to the study's outputs and inputs by model
    variable / parameter name; the condition is written ``"input=value,..."``. Repeated
    recordings of one condition become one reference: their mean, with the standard uncertainty
    of a mean of independent readings (``sqrt(sum sigma_i^2) / k``)."""
    import tomllib

    import numpy as np
    import pandas as pd

    with open(study, "rb") as fh:
        raw = tomllib.load(fh)
    # an output or input without model_name is the model's by its own name; an engine's load
    # condition sets the design column load_pct (its set-up parameter "@load_pct")
    outs = {t.get("model_name", n): n for n, t in raw.get("outputs", {}).items()}
    ins = {t.get("model_name", n): n for n, t in raw.get("inputs", {}).items()}
    cond_names = {c.name: ins.get(c.parameter.removeprefix("@")) for c in setup.conditions}
    if any(v is None for v in cond_names.values()):
        return None
    # the trust module's reference statuses: generated recordings (that carry their noise-free
    # values) are "synthetic", recorded ones the machine's "published" data
    status = "synthetic" if any(c.endswith("_true") for c in rec.labels.columns) else "published"
    groups: dict = {}
    for i in rec.ids:
        at = ",".join(f"{cond_names[c]}={rec.conditions.at[i, c]:.12g}" for c in cond_names)
        for ch in rec.channels:
            out = outs.get(setup.channel(ch).variable)
            if out is not None:
                groups.setdefault((out, at, ch), []).append(i)
    rows = []
    for (out, at, ch), ids in groups.items():
        # repeated recordings of one condition are one reference (the trust module takes one
        # per output and condition): their mean, of standard uncertainty sigma / sqrt(k)
        sig = rec.sigma.loc[ids, ch].to_numpy(dtype=float)
        rows.append(
            {
                "output": out,
                "condition": at,
                "value": float(rec.values.loc[ids, ch].astype(float).mean()),
                "u_meas": float(np.sqrt(np.sum(sig**2)) / len(ids)),
                "status": status,
                "source": (
                    f"held-out recording {ids[0]} ({rec.source})"
                    if len(ids) == 1
                    else f"mean of held-out recordings {', '.join(map(str, ids))} ({rec.source})"
                ),
            }
        )
    return pd.DataFrame(rows) if rows else None


def trust_nonregression(
    study: str | Path, version: str | Path, out_dir: str | Path, reference=None, setup=None
) -> dict:
    """Assess ``study`` on the original model and on the version (both against ``reference``
    when given, see :func:`holdout_reference`); compare. ``setup``: the discovery set-up (a
    :class:`~seatwin.discovery.setup.DiscoverySetup`); one of ``kind = "engine"`` assesses both
    through the engine's study evaluator (module docstring), any other (or none) the study's
    own model and the version by the generic evaluator. Returns the comparison's verdict and
    reason with the two trust verdicts and the two models (factory, keyword arguments, the
    evaluators' model hashes)."""
    from seatwin.trust.assess import assess
    from seatwin.trust.compare import non_regression

    out = Path(out_dir)
    kw = {"workers": 0, "progress": False, "overwrite": True, "reference_override": reference}
    if setup is not None and getattr(setup, "kind", "steady") == "engine":
        old_model, new_model, note = engine_models(study, version, setup)
    else:
        old_model, new_model, note = None, _generic_version_model(version), ""
    old = assess(study, old_model, out / "trust_old", **kw)
    new = assess(study, new_model, out / "trust_new", **kw)
    cmp = non_regression(old, new, change="addition", old_file="original", new_file="discovered")
    d = cmp.to_json_dict()
    # the two assessments and their comparison beside their step files (`seatwin trust-compare
    # trust_old/trust.json trust_new/trust.json` reads them again)
    (out / "trust_old" / "trust.json").write_text(json.dumps(old.to_json_dict(), indent=1))
    (out / "trust_new" / "trust.json").write_text(json.dumps(new.to_json_dict(), indent=1))
    (out / "trust_nonregression.json").write_text(json.dumps(d, indent=1, default=str))
    res = {
        "verdict": d["verdict"],
        "reason": d["reason"],
        "old_trust": old.verdict,
        "new_trust": new.verdict,
        "counts": d.get("counts"),
        "study": str(study),
        "reference": "held-out recordings" if reference is not None else "the study's",
        "models": {"original": dict(old.model), "discovered": dict(new.model)},
    }
    if note:
        res["note"] = note
    return res


def _generic_version_model(version):
    from seatwin.assembly.evaluation import ModelSpec

    return ModelSpec(
        "seatwin.assembly.evaluation:model_evaluator",
        {
            "builder": "seatwin.discovery.version:build_version",
            "builder_kwargs": {"version": str(Path(version).resolve())},
        },
    )


def engine_models(study, version, setup) -> tuple:
    """``(original, version, note)`` models of an engine's trust non-regression
    (:class:`~seatwin.studies.ModelSpec`): the engine study evaluator with the version's base
    parameter file, and :func:`seatwin.discovery.engine_version.version_evaluator` of the
    version (``model_hash``: the SHA-256 of the version file). ``note`` says when the base is
    not the parameter file of the study's own ``[model]`` (the original assessed is then the
    model discovery started from, not the study's)."""
    import hashlib
    import tomllib

    from seatwin.assembly.evaluation import ModelSpec
    from seatwin.models.engine_model import W8L50DF
    from seatwin.models.engine_study import CALIBRATED

    from .engine_version import FACTORY

    vpath = Path(version).resolve()
    text = vpath.read_bytes()
    base = json.loads(text).get("base_parameter_file")
    kwargs: dict = {}
    if Path(setup.engine_folder).resolve() != W8L50DF.resolve():
        kwargs["folder"] = str(Path(setup.engine_folder).resolve())
    if base:
        bpath = Path(base).resolve()
        # the project's calibrated file by its name, as the study's [model] and the registry
        # give it (their runs share step files)
        kwargs["parameter_file"] = "calibrated" if bpath == CALIBRATED.resolve() else str(bpath)
    original = ModelSpec("seatwin.models.engine_study:engine_evaluator", kwargs)
    new = ModelSpec(
        FACTORY,
        {"version": str(vpath), "setup": str(Path(setup.source).resolve())},
        model_hash=hashlib.sha256(text).hexdigest()[:16],
    )
    with open(study, "rb") as fh:
        own = tomllib.load(fh).get("model", {}).get("kwargs", {}).get("parameter_file")
    mine = kwargs.get("parameter_file")
    note = ""
    if own != mine and not (own and mine and Path(own).resolve() == Path(mine).resolve()):
        note = (
            f"the study's [model] assesses parameter_file = {own!r}; discovery started from "
            f"{mine or 'the engine folder parameters.csv'}, so both assessments use that "
            "(the original is the model discovery started from)"
        )
    return original, new, note
