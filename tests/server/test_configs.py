"""GET /api/configs: the constants the dashboard reads instead of copying them."""

from fastapi.testclient import TestClient

from model.core import configs as c
from server.app import create_app


def test_configs_lists_the_model_constants_in_order(tmp_path, make_settings):
    with TestClient(create_app(make_settings(tmp_path), start_jobs=False)) as client:
        r = client.get("/api/configs")
    assert r.status_code == 200
    body = r.json()
    assert list(body) == ["configs", "variants", "channels", "inputs", "units"]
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
    assert set(body["units"]) == {"s", "rad", "rad/s", "N m"}
    assert body["units"]["rad"][:2] == ["rad", "deg"] and "rpm" in body["units"]["rad/s"]


def test_every_offered_column_unit_is_read_with_its_factor(tmp_path, make_settings):
    """A trial whose columns carry each offered unit reads back in SI (the dashboard offers
    only what the trial reader accepts)."""
    import math

    from model.data.trials import UNITS, read_trial

    with TestClient(create_app(make_settings(tmp_path), start_jobs=False)) as client:
        units = client.get("/api/configs").json()["units"]
    quantity = {"s": "time", "rad": "angle", "rad/s": "angular velocity", "N m": "torque"}
    for si, names in units.items():
        for k, name in enumerate(names):
            col = {"s": "t", "rad": "theta_rel", "rad/s": "omega_rel", "N m": "tau_gen"}[si]
            header = {c: c for c in ("t", "tau_gen", "theta_rel", "omega_rel")}
            header[col] = f"{col}[{name}]"
            rows = [[i * 0.01, 0.1, 0.2, 0.3] for i in range(5)]
            if si == "s":  # the time column in that unit
                f = UNITS["time"][name]
                rows = [[i * 0.01 / f, 0.1, 0.2, 0.3] for i in range(5)]
            path = tmp_path / f"u{k}_{si.replace('/', '_').replace(' ', '')}.csv"
            path.write_text(",".join(header[c] for c in ("t", "tau_gen", "theta_rel",
                                                         "omega_rel")) + "\n"
                            + "\n".join(",".join(map(repr, r)) for r in rows) + "\n")
            tr = read_trial(path, config="pendulum")
            factor = UNITS[quantity[si]][name]
            got = tr.t[1] if si == "s" else tr.columns[col][0]
            want = 0.01 if si == "s" else {"N m": 0.1, "rad": 0.2, "rad/s": 0.3}[si] * factor
            assert math.isclose(got, want, rel_tol=1e-9), (si, name, got, want)


def test_configs_is_guarded_by_the_token_like_every_api_route(tmp_path, make_settings):
    with TestClient(create_app(make_settings(tmp_path, api_token="s3cret"),
                               start_jobs=False)) as client:
        assert client.get("/api/configs").status_code == 401
        r = client.get("/api/configs", headers={"Authorization": "Bearer s3cret"})
        assert r.status_code == 200 and "swing" in r.json()["configs"]
