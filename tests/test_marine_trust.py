"""Trust study files of the central cooling system and the shaft line (models/*_trust.toml)."""

import pytest
from seatwin.models.registry import MODELS, build, trust_model
from seatwin.trust import load_spec
from seatwin.trust.assess import assess

CASES = ["central_cooling", "shaft_line"]


@pytest.mark.parametrize("name", CASES)
def test_study_file_fits_the_model(name):
    """Every input is a parameter of the model and every output a variable it computes."""
    spec = load_spec(MODELS[name].study)
    model = build(name).build()
    for inp in spec.inputs.values():
        assert inp.model_name in model.param_names, inp.model_name
    for out in spec.outputs.values():
        model.expr(out.model_name)  # raises KeyError naming close matches
    assert {c.kind for c in spec.cases.values()} >= {"validation", "verification", "robustness"}


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_trust_verdict(name, tmp_path):
    """The whole assessment (~1600 steady points, ~10 s of CPU): every step passes."""
    model, study = trust_model(name)
    result = assess(study, model, tmp_path, workers=0, progress=False)
    assert result.verdict == "trustworthy", result.reason
