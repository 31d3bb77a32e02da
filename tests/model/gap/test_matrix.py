"""The gap matrix (model.gap.selfcheck.matrix), the detection ladder's numbers
(model.gap.selfcheck.detection, model.gap.selfcheck.limits) and their command line."""

import json
from collections import Counter

import numpy as np
import pytest

from model.cli.main import main
from model.core.configs import CONFIGS, INPUTS, MEASURED
from model.core.errors import ConfigError
from model.data.bench import NOISE_CHANNELS
from model.gap.pipeline.key import Key
from model.gap.selfcheck import matrix as M
from model.gap.selfcheck.cases import draw_case
from model.gap.selfcheck.detection import LADDER, detection_limit
from model.gap.selfcheck.limits import detection_limits, limit_factor, save_limits

N = 60


def _spread(counter) -> int:
    return max(counter.values()) - min(counter.values())


def test_design_is_balanced_in_every_stratum():
    design = M.draw_matrix(N, 7)
    rows = [c.strata() for c in design]
    assert [c.case for c in design] == list(range(N))
    for name, levels in (("config", CONFIGS), ("excitation", M.EXCITATIONS),
                         ("rate_hz", M.RATES)):
        counts = Counter(r[name] for r in rows)
        assert set(counts) == set(levels) and _spread(counts) <= 1, (name, counts)
    assert Counter(r["kind"] for r in rows)["none"] == pytest.approx(N / 4, abs=2)
    for c in CONFIGS:  # a quarter of each configuration without effect, its effects cycled
        sub = [r for r in rows if r["config"] == c]
        assert Counter(r["kind"] for r in sub)["none"] == round(len(sub) / 4)
        assert _spread(Counter(r["effect"] for r in sub if r["effect"] != "none")) <= 1
    for name, edges in M.STRATA.items():
        if edges is None:
            continue
        vals = [r[name] for r in rows if r[name] is not None]
        counts = Counter(M._bin_label(v, edges) for v in vals)
        want = len(vals) / (len(edges) - 1)
        assert len(counts) == len(edges) - 1, (name, counts)
        tol = 0.4 * want if name == "magnitude" else 1.0  # magnitude: per-effect ranges
        assert all(abs(n - want) <= tol for n in counts.values()), (name, counts)
    for c in design:  # noise only on the channels the configuration records, in range
        assert {ch for ch, _ in c.noise} == set(MEASURED[c.config] + INPUTS[c.config])
        assert all(0.25 <= f <= 4.0 for _, f in c.noise)
        assert 120 <= c.duration_s <= 900 and 0.5 <= c.level <= 2.0


def test_design_is_deterministic_per_seed():
    assert M.draw_matrix(N, 3) == M.draw_matrix(N, 3)
    assert M.draw_matrix(N, 3) != M.draw_matrix(N, 4)
    with pytest.raises(ConfigError, match="cases"):
        M.draw_matrix(0, 1)


def test_magnitude_reaches_the_case_as_a_size_factor():
    c = next(c for c in M.draw_matrix(N, 2) if c.effect == ("quadratic_drag", "pendulum"))
    case = draw_case(c.config, c.seed, c.kind, magnitude=c.magnitude, spread=False,
                     effect=c.effect)
    assert case["effects"][0].params["c_q"] == pytest.approx(0.05 * c.magnitude)
    sensor = c.sensor()
    assert sensor.rate_hz == c.rate_hz and dict(sensor.noise_scale) == dict(c.noise)


def _row(config, effect, *, rate=1000.0, above=True, top1=False, none_ok=False,
         closure=50.0, magnitude=1.0, error=None):
    noise = {f"noise_{c}": None for c in NOISE_CHANNELS}
    return {"case": 0, "config": config, "effect": effect, "kind":
            "none" if effect == "none" else "single", "rate_hz": rate, "excitation": "sines",
            "duration_s": 200.0, "level": 1.0, "magnitude": None if effect == "none" else
            magnitude, **noise, "above_limit": None if effect == "none" else above,
            "top1_location": top1, "none_ok": none_ok, "closure_pct": closure,
            "limit_source": None if effect == "none" else "lower end of MAGNITUDES",
            "error": error}


def test_summary_numbers_overall_and_per_stratum():
    rows = [
        # swing: 2 effects above the limit, both right; 1 no-effect case, right
        _row("swing", "quadratic_drag@swing", top1=True, closure=90.0, rate=200.0),
        _row("swing", "quadratic_drag@swing", top1=True, closure=80.0, rate=200.0),
        _row("swing", "none", none_ok=True, closure=0.0, rate=200.0),
        # pendulum: 1 above (wrong), 1 below (right), 2 no-effect cases, one false alarm
        _row("pendulum", "backlash@pendulum", top1=False, closure=10.0, magnitude=4.0),
        _row("pendulum", "backlash@pendulum", above=False, top1=True, closure=20.0,
             magnitude=0.3),
        _row("pendulum", "none", none_ok=True, closure=0.0),
        _row("pendulum", "none", none_ok=False, closure=0.0, error="Boom: x"),
    ]
    s = M.summarise_matrix(rows)
    o = s["overall"]
    assert (o["cases"], o["effects_above"], o["effects_below"], o["none_cases"]) == (7, 3, 1, 3)
    assert o["top1_above"] == pytest.approx(2 / 3) and o["top1_below"] == 1.0
    assert o["false_alarm_rate"] == pytest.approx(1 / 3)
    assert o["median_closure_pct"] == pytest.approx(50.0)  # effect cases: 90, 80, 10, 20
    assert o["errors"] == 1
    by = {b["bin"]: b for b in s["strata"]["config"]}
    assert (by["swing"]["top1_above"], by["swing"]["false_alarm_rate"]) == (1.0, 0.0)
    assert by["swing"]["median_closure_pct"] == pytest.approx(85.0)
    assert (by["pendulum"]["top1_above"], by["pendulum"]["false_alarm_rate"]) == (0.0, 0.5)
    assert (by["pendulum"]["cases"], by["pendulum"]["errors"]) == (4, 1)
    rate = {b["bin"]: b["cases"] for b in s["strata"]["rate_hz"]}
    assert rate == {200.0: 3, 1000.0: 4}
    mag = {b["bin"]: b["cases"] for b in s["strata"]["magnitude"]}
    assert mag == {"0-0.6": 1, "0.6-1.7": 2, "1.7-5": 1}  # no-effect rows have none
    assert s["strata"]["noise_theta_rel"] == []  # no row has the stratum: no bins
    assert s["limit_sources"] == ["lower end of MAGNITUDES"]
    text = M.format_matrix(s)
    assert "by config:" in text and "lower end of MAGNITUDES" in text


def test_absorbed_effects_count_apart_and_none_is_right_for_them():
    rows = [_row("swing", "quadratic_drag@swing", top1=True),
            {**_row("swing", "angle_offset@swing", top1=False), "absorbed": True,
             "verdict": ["none"]},
            {**_row("swing", "angle_offset@swing", top1=False), "absorbed": True,
             "verdict": ["unexplained"]},
            {**_row("swing", "input_gain@tau_swing", top1=False), "absorbed": False,
             "verdict": ["none"]}]
    o = M.summarise_matrix(rows)["overall"]
    assert (o["effects_above"], o["absorbed"]) == (2, 2)
    assert o["top1_above"] == pytest.approx(0.5)  # the gain outside the bounds counts
    assert o["absorbed_ok"] == pytest.approx(0.5)
    assert "reproduce exactly" in M.format_matrix(M.summarise_matrix(rows))


def test_rows_are_judged_against_the_limits_known_now():
    limits = {"pendulum": {"backlash@pendulum": {"factor": 0.5, "method": "logistic fit"},
                           "cogging_torque@pendulum": {"factor": None,
                                                       "method": "not reached on the ladder"}}}
    rows = [_row("pendulum", "backlash@pendulum", above=False, top1=True, magnitude=0.7),
            _row("pendulum", "backlash@pendulum", above=True, top1=False, magnitude=0.3),
            _row("pendulum", "cogging_torque@pendulum", above=True, top1=False, magnitude=9.0),
            _row("pendulum", "spring_stiffness@pendulum", above=True, top1=True, magnitude=2.0),
            _row("pendulum", "none", none_ok=True)]
    judged = [M.with_limits(r, limits) for r in rows]
    assert [r["above_limit"] for r in judged] == [True, False, None, True, None]
    assert judged[0]["limit_source"] == "measured"
    assert judged[2]["limit_source"].startswith("measured: not reached")
    assert judged[3]["limit_source"] == "lower end of MAGNITUDES"  # no entry: the fallback
    o = M.summarise_matrix(rows, limits)["overall"]
    assert (o["effects_above"], o["effects_below"], o["limit_unknown"]) == (2, 1, 1)
    assert o["top1_above"] == 1.0 and o["top1_limit_unknown"] == 0.0
    assert M.summarise_matrix(rows)["overall"]["limit_unknown"] == 0  # as they were run


def test_rows_are_judged_against_their_own_case_limit():
    """A case's own limit is the paper-budget limit times its budget ratio: a short, noisy
    case (ratio 20) is below its limit at a magnitude above the paper's; a case without a
    ratio (its budget failed) is unknown, not above."""
    limits = {"pendulum": {"backlash@pendulum": {"factor": 0.5, "method": "logistic fit"}}}
    rows = [{**_row("pendulum", "backlash@pendulum", top1=False, magnitude=3.0), "case": 1},
            {**_row("pendulum", "backlash@pendulum", top1=True, magnitude=3.0), "case": 2},
            {**_row("pendulum", "backlash@pendulum", top1=True, magnitude=3.0), "case": 3},
            {**_row("pendulum", "none", none_ok=True), "case": 4}]
    ratios = {1: 20.0, 2: 0.5}
    o = M.summarise_matrix(rows, limits)["overall"]
    assert (o["effects_above"], o["top1_above"]) == (3, 2 / 3)
    judged = M.summarise_matrix(rows, limits, ratios)
    o = judged["overall"]
    assert (o["effects_above"], o["effects_below"], o["limit_unknown"]) == (1, 1, 1)
    assert o["top1_above"] == 1.0 and o["top1_below"] == 0.0
    assert judged["limit_sources"] == ["measured x the case's budget"]
    row = M.with_budget(M.with_limits(rows[0], limits), ratios)
    assert row["limit_factor"] == pytest.approx(10.0) and row["paper_limit_factor"] == 0.5


@pytest.mark.slow
def test_budget_ratio_grows_as_the_design_gets_poorer():
    """Real cases: one design near the paper's budget and one far poorer (half the
    excitation, x4 torque noise on a 851 s trial: drag's signature ~ level^2 and the
    torque noise enters as input noise), from the cases' trials without the effect."""
    from model.gap.selfcheck.budget import budget_ratios, case_budget
    from model.gap.selfcheck.limits import predicted_factors

    cases = {c.case: c for c in M.draw_matrix(204, 23)}
    paper = predicted_factors()
    near, poor = case_budget(cases[147], paper), case_budget(cases[39], paper)
    assert near["error"] is None and poor["error"] is None
    assert 0.3 < near["ratio"] < 3.0, near
    assert poor["ratio"] > 10.0, poor
    ratios = budget_ratios([near, poor, {"case": 5, "config": "pendulum",
                                         "effect": "backlash@pendulum", "factor": None}])
    assert ratios == {147: pytest.approx(near["ratio"]), 39: pytest.approx(poor["ratio"])}


def _fake(case):
    """A runner that answers at once: right on every case."""
    return {**case.strata(), "case": case.case, "above_limit": case.effect is not None,
            "top1_location": case.effect is not None, "none_ok": case.effect is None,
            "closure_pct": 100.0, "verdict": ["x"], "elapsed_s": 0.0, "error": None,
            "limit_source": "lower end of MAGNITUDES"}


def test_resume_skips_the_cases_already_in_the_file(tmp_path):
    out = tmp_path / "rows.jsonl"
    calls = []

    def runner(case):
        calls.append(case.case)
        return _fake(case)

    first = M.run_matrix(8, 5, out=out, runner=runner)
    assert calls == list(range(8)) and len(out.read_text().splitlines()) == 8
    assert first["summary"]["overall"]["top1_above"] == 1.0
    calls.clear()
    again = M.run_matrix(8, 5, out=out, runner=runner)
    assert calls == [] and again["rows"] == first["rows"]
    # an interrupted run: three rows written, the fourth torn
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])
    resumed = M.run_matrix(8, 5, out=out, runner=runner)
    assert calls == [3, 4, 5, 6, 7] and [r["case"] for r in resumed["rows"]] == list(range(8))
    with pytest.raises(ConfigError, match="another design"):
        M.run_matrix(9, 5, out=out, runner=runner)


def test_workers_run_whole_cases_in_processes(tmp_path):
    out = tmp_path / "rows.jsonl"
    res = M.run_matrix(4, 1, workers=2, out=out, runner=_fake)
    assert sorted(r["case"] for r in res["rows"]) == [0, 1, 2, 3]
    assert len(out.read_text().splitlines()) == 4


def test_detection_limit_from_the_ladder():
    f = np.repeat(LADDER, 10)
    step = detection_limit(f, f >= 0.4)  # separated: the first level at >= 90 %
    assert step["factor"] == pytest.approx(0.4) and "first ladder level" in step["method"]
    rng = np.random.default_rng(0)
    p = 1 / (1 + np.exp(-4 * np.log(f / 0.2)))
    fit = detection_limit(f, rng.random(f.size) < p)
    assert fit["method"] == "logistic fit" and 0.2 < fit["factor"] < 1.0
    assert detection_limit(f, f > 5)["factor"] is None


def test_detection_limits_file_and_fallback(tmp_path):
    path = tmp_path / "limits.json"
    assert detection_limits(path) is None
    assert limit_factor(None, "pendulum", ("backlash", "pendulum")) == (
        1.0, "lower end of MAGNITUDES")
    res = {"config": "pendulum", "reps": 4, "limits": {"backlash@pendulum": {
        "factor": 0.3, "method": "logistic fit", "size_at_limit": 0.0018, "errors": 0}}}
    save_limits(res, path)
    lim = detection_limits(path)
    assert limit_factor(lim, "pendulum", ("backlash", "pendulum")) == (0.3, "measured")
    assert limit_factor(lim, "system", ("backlash", "pendulum"), predicted={})[1] == (
        "lower end of MAGNITUDES")
    assert json.loads(path.read_text())["limits"]["pendulum"]["backlash@pendulum"]["reps"] == 4


def test_limit_carried_to_the_other_configuration_by_the_predicted_ratio():
    """A configuration without a measured ladder takes the joint's own configuration's
    limit x the ratio of the screen's predicted limits; a limit above the ladder there,
    or no prediction, leaves the lower end of the range."""
    lim = {"swing": {"quadratic_drag@swing": {"factor": 0.4},
                     "input_gain@tau_swing": {"factor": None, "method": "not reached on the ladder"}}}
    pred = {"swing": {"quadratic_drag@swing": 0.5, "input_gain@tau_swing": 100.0},
            "system": {"quadratic_drag@swing": 2.0, "input_gain@tau_swing": 0.05}}
    f, source = limit_factor(lim, "system", ("quadratic_drag", "swing"), predicted=pred)
    assert f == pytest.approx(1.6) and "measured in swing" in source
    assert limit_factor(lim, "system", ("input_gain", "tau_swing"), predicted=pred) == (
        1.0, "lower end of MAGNITUDES")
    assert limit_factor(lim, "system", ("quadratic_drag", "swing"), predicted={}) == (
        1.0, "lower end of MAGNITUDES")
    assert limit_factor(lim, "swing", ("quadratic_drag", "swing"), predicted=pred) == (
        0.4, "measured")


@pytest.mark.parametrize("argv, option", [
    (["--matrix", "--cases", "0"], "--cases"),
    (["--matrix", "--workers", "0"], "--workers"),
    (["--matrix", "--reps", "3"], "--reps"),
    (["--matrix", "--config", "swing"], "--config"),
    (["--detection", "--reps", "0"], "--reps"),
    (["--detection", "--cases", "3"], "--cases"),
    (["--matrix", "--detection"], "--matrix"),
    (["--json"], "--json"),
    (["--budget"], "--budget"),
    (["--matrix", "--out", "/no/such/folder/rows.jsonl"], "--out"),
    (["--outside", "--matrix"], "--outside"),
    (["--catalogue", "3"], "--catalogue"),
    (["--outside", "--config", "swing"], "--config"),
    (["--outside", "--catalogue", "-1"], "--catalogue"),
    (["--outside", "--out", "/no/such/folder/rows.jsonl"], "--out"),
])
def test_cli_refusals_name_the_option(argv, option, capsys):
    assert main(["gap-benchmark", *argv]) == 2
    assert option in capsys.readouterr().err


@pytest.mark.slow
def test_one_real_case_end_to_end():
    case = M.MatrixCase(case=0, seed=4242, config="pendulum", kind="single",
                        effect=Key("quadratic_drag", "pendulum"), magnitude=1.5,
                        noise=(("theta_rel", 1.0), ("omega_rel", 2.0), ("tau_gen", 0.5)),
                        duration_s=120.0, excitation="band_noise", level=1.0, rate_hz=1000.0)
    row = M.run_case(case)
    assert row["error"] is None, row["error"]
    assert row["truth"] == ["quadratic_drag:pendulum:c_q=0.075"]
    assert row["above_limit"] is True and row["noise_omega_rel"] == 2.0
    assert row["verdict"][0] == "quadratic_drag@pendulum" and row["top1_location"]
    assert row["closure_pct"] > 50 and row["elapsed_s"] > 0
    json.dumps(row)  # a JSON line


def test_misses_above_the_limit_are_told_apart():
    """A miss whose data did not demand an effect (the baseline without it fit within the
    noise) is counted apart from a wrong effect and from 'unexplained'."""
    rows = [_row("pendulum", "input_gain@tau_gen", top1=True),
            _row("pendulum", "input_gain@tau_gen"), _row("pendulum", "backlash@pendulum"),
            _row("pendulum", "backlash@pendulum")]
    for r, sig, verdict in zip(rows, (True, False, True, True),
                               (["input_gain@tau_gen"], ["none"], ["unexplained"],
                                ["spring_stiffness@pendulum"])):
        r.update(gap_significant=sig, verdict=verdict)
    o = M.summarise_matrix(rows)["overall"]
    assert o["top1_above"] == 0.25 and (o["demanded_above"], o["top1_demanded"]) == (3, 1 / 3)
    assert (o["missed_within_noise"], o["missed_unexplained"],
            o["missed_other_effect"]) == (1, 1, 1)
    assert "1 within the noise, 1 unexplained, 1 another effect named" in M.format_matrix(
        M.summarise_matrix(rows))


def test_a_truth_that_diverges_is_left_out_and_counted():
    rows = [_row("system", "spring_stiffness@pendulum", top1=True),
            _row("system", "spring_stiffness@pendulum", error="SimulationDiverged: x")]
    rows[1].update(invalid=True, verdict=["error"])
    o = M.summarise_matrix(rows)["overall"]
    assert (o["cases"], o["effects_above"], o["top1_above"]) == (1, 1, 1.0)
    assert (o["invalid_truth"], o["errors"]) == (1, 0)
    assert "1 left out" in M.format_matrix(M.summarise_matrix(rows))


def test_the_matrix_output_carries_the_detection_table(capsys):
    """`gap-benchmark --matrix` prints the predicted detection limits after its tables
    (from model/gap/data/detection_predicted.json, committed with the repository)."""
    from model.cli.gap import _print_detection_table

    _print_detection_table()
    out = capsys.readouterr().out
    assert "detection limits at the paper's data budget" in out
    assert "backlash@pendulum" in out and "x lower end" in out


def test_an_absorbed_effect_has_no_budget_ratio(tmp_path):
    """The swing-torque gain in swing is aliased in the paper's prediction (the baseline's
    parameters absorb it): its sd is numerically arbitrary, so no ratio; an aliased case
    row has none either."""
    import json

    from model.gap.selfcheck.budget import budget_ratios

    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps({"predictions": {"swing": {"limits": {
        "input_gain@tau_swing": {"factor": 119.0, "aliased": True},
        "quadratic_drag@swing": {"factor": 0.5, "aliased": False}}}}}))
    rows = [{"case": 1, "config": "swing", "effect": "input_gain@tau_swing", "factor": 0.9},
            {"case": 2, "config": "swing", "effect": "quadratic_drag@swing", "factor": 1.0},
            {"case": 3, "config": "swing", "effect": "quadratic_drag@swing", "factor": 1.0,
             "aliased": True}]
    assert budget_ratios(rows, pred) == {2: pytest.approx(2.0)}
