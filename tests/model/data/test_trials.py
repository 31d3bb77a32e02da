import numpy as np
import pytest

from model import TrialError, read_trial, trial_from_arrays, write_trial


def test_round_trip(tmp_path):
    t = np.arange(100) * 1e-3
    cols = {"tau_gen": np.sin(t), "theta_rel": 0.1 * t, "omega_rel": np.full(100, 0.1)}
    path = write_trial(tmp_path / "a.csv", trial_from_arrays(t, cols, config="pendulum"),
                       metadata={"description": "unit test"})
    tr = read_trial(path, config="pendulum")
    assert tr.metadata["config"] == "pendulum" and tr.metadata["description"] == "unit test"
    assert tr.n == 100 and tr.dt == pytest.approx(1e-3)
    for k, v in cols.items():
        np.testing.assert_allclose(tr.get(k), v, rtol=1e-9, atol=1e-12)
    assert tr.warnings == ()


def test_unit_suffixes_convert_to_si(csv_text):
    text = csv_text(["t[ms]", "tau_gen[mNm]", "theta_rel[deg]", "omega_rel[deg/s]"],
                [(0, 1000, 90, 180), (1, 2000, 45, 0), (2, 0, 0, 0)])
    tr = read_trial(text, config="pendulum")
    assert tr.dt == pytest.approx(1e-3)
    assert tr.get("tau_gen")[1] == pytest.approx(2.0)
    assert tr.get("theta_rel")[0] == pytest.approx(np.pi / 2)
    assert tr.get("omega_rel")[0] == pytest.approx(np.pi)


def test_column_mapping_and_ignored_columns(csv_text):
    text = csv_text(["time_ms", "enc2", "torque", "extra"], [(0, 1.0, 0.5, 9), (1, 2.0, 0.5, 9), (2, 3.0, 0.5, 9)])
    tr = read_trial(text, config="pendulum", mapping={
        "t": "time_ms[ms]", "theta_rel": {"column": "enc2", "unit": "deg"}, "tau_gen": "torque"})
    assert tr.get("theta_rel")[2] == pytest.approx(np.deg2rad(3.0))
    assert tr.get("tau_gen")[0] == 0.5
    assert any("extra" in w for w in tr.warnings)
    with pytest.raises(TrialError, match="column 'enc9' is not in the file"):
        read_trial(text, mapping={"t": "time_ms[ms]", "theta_rel": "enc9"})
    with pytest.raises(TrialError, match="unknown role 'angle'"):
        read_trial(text, mapping={"angle": "enc2"})


def test_absent_input_is_zero_with_a_warning(csv_text):
    text = csv_text(["t", "theta_rel"], [(0, 0.0), (0.001, 0.1), (0.002, 0.2)])
    tr = read_trial(text, config="pendulum")
    assert not tr.get("tau_gen").any()
    assert any("no tau_gen column" in w for w in tr.warnings)


def test_irregular_time_is_resampled_with_a_warning_that_says_where(pendulum_csv):
    t = np.arange(200) * 1e-3
    t[100:] += 0.0004  # one late sample shifts the rest
    rows = [(ti, 0.0, ti, 1.0) for ti in t]
    tr = read_trial(pendulum_csv(rows), config="pendulum")
    assert np.allclose(np.diff(tr.t), 1e-3)
    (w,) = [w for w in tr.warnings if "irregular" in w]
    assert "row 101" in w and "resampled" in w
    assert tr.get("theta_rel")[150] == pytest.approx(tr.t[150], abs=1e-12)  # interpolated


@pytest.mark.parametrize("mutate, pattern", [
    (lambda r: r.__setitem__(7, (r[7][0], r[7][1], "nan", r[7][3])), r"column 'theta_rel' has NaN/inf or empty cells at row 8"),
    (lambda r: r.__setitem__(9, (r[9][0], r[9][1], "abc", r[9][3])), r"non-numeric value 'abc' at row 10"),
    (lambda r: r.__setitem__(5, (r[3][0],) + tuple(r[5][1:])), r"time goes backwards at row 6"),
    (lambda r: r.__setitem__(5, (r[4][0],) + tuple(r[5][1:])), r"time repeats at row 6"),
    (lambda r: r.__setitem__(3, (r[3][0], r[3][1], 57.3, r[3][3])), r"theta_rel.*implausible.*theta_rel\[deg\]"),
])
def test_bad_rows_are_refused_with_row_and_column(mutate, pattern, pendulum_rows,
                                                  pendulum_csv):
    rows = pendulum_rows()
    mutate(rows)
    with pytest.raises(TrialError, match=pattern):
        read_trial(pendulum_csv(rows), config="pendulum")


def test_nan_ranges_are_reported(pendulum_rows, pendulum_csv):
    rows = pendulum_rows()
    for i in range(20, 31):
        rows[i] = (rows[i][0], rows[i][1], "nan", rows[i][3])
    with pytest.raises(TrialError, match="rows 21-31") as info:
        read_trial(pendulum_csv(rows), config="pendulum")
    assert info.value.column == "theta_rel" and info.value.row == 21


def test_missing_column_wrong_config_and_unknown_unit(csv_text, pendulum_rows, pendulum_csv):
    swing = csv_text(["t", "tau_swing", "theta_swing"],
                     [(0, 0, 0), (0.001, 0, 0.1), (0.002, 0, 0.1)])
    with pytest.raises(TrialError, match="theta_rel is required for config 'pendulum'.*'swing' trial"):
        read_trial(swing, config="pendulum")
    meta = pendulum_csv(pendulum_rows(), meta=["config: swing"])
    with pytest.raises(TrialError, match="this is a 'swing' trial.*'pendulum' was asked"):
        read_trial(meta, config="pendulum")
    with pytest.raises(TrialError, match=r"unknown unit \[furlong\].*deg"):
        read_trial(csv_text(["t", "tau_gen", "theta_rel[furlong]"], [(0, 0, 0), (0.001, 0, 0)]))
    with pytest.raises(TrialError, match="no time column 't'"):
        read_trial(csv_text(["time", "theta_rel"], [(0, 0), (1, 0)]))
    with pytest.raises(TrialError, match="if t is in ms name the column t\\[ms\\]"):
        read_trial(csv_text(["t", "theta_rel"], [(0, 0), (1, 0), (2, 0)]))
    with pytest.raises(TrialError, match="at least 2 data rows"):
        read_trial(pendulum_csv(pendulum_rows(1)))
    with pytest.raises(TrialError, match="does not exist"):
        read_trial("/nonexistent/trial.csv")


def test_input_only_trial_is_accepted_when_outputs_are_not_required(csv_text):
    text = csv_text(["t", "tau_swing", "tau_gen"], [(0, 1, 0), (0.001, 1, 0), (0.002, 1, 0)])
    tr = read_trial(text, config="system", require_outputs=False)
    assert tr.measured_state0() is None
    with pytest.raises(TrialError, match="theta_swing is required"):
        read_trial(text, config="system")


def test_errors_give_the_file_line_after_the_metadata(write_file, pendulum_rows, pendulum_csv):
    rows = pendulum_rows()
    rows[1] = (rows[1][0], rows[1][1], "nan", rows[1][3])
    path = write_file("meta.csv", pendulum_csv(rows, meta=["config: pendulum", "rig: test"]))
    # two metadata lines and the header: data row 2 is file line 5
    with pytest.raises(TrialError, match=r"at row 2 \(file line 5\)") as info:
        read_trial(path)
    assert info.value.column == "theta_rel" and info.value.row == 2


def test_jitter_within_one_percent_is_snapped_to_a_uniform_grid_silently(pendulum_csv):
    k = np.arange(300)
    t = k * 1e-3 + 2e-7 * np.sin(k)
    tr = read_trial(pendulum_csv([(ti, 0.0, 0.01, 1.0) for ti in t]), config="pendulum")
    assert tr.warnings == () and tr.n == 300
    np.testing.assert_allclose(tr.t, tr.t[0] + tr.dt * k, rtol=0, atol=1e-15)
    assert np.max(np.abs(tr.t - t)) > 1e-7  # the file's times were replaced, not kept


def _sine_rows(n=2000, dt=1e-3, deg_angle=False, deg_rate=False):
    t = np.arange(n) * dt
    th, om = 0.1 * np.sin(2 * np.pi * t), 0.2 * np.pi * np.cos(2 * np.pi * t)
    th = np.rad2deg(th) if deg_angle else th
    om = np.rad2deg(om) if deg_rate else om
    return [(ti, 0.0, a, w) for ti, a, w in zip(t, th, om)]


@pytest.mark.parametrize("deg_angle, deg_rate", [(True, False), (False, True)])
def test_an_angle_and_its_velocity_in_different_units_are_refused(pendulum_csv, deg_angle,
                                                                  deg_rate):
    with pytest.raises(TrialError, match=r"rate of change of 'theta_rel'.*degrees") as info:
        read_trial(pendulum_csv(_sine_rows(deg_angle=deg_angle, deg_rate=deg_rate)),
                   config="pendulum")
    assert info.value.column == "omega_rel"
    # both in degrees, each said so: consistent, accepted
    text = pendulum_csv(_sine_rows(deg_angle=True, deg_rate=True))
    text = text.replace("theta_rel,omega_rel", "theta_rel[deg],omega_rel[deg/s]")
    tr = read_trial(text, config="pendulum")
    assert np.max(tr.get("theta_rel")) == pytest.approx(0.1, rel=1e-3)


def test_fields_that_do_not_line_up_with_the_header_are_refused(csv_text):
    rows = "\n".join(f"{i * 0.001:.3f};0;0,{i};0" for i in range(5))
    with pytest.raises(TrialError, match="one field.*delimiter ';'"):
        read_trial("t;tau_gen;theta_rel;omega_rel\n" + rows)
    commas = "\n".join(f"0,{i:03d},0,0,1,5,0,0" for i in range(5))
    with pytest.raises(TrialError, match="data row 1 has 8 fields but the header has 4.*','"):
        read_trial("t,tau_gen,theta_rel,omega_rel\n" + commas)
    with pytest.raises(TrialError, match="'theta_rel' appears more than once"):
        read_trial("t,tau_gen,theta_rel,theta_rel\n0,0,0,0\n0.001,0,0,0\n")
    # one trailing empty field (a trailing comma) is not a shift
    tr = read_trial("t,theta_rel\n0,0.1,\n0.001,0.1,\n0.002,0.1,\n", require_outputs=False)
    assert tr.n == 3


def test_an_error_names_the_file(tmp_path, pendulum_rows, pendulum_csv):
    rows = pendulum_rows()
    rows[4] = (rows[4][0], rows[4][1], "nan", rows[4][3])
    path = tmp_path / "bench_run_7.csv"
    path.write_text(pendulum_csv(rows))
    with pytest.raises(TrialError, match=r"bench_run_7\.csv: column 'theta_rel' has NaN") as e:
        read_trial(path, config="pendulum")
    assert e.value.column == "theta_rel" and e.value.row == 5


def test_a_noisy_velocity_of_a_slow_motion_is_not_taken_for_degrees(pendulum_csv):
    rng = np.random.default_rng(5)
    rows = _sine_rows()
    rows = [(t, u, 0.1 * a, w * 0.1 + rng.normal(0.0, 0.5)) for t, u, a, w in rows]
    tr = read_trial(pendulum_csv(rows), config="pendulum")  # velocity noise 25x its motion
    assert tr.n == 2000


def test_a_file_is_parsed_from_its_bytes_with_only_its_start_decoded(monkeypatch, tmp_path):
    """The metadata and header checks read the file's first bytes only; a character cut at
    that boundary is not an error, and a file that is not UTF-8 further on still is."""
    import model.data.trials as T

    t = np.arange(2000) * 1e-3
    cols = {"tau_gen": np.sin(t), "theta_rel": 0.01 * np.sin(t), "omega_rel": 0.01 * np.cos(t)}
    path = write_trial(tmp_path / "t.csv", t=t, columns=cols, metadata={"operator": "Zoë"})
    data = path.read_bytes()
    cut = data.index("ë".encode()) + 1  # in the middle of the two bytes of ë
    monkeypatch.setattr(T, "HEAD_BYTES", cut)
    tr = read_trial(data, config="pendulum")
    assert tr.metadata["operator"].startswith("Zo") and tr.n == 2000
    assert np.allclose(tr.get("theta_rel"), cols["theta_rel"])
    monkeypatch.setattr(T, "HEAD_BYTES", 65_536)
    bad = data[:-200] + b"\xff\xfe" + data[-198:]
    with pytest.raises(TrialError, match="not a UTF-8"):
        read_trial(bad, config="pendulum")


@pytest.mark.parametrize("body", [
    b"}\x16\x1b\xf0\nw",  # the fuzzer's: a lead byte with its continuation missing
    b"}\x16\x1b\xe3\nw",
    b"t,theta_rel\n1,2\n3,4\xf0",  # the same at the very end of the file
])
def test_bytes_that_are_not_utf8_anywhere_are_a_trial_error(body):
    """A short file whose invalid UTF-8 lies within its last 3 bytes (where a character cut
    at the boundary of a long file's head is tolerated) is refused as not UTF-8 text (a
    TrialError the server answers 422), never a bare UnicodeDecodeError (a 500 found by
    schemathesis on POST /api/trials/raw)."""
    with pytest.raises(TrialError, match="not a UTF-8"):
        read_trial(body, config="system")


def test_nan_gaps_are_refused_or_on_request_split_with_warnings(tmp_path):
    from model.data.trials import read_trial_parts

    t = np.arange(1000) * 1e-3
    cols = {"tau_gen": np.sin(t), "theta_rel": 0.01 * np.sin(t), "omega_rel": 0.01 * np.cos(t)}
    cols["theta_rel"][400:403] = np.nan
    cols["omega_rel"][700] = np.nan
    path = write_trial(tmp_path / "gaps.csv", t=t, columns=cols)
    with pytest.raises(TrialError, match="401"):
        read_trial(path, config="pendulum")
    parts = read_trial_parts(path, config="pendulum", split_gaps=True)
    assert [p.n for p in parts] == [400, 297, 299]
    assert parts[1].t[0] == pytest.approx(0.403) and np.isfinite(parts[1].get("theta_rel")).all()
    assert "rows 401-403" in parts[0].warnings[-1] and "part 2 of 3" in parts[1].warnings[-1]
    bad = path.read_text().replace("\n0.5,", "\n0.5x,", 1)  # text is still an error
    with pytest.raises(TrialError):
        read_trial_parts(bad.encode(), config="pendulum", split_gaps=True)
