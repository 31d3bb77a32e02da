"""IPWEC_* settings: a bad value stops the server at start, naming the variable and rule."""

from __future__ import annotations

import pytest

from server.cli import main
from server.settings import Settings, SettingsError


@pytest.mark.parametrize("var, value, rule", [
    ("IPWEC_PORT", "80a0", "valid integer"),
    ("IPWEC_PORT", "99999", "less than or equal to 65535"),
    ("IPWEC_WORKERS", "-3", "greater than or equal to 1"),
    ("IPWEC_VIEW3D", "maybe", "valid boolean"),
    ("IPWEC_DASK_SCHEDULER", "scheduler:8786", "match pattern"),
])
def test_a_bad_variable_is_named_with_its_rule(monkeypatch, var, value, rule):
    monkeypatch.setenv(var, value)
    with pytest.raises(SettingsError) as err:
        Settings.from_env()
    assert var in str(err.value) and rule in str(err.value) and value in str(err.value)


def test_variables_read_and_options_win(monkeypatch, tmp_path):
    monkeypatch.setenv("IPWEC_PORT", "9001")
    monkeypatch.setenv("IPWEC_LOAD_SAMPLES", "0")
    monkeypatch.setenv("IPWEC_DATA_DIR", str(tmp_path))
    s = Settings.from_env(port=None, workers=3)
    assert (s.port, s.load_samples, s.workers, s.data_dir) == (9001, False, 3, str(tmp_path))
    assert Settings.from_env(port=9002).port == 9002
    with pytest.raises(SettingsError, match="--port"):
        Settings.from_env(port=0)


def test_serve_refuses_a_bad_variable_before_starting(monkeypatch, capsys):
    monkeypatch.setenv("IPWEC_PORT", "80a0")
    assert main(["serve"]) == 2
    err = capsys.readouterr().err
    assert "IPWEC_PORT" in err and "80a0" in err


def test_only_from_env_reads_the_environment(monkeypatch):
    monkeypatch.setenv("IPWEC_API_TOKEN", "s3cret")
    assert Settings().api_token == "" and Settings.from_env().api_token == "s3cret"
