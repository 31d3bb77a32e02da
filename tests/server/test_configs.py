"""GET /api/configs: the constants the dashboard reads instead of copying them."""

from fastapi.testclient import TestClient

from model.core import configs as c
from server.app import create_app


def test_configs_lists_the_model_constants_in_order(tmp_path, make_settings):
    with TestClient(create_app(make_settings(tmp_path), start_jobs=False)) as client:
        r = client.get("/api/configs")
    assert r.status_code == 200
    body = r.json()
    assert list(body) == ["configs", "variants", "channels", "inputs"]
    assert list(body["configs"]) == ["swing", "pendulum", "system"]
    assert body["configs"]["swing"] == {"inputs": ["tau_swing"],
                                        "measured": ["theta_swing", "omega_swing"]}
    assert body["configs"]["pendulum"] == {"inputs": ["tau_gen"],
                                           "measured": ["theta_rel", "omega_rel"]}
    assert body["configs"]["system"] == {"inputs": ["tau_swing", "tau_gen"],
                                         "measured": list(c.OUTPUTS)}
    assert body["variants"] == ["nonlinear", "linear"]
    assert list(body["channels"]) == list(c.OUTPUTS)
    assert body["channels"]["theta_swing"] == {"label": "swing angle", "unit": "rad"}
    assert body["channels"]["omega_rel"] == {"label": "pendulum velocity", "unit": "rad/s"}
    assert body["inputs"] == {"tau_swing": {"label": "swing torque", "unit": "N m"},
                              "tau_gen": {"label": "generator torque", "unit": "N m"}}


def test_configs_is_guarded_by_the_token_like_every_api_route(tmp_path, make_settings):
    with TestClient(create_app(make_settings(tmp_path, api_token="s3cret"),
                               start_jobs=False)) as client:
        assert client.get("/api/configs").status_code == 401
        r = client.get("/api/configs", headers={"Authorization": "Bearer s3cret"})
        assert r.status_code == 200 and "swing" in r.json()["configs"]
