"""Gap diagnosis (model.gap): which effect, how far the gap shrinks, the verdicts.

The fast tests use short emulated trials and a given baseline; the slow ones run the whole
diagnosis, baseline identification included, on hidden cases drawn with seeds that were
fixed before the diagnosis was ever run on them (777001...; the benchmark uses seed*1000+i
for small seeds, which never reach these).
"""

import dataclasses
import json

import pytest

import model
from model.data.bench import bench_trials
from model.cli.main import main
from model.core.effects import Effect
from model.core.errors import ConfigError, ParameterError
from model.gap.pipeline.diagnosis import diagnose
from model.gap.pipeline.key import Key
from model.gap.pipeline.rules import GapRules
from model.gap.selfcheck.cases import draw_case
from model.reports.gap import write_gap_html
from model.gap.pipeline.screen import candidate_list, screen
from model.identification.residuals import ResidualProblem, default_weights, filtered_inputs
from model.data.trials import write_trial

DURATION = 150.0


def _split(trials):
    return [trials[k] for k in ("train_1", "train_2", "train_3")], [trials["validation"]]


@pytest.fixture(scope="module")
def drag_case():
    base = model.default_params("pendulum")
    truth = base.replace(effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.12})])
    return base, truth, bench_trials("pendulum", truth, seed=41, duration=DURATION)


@pytest.fixture(scope="module")
def drag_result(drag_case):
    base, _, trials = drag_case
    train, val = _split(trials)
    return diagnose("pendulum", train, val, baseline=base)


def test_effect_parameters_by_qualified_name():
    p = model.default_params("pendulum").replace(
        effects=[Effect("backlash", "pendulum", {"delta": 0.01})])
    assert p["backlash:pendulum:delta"] == 0.01
    q = p.replace(**{"backlash:pendulum:delta": 0.02})
    assert q["backlash:pendulum:delta"] == 0.02 and p["backlash:pendulum:delta"] == 0.01
    assert q.vector()[model.core.layout.DELTA] == 0.02
    assert p.bound("backlash:pendulum:delta")[0] == 0.0
    with pytest.raises(ParameterError, match="not in this parameter set"):
        p["quadratic_drag:pendulum:c_q"]
    with pytest.raises(ParameterError, match="applies at"):
        p["backlash:swing:delta"]
    with pytest.raises(ParameterError, match="not an effect parameter"):
        p.replace(**{"backlash:pendulum:c_q": 1.0})


def test_candidates_cover_the_catalogue_per_config():
    assert ("input_delay", "tau_swing") in candidate_list("swing")
    assert all(loc in ("swing", "tau_swing") for _, loc in candidate_list("swing"))
    assert len(candidate_list("system")) == 17  # 9 rig-side + 8 sensor-side
    assert candidate_list("pendulum", ["backlash"]) == [("backlash", "pendulum")]
    with pytest.raises(ParameterError, match="unknown effect"):
        candidate_list("pendulum", ["friction"])


def test_screen_ranks_the_hidden_effect_first(drag_case):
    base, _, trials = drag_case
    train = [filtered_inputs(t, 20.0) for t in _split(trials)[0]]
    w = default_weights(train, ["theta_rel", "omega_rel"])
    prob = ResidualProblem("pendulum", base, ["J_2", "b_rel", "mu_2"], train, w,
                           segment_s=10.0, decimate=20, label="screen")
    ranked = screen(prob, base, candidate_list("pendulum"))
    top = max(ranked, key=lambda c: c.explained)
    assert top.key == ("quadratic_drag", "pendulum")
    assert top.sign_ok and top.dbic > 10
    # the one-step estimate has the right sign and order of magnitude
    assert 0.03 < top.params["c_q"] < 0.5


def test_diagnosis_names_the_effect_and_closes_the_gap(drag_result, tmp_path):
    doc = drag_result.document
    assert doc["verdict"]["effect"] == "quadratic_drag"
    assert doc["verdict"]["location"] == "pendulum"
    assert 0 < doc["verdict"]["confidence"] <= 1
    s = doc["shrink"]
    assert s["gap_significant"]
    for ch in ("theta_rel", "omega_rel"):
        assert s["fit_before"][ch] < s["fit_after"][ch] <= s["fit_ceiling"][ch] + 0.05
    assert s["closure_pct"] > 80
    # the re-identified drag is close to the truth
    top = doc["candidates"][0]
    assert (top["effect"], top["location"]) == ("quadratic_drag", "pendulum")
    assert top["params"]["c_q"] == pytest.approx(0.12, rel=0.15)
    assert top["validation_fit"]["omega_rel"] > s["fit_before"]["omega_rel"]
    for key in ("where", "candidates", "verdict", "shrink"):
        assert key in doc
    assert doc["where"]["significant"] and "pendulum" in doc["where"]["summary"]
    # the leader was refined on full-length simulations, and the report says so
    step = next(t for t in doc["trail"] if t["step"].startswith("refine the leader"))
    assert step["step"] == "refine the leader on full-length simulations"
    assert step["candidate"] == "quadratic_drag@pendulum"
    # the leader kept is the better of its segmented and its refined estimate
    best = max(step["closure_before"], step["closure_after"])
    assert top["score"] == pytest.approx(best, abs=1e-4)
    assert doc["decision"] == dataclasses.asdict(GapRules())
    json.dumps(doc, allow_nan=False)
    out = write_gap_html(tmp_path / "gap.html", drag_result)
    text = out.read_text()
    assert "quadratic_drag" in text and "plotly" in text and "noise floor" in text
    # per-channel evidence, the deciding score and the stability test are in the report
    assert f"carried by <b>{s['evidence_channel']}</b>" in text
    assert "Decided by: free-run simulation" in text
    assert "Parameter stability within each trial" in text and "b_rel" in text


def test_each_channel_is_weighed_by_its_own_noise(drag_result):
    """The noise-weighted sum: a channel's share of the gap is its excess over its own
    floor, and the closure is that of the sum of channel energies in floors."""
    s = drag_result.document["shrink"]
    ev = {r["channel"]: r for r in s["evidence"]}
    excess = {c: max(r["ratio_to_floor"] - 1.0, 0.0) for c, r in ev.items()}
    for c, r in ev.items():
        assert r["share_of_gap"] == pytest.approx(excess[c] / sum(excess.values()))
    assert s["residual_to_floor"] == pytest.approx(
        sum(r["ratio_to_floor"] for r in ev.values()) / len(ev))
    assert s["evidence_channel"] == max(excess, key=excess.get)
    # each channel's own closure is reported, and a channel's closure cannot exceed 1 by
    # more than its noise allows
    for c, v in s["closure_per_channel_pct"].items():
        assert v is None or v < 110


def test_verdict_weights_do_not_let_a_noisy_channel_hide_a_gap():
    """Unit check of the statistic: one channel 7 floors above, three noisy channels at
    their floors; the signal-relative sum would hide it (ratio 1.1), the weighted one not."""
    from model.gap.pipeline.scores import weighted
    energy = {"theta_rel": (7.0, 1.0, 2500.0), "theta_swing": (1.0, 1.0, 2500.0),
              "omega_rel": (40.0, 40.0, 1000.0), "omega_swing": (40.0, 40.0, 1000.0)}
    e, f = weighted(energy)
    assert (e, f) == (10.0, 4.0) and e / f > GapRules().gap_ratio
    signal_relative = (sum(v[0] / v[2] for v in energy.values())
                       / sum(v[1] / v[2] for v in energy.values()))
    assert signal_relative < GapRules().gap_ratio


def test_no_gap_gives_none():
    base = model.default_params("pendulum")
    trials = bench_trials("pendulum", base, seed=43, duration=DURATION)
    train, val = _split(trials)
    doc = diagnose("pendulum", train, val, baseline=base).document
    assert doc["verdict"]["effect"] == "none"
    assert not doc["shrink"]["gap_significant"]
    assert doc["shrink"]["residual_to_floor"] == pytest.approx(1.0, abs=0.1)


def test_a_gap_no_allowed_effect_closes_is_unexplained(drag_case):
    base, _, trials = drag_case
    train, val = _split(trials)
    doc = diagnose("pendulum", train, val, baseline=base,
                   effects=["cogging_torque", "input_delay"]).document
    assert doc["verdict"]["effect"] == "unexplained"
    assert doc["shrink"]["gap_significant"]


def test_a_candidate_whose_validation_run_diverges_is_left_out_not_fatal(drag_case,
                                                                         monkeypatch):
    """A re-identified model whose rig falls over on the validation trials (seen on a
    x13 cogging torque in system) is dropped with a warning; the diagnosis goes on."""
    import model.gap.pipeline.candidates as gd
    from model.core.errors import SimulationDiverged

    real = gd.simulate_trial

    def falls_over(trial, config, params, **kw):
        if any(e.name == "quadratic_drag" for e in params.effects):
            raise SimulationDiverged("diverged at t = 1 s", t=1.0, index=1000)
        return real(trial, config, params, **kw)

    monkeypatch.setattr(gd, "simulate_trial", falls_over)
    base, _, trials = drag_case
    train, val = _split(trials)
    with pytest.warns(RuntimeWarning, match="diverged.*left out"):
        doc = diagnose("pendulum", train, val, baseline=base).document
    assert doc["verdict"]["effect"] != "quadratic_drag"
    assert all(c["effect"] != "quadratic_drag" or c["score"] is None
               for c in doc["candidates"])


def test_bad_requests(drag_case):
    base, _, trials = drag_case
    train, val = _split(trials)
    with pytest.raises(ConfigError, match="validation"):
        diagnose("pendulum", train, [], baseline=base)
    with pytest.raises(ConfigError, match="baseline parameters are for"):
        diagnose("pendulum", train, val, baseline=model.default_params("swing"))
    with pytest.raises(ParameterError, match="unknown effect"):
        diagnose("pendulum", train, val, baseline=base, effects=["wobble"])


def test_gap_cli_writes_report(drag_case, tmp_path, capsys):
    base, _, trials = drag_case
    paths = []
    for k in ("train_1", "train_2", "validation"):
        paths.append(str(write_trial(tmp_path / f"{k}.csv", trials[k])))
    base.to_json(tmp_path / "base.json")
    rc = main(["gap", "--config", "pendulum", "--train", *paths[:2], "--validate", paths[2],
               "--params", str(tmp_path / "base.json"), "--out", str(tmp_path / "r.json"),
               "--html", str(tmp_path / "r.html")])
    assert rc == 0
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["verdict"]["effect"] == "quadratic_drag"
    out = capsys.readouterr().out
    assert "verdict: quadratic_drag at pendulum" in out and "gap closed" in out
    assert "decided by free-run simulation" in out and "evidence carried by: " in out
    assert "x its floor" in out
    assert (tmp_path / "r.html").stat().st_size > 100_000
    rc = main(["gap", "--config", "pendulum", "--train", paths[0], "--validate", paths[2],
               "--effects", "wobble", "--out", str(tmp_path / "x.json")])
    assert rc == 2 and "unknown effect" in capsys.readouterr().err


def _hidden(config, seed, kind):
    case = draw_case(config, seed, kind)
    trials = bench_trials(config, case["truth"], seed=seed)
    train, val = _split(trials)
    return case, diagnose(config, train, val).document


@pytest.mark.slow
@pytest.mark.parametrize("config,seed,kind", [
    ("pendulum", 777001, "none"), ("pendulum", 777002, "single"),
    ("pendulum", 777003, "single"), ("pendulum", 777004, "single"),
    ("system", 777005, "none"), ("system", 777006, "single"),
    ("swing", 777007, "none"), ("swing", 777008, "single"),
])
def test_hidden_cases_full_protocol(config, seed, kind):
    case, doc = _hidden(config, seed, kind)
    v = doc["verdict"]
    if kind == "none":
        assert v["effect"] == "none", doc["shrink"]
    else:
        (eff,) = case["effects"]
        assert (v["effect"], v["location"]) == (eff.name, eff.location), (eff.label, v)
        assert doc["shrink"]["closure_pct"] > 60


def test_an_unconverged_baseline_is_refined_before_calling_a_gap_unexplained():
    """A baseline stopped after one iteration leaves a 'gap' no effect closes; the diagnosis
    refines the baseline on full-length simulations and finds no gap instead of calling it
    unexplained (system cases 25 and 34 of the gap benchmark did this)."""
    truth = model.default_params("pendulum").replace(
        b_rel=0.2 * 1.3, mu_2=0.149 * 0.8, J_2=0.494 * 1.02)
    trials = bench_trials("pendulum", truth, seed=77, duration=DURATION)
    train, val = _split(trials)
    rough_rules = dataclasses.replace(GapRules(), baseline_iterations=1, baseline_refine=1,
                                      polish_iterations=0)  # the old behaviour
    # only an effect the data do not show is on the list, so no effect can absorb the
    # rough baseline's misfit
    only = ["cogging_torque"]
    rough = diagnose("pendulum", train, val, effects=only, rules=rough_rules).document
    assert rough["shrink"]["gap_significant"], rough["shrink"]
    assert rough["verdict"]["effect"] == "unexplained"
    assert rough["decision"]["polish_iterations"] == 0
    assert "refined on full-length" not in rough["baseline"]["method"]
    doc = diagnose("pendulum", train, val, effects=only,
                   rules=dataclasses.replace(rough_rules, polish_iterations=8)).document
    assert doc["verdict"]["effect"] == "none", doc["verdict"]
    assert not doc["shrink"]["gap_significant"]
    assert doc["shrink"]["residual_to_floor"] < rough["shrink"]["residual_to_floor"]
    assert "refined on full-length" in doc["baseline"]["method"]
    # the baseline reported is the refined one, not the rough one it started from
    assert doc["baseline"]["params"] != rough["baseline"]["params"]


def test_a_real_gap_stays_unexplained_after_the_baseline_is_refined(drag_case):
    """Refining the baseline cannot absorb a real unmodelled effect (quadratic drag, with
    only other effects on the list): the verdict stays unexplained."""
    _, _, trials = drag_case
    train, val = _split(trials)
    doc = diagnose("pendulum", train, val, effects=["cogging_torque"]).document
    assert doc["verdict"]["effect"] == "unexplained", doc["verdict"]
    assert "refined on full-length" in doc["baseline"]["method"]
    assert doc["shrink"]["residual_to_floor"] > 1.25


def test_a_second_effect_is_judged_on_the_gap_the_first_leaves():
    """Case 6 of the system benchmark: the first effect closes 0.85, both close 0.998. An
    absolute 0.15 more closure could never be reached there; 0.148 of the 0.150 left is
    98 % of it, so the pair stays. Half of what is left, or a gain within the floor, is not
    enough."""
    from types import SimpleNamespace as S

    from model.gap.pipeline.rules import second_accepted

    rules = GapRules()
    one = S(closure=0.8498, gain=3.0)
    assert second_accepted(one, S(closure=0.9976, gain=3.6), rules)
    assert not second_accepted(one, S(closure=0.92, gain=3.6), rules)  # 47 % of the rest
    assert not second_accepted(one, S(closure=0.9976, gain=3.05), rules)  # within the floor
    low = S(closure=0.2773, gain=1.0)  # case 33: the refined leader alone
    assert second_accepted(low, S(closure=0.7061, gain=2.0), rules)
    assert not second_accepted(low, S(closure=0.5, gain=2.0), rules)  # 31 % of the rest
    # the rules decide: a lower bar on the share of the rest lets the 47 % pair stay
    lenient = dataclasses.replace(rules, second_closure=0.45)
    assert second_accepted(one, S(closure=0.92, gain=3.6), lenient)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rules.second_closure = 0.4


def test_a_refit_frees_the_effect_and_its_joint_and_adds_the_effect_once():
    """The parameters a refit frees: every parameter of the effect (shape ones too) and the
    baseline's fitted parameters of the joint it acts on; with no stage to run, the start
    with the effect added (once, even if the start has it) comes back unchanged."""
    from model.gap.pipeline.refit import RefitData, RefitJob, RefitResult, refit
    from model.identification.options import IdentifyOptions

    base = model.default_params("pendulum")
    eff = Effect("stribeck_friction", "pendulum", {"d_mu": 0.02, "v_s": 0.1})
    data = RefitData("pendulum", base, ["J_2", "b_rel", "J_1"], [], {},
                     IdentifyOptions(max_iterations=0))
    res = refit(RefitJob([eff], "test"), data)
    assert isinstance(res, RefitResult) and res.stages == () and res.simulations == 0
    assert res.free == ("stribeck_friction:pendulum:d_mu", "stribeck_friction:pendulum:v_s",
                        "J_2", "b_rel")  # J_1 is the swing's
    assert [(e.name, e.location) for e in res.params.effects] == [(eff.name, eff.location)]
    again = refit(RefitJob([eff], "test", start=res.params), data)
    assert len(again.params.effects) == 1
    assert again.to_dict() == {"free": list(res.free), "iterations": 0, "simulations": 0,
                               "stages": [], "profile": []}


def test_after_failed_leaders_the_next_candidates_are_tried_and_kept_only_if_chosen(
        monkeypatch):
    """A significant gap the leaders' refits left: the next two candidates by their
    profiled ratio (not the leaders again, not one whose profile lowers nothing) are
    re-identified from the refined baseline; their result replaces the leaders' only when
    one of them is chosen."""
    from types import SimpleNamespace

    import model.gap.pipeline.polish as P
    from model.gap.pipeline.refit import RefitData
    from model.gap.pipeline.screen import Candidate
    from model.gap.pipeline.stages import Baseline, Choice, Polished, Screened, Selection
    from model.identification.options import IdentifyOptions

    base = Baseline(model.default_params("pendulum"), ["J_2"], {"method": "segmented"})
    gap = SimpleNamespace(significant=True)
    monkeypatch.setattr(P, "polish_baseline", lambda run, b, train: Polished(b, gap))
    monkeypatch.setattr(P, "matched_test", lambda *a: {"matched": "leaders"})
    tried = []

    def refit_all(run, data, g, leaders):
        tried.append([c.key for c in leaders])
        return {c.key: object() for c in leaders}

    monkeypatch.setattr(P, "refit_all", refit_all)

    from model.core.effects import CATALOGUE

    def cand(name, lm, dbic, explained):
        spec = CATALOGUE[name]
        params = {p: 0.5 * (lo + hi) for p, (lo, hi) in zip(spec.params, spec.search)}
        return Candidate(name, "pendulum", params, lm, dbic, explained, True)

    screened = Screened(RefitData("pendulum", base.params, ["J_2"], [], {}, IdentifyOptions()),
                        [cand("spring_stiffness", 19.0, 15.0, 0.02),
                         cand("quadratic_drag", 18.0, 12.0, 0.019),
                         cand("backlash", 7.3, 3.5, 0.02), cand("cogging_torque", 2.1, -5, 0.0),
                         cand("angle_offset", 1.0, -6, 0.0)])
    failed = Choice({("spring_stiffness", "pendulum"): object()}, "free_run", [],
                    Selection([], None), {})
    ratios = {"spring_stiffness": 0.01, "quadratic_drag": 0.02, "backlash": 0.2,
              "cogging_torque": 0.6, "angle_offset": 1.1}
    monkeypatch.setattr(P, "profile_ratio", lambda effect, data, cancel: ratios[effect.name])
    from model.runtime.executor import LocalExecutor
    run = SimpleNamespace(rules=GapRules(), executor=LocalExecutor(), cancel=None)
    for chosen_next, expect in ((["backlash"], "blind"), ([], "leaders")):
        blind = Choice({}, "short", [], Selection(chosen_next, None), {"matched": "blind"})
        monkeypatch.setattr(P, "choose", lambda *a, b=blind: b)
        tried.clear()
        trail = []
        _, _, out = P.after_polish(run, base, gap, screened, failed, [], (trail, {}, {}))
        assert tried == [[("backlash", "pendulum"), ("cogging_torque", "pendulum")]]
        assert out.matched == {"matched": expect}
        assert len(trail) == 1
        assert trail[0]["step"].startswith(
            "re-identify the candidates whose profile over their whole range lowers the "
            "segmented cost most (the screen's leaders closed nothing"
            if expect == "blind" else "re-identified the next candidates by screen LM")


@pytest.mark.slow
def test_a_baseline_that_had_not_converged_is_not_an_effect():
    """Matrix seed 29, case 16: no effect, sums of sines, the capped baseline misses the
    validation trial by 450 floors, and a refit with a cubic spring term (k_3 = -0.006)
    closed 99.97 % of it: the refit's joint had found the baseline's own optimum. The
    chosen model with its effect dropped fits within the noise, so the verdict is none
    and the report's baseline is the restarted one. Since the diagnosis reads start
    velocities over 5 ms, the capped baseline of this case already fits (1.22 floors, no
    significant gap), and no effect is refitted at all: then the baseline's gap must be
    within the noise (the restart itself is tested in test_restart.py)."""
    from model.gap.selfcheck.cases import ALL_KEYS, draw_case
    from model.gap.selfcheck.matrix import draw_matrix, emulated

    case = next(c for c in draw_matrix(204, 29) if c.case == 16)
    drawn = draw_case(case.config, case.seed, case.kind, spread=False, pool=ALL_KEYS)
    trials, _ = emulated(case, drawn["truth"])
    doc = diagnose(case.config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                   [trials["validation"]], seed=case.case).document
    assert doc["verdict"]["effect"] == "none", doc["verdict"]
    if not doc["trail"]:  # the baseline converged: nothing to restart from
        assert not doc["shrink"]["gap_significant"], doc["shrink"]
        return
    step = doc["trail"][-1]
    assert step["step"].startswith("the chosen model with its effect dropped")
    assert step["candidate"] == "spring_stiffness@pendulum" and not step["still_a_gap"]
    assert step["effect_kept"] is False
    assert "restarted from the joint" in doc["baseline"]["method"]


def _matrix_case_doc(seed: int, number: int, **fixed) -> dict:
    """A case of a recorded matrix design diagnosed again; ``fixed`` (effect, magnitude)
    pins what the design then drew (the designs draw from the whole catalogue, and new
    entries move which effect a cell gets)."""
    from dataclasses import replace

    from model.gap.selfcheck.cases import ALL_KEYS, draw_case
    from model.gap.selfcheck.matrix import draw_matrix, emulated

    case = replace(draw_matrix(204, seed)[number], **fixed)
    drawn = draw_case(case.config, case.seed, case.kind, magnitude=case.magnitude or 1.0,
                      spread=False, effect=case.effect, pool=ALL_KEYS)
    trials, _ = emulated(case, drawn["truth"])
    return diagnose(case.config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                    [trials["validation"]], seed=case.case).document


@pytest.mark.slow
def test_a_torque_gain_the_baseline_absorbs_is_profiled_not_screened_out():
    """Matrix seed 67, case 88: a 19 % generator-torque gain in pendulum (486 s multisines
    at 1 kHz) was named a cubic spring with confidence 0.999. The gain is a common scale
    of every baseline parameter but the spring curve, so the identified baseline took up
    what it could, the gain's screen statistic fell under its threshold and the cubic term
    explained the rest. Its signature lies 99 % in the baseline's span, so it is profiled
    instead, joins the refits and the validation trials prefer it."""
    doc = _matrix_case_doc(67, 88, effect=Key("input_gain", "tau_gen"), magnitude=9.525)
    gain = next(c for c in doc["candidates"] if c["effect"] == "input_gain")
    assert gain["screen_dbic"] < GapRules().screen_dbic and gain["aliased_share"] > 0.99, gain
    step = next(s for s in doc["trail"] if "cannot judge" in s["step"])
    assert "input_gain@tau_gen" in step["joined"], step
    found = [(e["effect"], e["location"]) for e in doc["verdict"]["effects"]]
    assert found[:1] == [("input_gain", "tau_gen")], doc["verdict"]
    assert doc["verdict"]["effects"][0]["params"]["g"] == pytest.approx(0.1905, abs=0.01)


@pytest.mark.slow
def test_a_baseline_polished_to_convergence_leaves_no_gap_for_an_effect():
    """Matrix seed 67, case 51: no effect in system (187 s band noise at 500 Hz). The
    baseline refined for 8 full-length evaluations left the angles 11 times their floor
    and the blind refits named a cubic spring; refined to convergence it fits within the
    noise, so the verdict is none and no blind refit runs."""
    doc = _matrix_case_doc(67, 51)
    assert doc["verdict"]["effect"] == "none", doc["verdict"]
    assert "refined on full-length simulations" in doc["baseline"]["method"]
    assert not doc["shrink"]["gap_significant"]
    assert not any("profile over their whole range" in s["step"] for s in doc["trail"])


@pytest.mark.slow
def test_a_dead_zone_the_chord_profile_misranks_is_followed_down_its_valley():
    """Matrix seed 71, case 15: a dead zone of 0.052 rad in pendulum (379 s band noise at
    200 Hz), the pendulum resting on either side. The chord-profiled cost rose past
    0.029 rad, so the profile's re-identified points all lay below it and the refit
    stopped at 0.031 (`unexplained`). Walking the grid outwards with warm-started joints
    reaches the valley: the dead zone is named and sized, decided on the short
    simulations (its free run is chaotic)."""
    doc = _matrix_case_doc(71, 15, effect=Key("backlash", "pendulum"), magnitude=8.6667)
    found = [(e["effect"], e["location"]) for e in doc["verdict"]["effects"]]
    assert found[:1] == [("backlash", "pendulum")], doc["verdict"]
    assert doc["verdict"]["effects"][0]["params"]["delta"] == pytest.approx(0.0524, rel=0.15)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "issue 38: the held-out test now sees only the selection part (the first 60 % of the "
    "validation trial): log-odds 5.87 against its threshold 8.29 (18.66 on the whole "
    "trial), so this cogging torque near its detection limit is none; the split raises "
    "the limits the matrix measured on whole trials"))
def test_a_leader_only_the_held_out_test_sees_is_named_after_the_baseline_is_refined():
    """Matrix seed 79, case 156: a cogging torque (A 0.016 N m, n 6) in pendulum, 209 s
    multisines at 200 Hz. The energy test saw no gap (1.15 floors) and the leader, the
    cogging torque, lowered the validation energy by under accept_gain floors, so the
    verdict was none, while the held-out likelihood-ratio test preferred it at log-odds
    18 against 8.3. Against the refined baseline the test still prefers it: named."""
    doc = _matrix_case_doc(79, 156, effect=Key("cogging_torque", "pendulum"),
                           magnitude=0.5333)
    assert not doc["shrink"]["gap_significant"]
    found = [(e["effect"], e["location"]) for e in doc["verdict"]["effects"]]
    assert found[:1] == [("cogging_torque", "pendulum")], doc["verdict"]
    step = next(s for s in doc["trail"] if "held-out likelihood-ratio" in s["step"])
    assert step["log_odds"] > step["threshold"] and step["candidate"] == "cogging_torque@pendulum"
    assert "refined on full-length simulations" in doc["baseline"]["method"]


@pytest.mark.slow
@pytest.mark.parametrize("jacobian", [
    pytest.param("fd", marks=pytest.mark.xfail(strict=True, reason=(
        "issue 38: chosen on the selection part (60 % of the validation trial), the exact "
        "twin angle_offset@pendulum (theta_0 -0.0733, confidence 0.996) is named, as with "
        "sensitivity Jacobians"))),
    pytest.param("auto", marks=pytest.mark.xfail(strict=True, reason=(
        "issue 36: with sensitivity Jacobians the swing offset's capped refits end on "
        "another path (segmented closure 0.80, refined 0.89, against 0.85 and 0.998 with "
        "differences) and its twin is named (closure 95.4 %)")))])
def test_an_encoder_offset_beyond_its_twins_bounds_is_named_where_it_is(jacobian,
                                                                        monkeypatch):
    """Matrix seed 79, case 93: a swing encoder offset of -0.075 rad in system (810 s band
    noise at 500 Hz). Its exact twin, an offset on the pendulum's angle, needs theta_s
    moved past its bound, yet led after the segmented refits (closure 0.95) while the
    swing offset's own refit stopped short (0.85) and, as the leader's twin, was never
    refined. Refined beside the leader it closes the gap: named, the twin listed as
    equivalent. With the default Jacobian (sensitivities in ``system``) the contender's
    capped refits stop short of it: a known verdict change, strict, so that the test says
    when it is fixed."""
    from model.identification import residuals

    monkeypatch.setattr(residuals, "DEFAULT_JACOBIAN", jacobian)
    doc = _matrix_case_doc(79, 93, effect=Key("angle_offset", "swing"), magnitude=15.0)
    found = [(e["effect"], e["location"]) for e in doc["verdict"]["effects"]]
    assert found[:1] == [("angle_offset", "swing")], doc["verdict"]
    assert doc["shrink"]["closure_pct"] > 99.0
    assert any(s["step"].startswith("refine a close contender")
               and s["candidate"] == "angle_offset@swing" for s in doc["trail"])


@pytest.mark.slow
def test_a_gain_that_only_rescales_the_swing_is_not_named_on_a_rig_without_one():
    """Matrix seed 83, case 111: no effect, swing, 568 s sines at 2 kHz. The identified
    baseline stopped 10^5 floors off; the swing-torque gain's refit reached the optimum
    (J_tot, b_1, mu_1 and the gravity torque scaled by 1 + g, an exact equivalent), and
    dropping the gain alone left it 10^4 floors off, so the gain was named with confidence
    1.0. The restart moves the gain into the joint's parameters: the verdict is none."""
    doc = _matrix_case_doc(83, 111, duration_s=568.0)
    assert doc["verdict"]["effect"] == "none", doc["verdict"]
    assert "restarted from the joint re-identified with input_gain@tau_swing" in \
        doc["baseline"]["method"]
    step = next(s for s in doc["trail"] if "effect dropped" in s["step"])
    assert not step["still_a_gap"] and max(step["validation_ratio_to_floor"].values()) < 5
