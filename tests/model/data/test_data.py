from pathlib import Path

import pytest

import model

DATA = Path(__file__).resolve().parents[3] / "data" / "params"


@pytest.mark.parametrize("config", model.CONFIGS)
def test_bundled_parameter_files_are_the_defaults(config):
    assert model.ParamSet.from_json(DATA / f"{config}.json", config) == model.default_params(config)
