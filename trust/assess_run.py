"""Running the designs of the assessment's steps through the batch runner.

:class:`_Runner` evaluates a step's design (inputs by the study's names) with
:func:`seatwin.studies.run_study` into one Parquet file of the output folder: in this process or
on one local Dask cluster shared by all steps, resumable, and returns the results by the
study's names.  It checks first that the study's inputs and outputs are names of the model.
:func:`condition_chunk_size` gives each chunk the rows of one operating condition.
:class:`AssessError` is the error of every step of the assessment.
"""

from __future__ import annotations

import difflib
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from seatwin.studies import ModelSpec, RunMismatchError, StudyError, get_evaluator, run_study

from .spec_types import StudySpec

__all__ = ["AssessError", "condition_chunk_size"]


class AssessError(StudyError):
    """The assessment cannot run as asked (model/study mismatch, bad reference data, ...)."""


def condition_chunk_size(design: pd.DataFrame, condition: str | None) -> int | None:
    """Chunk size that gives each chunk the rows of one condition (an operating load).

    A case's design holds its sample once per level combination, in contiguous blocks
    (:meth:`~seatwin.trust.spec.StudySpec.case_design`). Chunks are the unit a worker takes, and
    every chunk starts from what that worker solved before: a chunk that straddles two loads, or
    a worker that changes load from one chunk to the next, pays a warm start across the load
    change (W8L50DF: 2-10 s with a valve leak, against 0.1-0.3 s for a neighbouring point). With
    one chunk per condition each chunk changes condition once. Returns the length of the
    condition's contiguous blocks when they are all equal (at most 512 rows), else None (the
    runner's default).
    """
    if condition is None or condition not in design.columns or len(design) < 2:
        return None
    values = design[condition].to_numpy()
    starts = np.flatnonzero(np.r_[True, values[1:] != values[:-1]])
    lengths = np.diff(np.r_[starts, len(values)])
    if len(lengths) < 2 or np.any(lengths != lengths[0]) or lengths[0] > 512:
        return None
    if len(set(values.tolist())) != len(lengths):  # a condition comes back: not one block each
        return None
    return int(lengths[0])


class _Runner:
    """Runs the designs of the steps through run_study; one Dask cluster for all of them."""

    def __init__(
        self,
        model: ModelSpec,
        spec: StudySpec,
        out_dir: Path,
        workers: int | None,
        scheduler: Any,
        progress: bool,
        overwrite: bool,
        fixed: Mapping[str, float] | None = None,
    ):
        self.model = model
        self.fixed = {str(k): float(v) for k, v in (fixed or {}).items()}
        self.spec = spec
        self.out_dir = out_dir
        self.workers = workers
        self.scheduler = scheduler
        self.progress = progress
        self.overwrite = overwrite
        self.client = None
        self.cluster = None
        self.files: dict[str, str] = {}
        self.in_map = {n: i.model_key for n, i in spec.inputs.items()}
        self.out_map = {n: o.model_key for n, o in spec.outputs.items()}
        self.evaluator = get_evaluator(model)
        self._check_names()

    def _check_names(self) -> None:
        ev = self.evaluator
        problems = []
        for what, mapping, names in (
            ("input", self.in_map, list(getattr(ev, "input_names", []) or [])),
            ("output", self.out_map, list(getattr(ev, "output_names", []) or [])),
        ):
            if not names:
                continue
            for study_name, model_name in mapping.items():
                if model_name not in names:
                    close = difflib.get_close_matches(model_name, names, n=3)
                    hint = f" (did you mean {', '.join(close)}?)" if close else ""
                    alias = f" (model_name {model_name!r})" if model_name != study_name else ""
                    problems.append(
                        f"{what} {study_name!r}{alias} is not an {what} of the model{hint}"
                    )
        names = list(getattr(ev, "input_names", []) or [])
        for name in self.fixed:
            if names and name not in names:
                close = difflib.get_close_matches(name, names, n=3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                problems.append(f"--set {name}: not a parameter or input of the model{hint}")
        if problems:
            raise AssessError(
                f"study {self.spec.source} does not fit model {self.model.factory!r}: "
                + "; ".join(problems)
                + ". Set model_name in [inputs.<name>]/[outputs.<name>] to the model's names."
            )

    def note(self, text: str) -> None:
        if self.progress:
            print(f"trust: {text}", file=sys.stderr, flush=True)

    def _executor(self, path: Path, fresh: bool = False) -> dict:
        """run_study arguments: a finished step (``path`` exists) needs no cluster."""
        if self.scheduler is not None:
            return {"scheduler": self.scheduler}
        if self.workers == 0 or (path.exists() and not fresh):
            return {"workers": 0}
        if self.client is None:
            from seatwin.studies import local_cluster

            n = self.workers or os.cpu_count() or 1
            self.note(f"starting a local Dask cluster of {n} worker process(es)")
            try:
                self.cluster, self.client = local_cluster(n)
            except Exception as exc:
                raise AssessError(
                    f"cannot start a local Dask cluster of {n} worker(s): {exc}. Worker "
                    "processes are spawned: in a script call assess() under "
                    "`if __name__ == '__main__':`, or use workers=0"
                ) from exc
        return {"scheduler": self.client}

    def run(
        self,
        file: str,
        design: pd.DataFrame,
        outputs: Sequence[str],
        label: str,
        seed: int = 0,
        model: ModelSpec | None = None,
        rename_out: Mapping[str, str] | None = None,
        in_process: bool = False,
    ) -> pd.DataFrame:
        """Evaluate ``design`` (study names) into ``out_dir/file``; results by study names.
        ``in_process``: in this process even when there are workers (for a step that is one
        chunk, so workers could not share it, and whose models should meet in one process)."""
        model = model or self.model
        cols = [c for c in design.columns if c in self.in_map]
        d = design[cols].rename(columns=self.in_map).reset_index(drop=True)
        for name, value in self.fixed.items():
            d[name] = value
        d.index.name = "point"
        out_map = dict(rename_out) if rename_out is not None else self.out_map
        model_outs = [out_map[o] for o in outputs]
        path = self.out_dir / file
        self.note(f"{label}: {len(d)} point(s) -> {path}")
        kwargs = {
            "kind": "steady",
            "outputs": model_outs,
            "out": path,
            "seed": int(seed),
            "progress": self.progress,
            "chunk_size": condition_chunk_size(design, self.spec.condition_input),
        }
        local = in_process and self.scheduler is None
        executor = {"workers": 0} if local else self._executor(path)
        try:
            df, _ = run_study(model, d, **kwargs, **executor)
        except RunMismatchError as exc:
            if not self.overwrite:
                raise AssessError(
                    f"{label}: {exc} (the study file or model changed since these results were "
                    "made; pass overwrite=True / --overwrite to recompute this step)"
                ) from exc
            self.note(f"{label}: results in {path} are stale; recomputing")
            if not local:
                executor = self._executor(path, True)
            df, _ = run_study(model, d, **kwargs, overwrite=True, **executor)
        self.files[label] = str(path)
        back_in = {v: k for k, v in self.in_map.items()}
        back_out = {v: k for k, v in out_map.items()}
        df = df.rename(columns={**back_in, **back_out})
        df.index = design.index
        return df

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
