"""A discovered engine version as a batch-study model (the trust non-regression's new model).

:func:`version_evaluator` is the study factory ``seatwin.discovery.engine_version:
version_evaluator`` with ``version`` (a ``version.json`` of ``seatwin discover``) and ``setup``
(the discovery set-up file, ``[model] kind = "engine"``). It builds the edited System with
:func:`seatwin.discovery.version.build_version` (the base model with the version's base
parameter file, the edits, the version's parameter values: refit calibration parameters and
discovered strengths) and wraps it as the engine's periodic steady states,
``Engine(folder, parameter_file=base, system=edited, parent=Engine(folder, base))``, behind the
engine's study evaluator (:class:`seatwin.models.engine_study.EngineEvaluator`: the design
columns, outputs and kinds of ``seatwin trust w8l50df``).

What :class:`VersionEvaluator` adds to the plain study evaluator:

- the first point is started from the unedited engine (``parent``), solved there first: the
  edited engine's unknowns are mapped from it by name (an element inserted at its strength
  starts from the old cycle, completed), instead of a cold start of the edited engine;
- the links of the inserted elements (the temperature of a wall heat loss's wall, the pressure
  and temperature of a leak's ambient) follow the set-up's ``[environment]`` at every row, as
  they did in discovery (``temperature = "ambient_T"``: the row's ``amb.T``); a sensitivity to
  the condition's parameter (``d(OUT)/d(amb.T)``) includes that of the links that follow it;
- ``model_hash`` is that of the edited model (its equations and parameter values), so it
  differs from the unedited engine's; the :class:`~seatwin.studies.ModelSpec` of
  :func:`seatwin.discovery.trust_check.trust_nonregression` carries the SHA-256 of the version
  file as its ``model_hash`` too (the per-process evaluator cache and the step files tell a
  rewritten version from the old one).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from seatwin.assembly.errors import ConvergenceError, SolverError
from seatwin.models.engine_model import Engine
from seatwin.models.engine_study import EngineEvaluator as StudyEvaluator

from .setup import SetupError, read_setup, setup_for
from .version import version_system

FACTORY = "seatwin.discovery.engine_version:version_evaluator"


class VersionEvaluator(StudyEvaluator):
    """The engine study evaluator over a discovered version (see the module docstring)."""

    def __init__(self, engine: Engine, parent: Engine, links: dict, setup, version: str):
        super().__init__(engine)
        self.parent = parent
        self.links = dict(links)
        self.setup = setup
        self.version = version

    def _conditions(self, row: pd.Series) -> dict:
        """The set-up's conditions at a design row (a parameter not in the row: the model's)."""
        m = self.engine.model
        out = {}
        for c in self.setup.conditions:
            if c.parameter == "@load_pct":
                out[c.name] = float(row["load_pct"])
            elif c.parameter in row.index:
                out[c.name] = float(row[c.parameter])
            else:
                out[c.name] = float(m.default_p[m.parameter_index[c.parameter]])
        return out

    def _followed(self, key: str) -> str | None:
        """The parameter (a design column) that an environment key follows, if any."""
        v = self.setup.environment.get(key)
        if not isinstance(v, str):
            return None
        p = next((c.parameter for c in self.setup.conditions if c.name == v), None)
        return None if p is None or p.startswith("@") else p

    def _start_parent(self, inputs: pd.DataFrame) -> None:
        if self.engine.service.points or self.parent.service.points or not len(inputs):
            return
        row = inputs.iloc[0]
        known = self.parent.model.parameter_index
        over = {
            c: float(row[c])
            for c in inputs.columns
            if c != "load_pct" and (c in known or ("*" in c and self.parent.expand(c)))
        }
        try:
            self.parent.steady(float(row["load_pct"]), overrides=over)
        except (ConvergenceError, SolverError, ValueError, RuntimeError):
            pass  # the version starts cold then, as the unedited engine does

    def evaluate_chunk(self, inputs: pd.DataFrame, kind: str, outputs, seeds) -> pd.DataFrame:
        self._start_parent(inputs)
        if not self.links:
            return super().evaluate_chunk(inputs, kind, outputs, seeds)
        rows = [self._conditions(r) for _, r in inputs.iterrows()]
        linked = inputs.copy()
        for par, key in self.links.items():
            linked[par] = [self.setup.environment_value(key, r) for r in rows]
        out = super().evaluate_chunk(linked, kind, outputs, seeds)
        extra = []
        for par, key in self.links.items():
            follows = self._followed(key)
            for o in outputs:
                d_link = f"d({o})/d({par})"
                if d_link not in out.columns:
                    continue
                d_cond = f"d({o})/d({follows})"
                if follows is not None and d_cond in out.columns:
                    out[d_cond] = out[d_cond] + out[d_link]
                extra.append(d_link)
        return out.drop(columns=extra)


def version_evaluator(
    version: str, setup: str | None = None, n_intervals: int = 240
) -> VersionEvaluator:
    """Study factory of a discovered engine version (see the module docstring).

    ``version``: the ``version.json`` file; ``setup``: the discovery set-up file (default: the
    registered model's, :func:`seatwin.discovery.setup.setup_for`), whose engine folder and
    environment are used; ``n_intervals``: collocation intervals per cycle (the study's
    numerical verification sets it). The base parameter file is the version's
    (``base_parameter_file``; none: the folder's ``parameters.csv``), for the edited engine and
    its parent alike."""
    system, links, data = version_system(version)
    st = read_setup(setup) if setup else read_setup(setup_for(str(data.get("model"))))
    if st.kind != "engine" or not st.engine_folder:
        raise SetupError(
            f"{st.source}: not an engine set-up ([model] kind = 'engine' with a folder)"
        )
    base = data.get("base_parameter_file")
    base = str(Path(base).resolve()) if base else None
    parent = Engine(st.engine_folder, parameter_file=base, n_intervals=int(n_intervals))
    engine = Engine(
        st.engine_folder,
        parameter_file=base,
        n_intervals=int(n_intervals),
        system=system,
        parent=parent,
    )
    return VersionEvaluator(engine, parent, links, st, str(version))
