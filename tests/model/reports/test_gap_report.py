"""The gap report's selection/report split, held-out closure, effect shares, noise floors and
widened bounds: in the HTML report and in what ``ipwec gap`` prints.

One small diagnosis (100 s trials, a given baseline, one effect to consider: about 20 s)
feeds every test; the multi-effect and widened-bound cases are that result's document
with rows of the shape the diagnosis writes put in.
"""

import copy
import dataclasses
import json

import pytest

import model
from model.cli.main import main
from model.core.effects import Effect
from model.data.bench import bench_trials
from model.data.trials import write_trial
from model.gap.pipeline.diagnosis import diagnose
from model.reports.gap import effect_shares, held_out_sentence, write_gap_html


@pytest.fixture(scope="module")
def small():
    base = model.default_params("pendulum")
    truth = base.replace(effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.12})])
    trials = bench_trials("pendulum", truth, seed=41, duration=100.0)
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    res = diagnose("pendulum", train, [trials["validation"]], baseline=base,
                   effects=["quadratic_drag"])
    return base, trials, res


def _two_effects_widened(res):
    """The result with a second effect's row in held_out.models and a widened bound."""
    doc = copy.deepcopy(res.document)
    ho = doc["held_out"]
    first = ho["models"][0]
    ho["models"] = [{**first, "share_pct": 80.0, "closure_pct": 80.0,
                     "closure_interval_pct": [75.0, 84.5]},
                    {"model": first["model"] + "+input_delay@pendulum", "closure_pct": 95.9,
                     "closure_interval_pct": [95.3, 96.6], "share_pct": 15.9,
                     "residual_to_floor": 1.2}]
    ho["closure_pct"], ho["closure_interval_pct"] = 95.9, [95.3, 96.6]
    doc["baseline"]["bounds_widened"] = [{"parameter": "m_2", "at": "upper",
                                          "bounds_before": [0.5, 15.0],
                                          "bounds_after": [0.5, 29.5],
                                          "value_before": 15.0, "value_after": 19.8}]
    doc["baseline"]["at_bound"] = []
    return dataclasses.replace(res, document=doc)


def test_the_document_has_a_split_and_a_held_out_closure(small):
    doc = small[2].document
    assert doc["split"]["has_report_part"] and doc["split"]["report_share"] == 0.4
    assert doc["shrink"]["part"] == "selection"
    assert doc["held_out"]["closure_pct"] > 80
    json.dumps(doc, allow_nan=False)
    line = held_out_sentence(doc)
    assert line.startswith("held-out closure ") and "on the last 40 % of each validation " \
        "trial, untouched by any choice" in line
    lo, hi = doc["held_out"]["closure_interval_pct"]
    assert f"[{lo:.1f}, {hi:.1f}]" in line
    assert [r["effect"] for r in effect_shares(doc)] == ["quadratic_drag at pendulum"]


def test_html_report_shows_split_held_out_shares_floors_and_widened_bounds(small, tmp_path):
    res = _two_effects_widened(small[2])
    text = write_gap_html(tmp_path / "gap.html", res).read_text()
    assert "<h3>Selection and report split</h3>" in text
    assert "the last part only reports" in text and "validation_1" in text
    assert ("Held-out closure 95.9 % [95.3, 96.6] on the last 40 % of each validation trial, "
            "untouched by any choice") in text
    ho = res.document["held_out"]
    assert "times its noise floor" in text and "90 % interval %" in text
    assert f"{ho['baseline_residual_to_floor']:.3g}" in text
    # each effect's share of the held-out closure, with the model's interval
    assert "its share of the held-out closure %" in text
    assert "input_delay at pendulum" in text and "<td>15.9</td>" in text
    assert "<td>[95.3, 96.6]</td>" in text and "<td>[75, 84.5]</td>" in text
    # the noise floor per channel: method and source, and the spectra with the method
    assert "<h3>Noise floor</h3>" in text
    for ch, fl in res.floors["validation_1"].items():
        row = (f"<td>validation_1</td><td>{ch}</td><td>{fl['method']}</td>"
               f"<td>{fl['source']}</td>")
        assert row in text
        assert f"noise floor {ch} ({fl['method']}, {fl['source']})" in text
    # the widened bound
    assert "<h3>Bounds widened for the baseline</h3>" in text
    assert "<td>m_2</td><td>upper</td><td>[0.5, 15]</td><td>[0.5, 29.5]</td>" in text


def test_html_report_without_a_report_part_says_so(small, tmp_path):
    res = small[2]
    doc = copy.deepcopy(res.document)
    doc["held_out"] = None
    doc["split"]["has_report_part"] = False
    doc["split"]["parts"] = [{"trial": "validation_1", "selection_s": 100.0, "report_s": 0.0}]
    text = write_gap_html(tmp_path / "g.html", dataclasses.replace(res, document=doc)).read_text()
    assert "No held-out closure: the validation trials are too short to cut" in text
    assert "the closure shown is the whole trials" in text
    assert "Bounds widened" not in text


def test_gap_cli_prints_the_held_out_line_and_each_share(small, tmp_path, capsys,
                                                          monkeypatch):
    base, trials, res = small
    shown = _two_effects_widened(res)
    paths = [str(write_trial(tmp_path / f"{k}.csv", trials[k])) for k in ("train_1",
                                                                          "validation")]
    base.to_json(tmp_path / "base.json")
    monkeypatch.setattr("model.gap.diagnose", lambda *a, **k: shown)
    rc = main(["gap", "--config", "pendulum", "--train", paths[0], "--validate", paths[1],
               "--params", str(tmp_path / "base.json"), "--out", str(tmp_path / "r.json")])
    assert rc == 0
    out = capsys.readouterr().out
    assert ("held-out closure 95.9 % [95.3, 96.6] on the last 40 % of each validation trial, "
            "untouched by any choice") in out
    assert "  quadratic_drag at pendulum: adds 80.0 % (held-out closure 80.0 % [75.0, 84.5]" \
        in out
    assert "  input_delay at pendulum: adds 15.9 % (held-out closure 95.9 % [95.3, 96.6]" in out
    assert "% on the selection part;" in out
    assert "baseline bound widened: m_2 on its upper bound 15; range [0.5, 15] -> " \
        "[0.5, 29.5], identified again at 19.8" in out


def test_the_baseline_section_says_how_the_torques_were_read_and_the_known_lags_value():
    from model.reports.gap import _baseline_section

    b = {"input_hold": {"reading": "sampled", "decided": "on the training trials",
                        "cost_held": 5.52, "cost_sampled": 5.48},
         "known_sensors": [{"joint": "pendulum", "source": "trial metadata (velocity_pendulum:"
                            " derivative 269.182)", "tau_v": 7.147e-4,
                            "tau_v_range": [6.274e-4, 8.461e-4],
                            "tau_v_chosen": "by the training trials' angle and velocity columns"}]}
    html_text = _baseline_section(b)
    assert "read as <b>sampled</b>" in html_text and "held 5.52, sampled 5.48" in html_text
    assert "tau_v = 0.715 ms within [0.627, 0.846] ms" in html_text
    assert "read as" not in _baseline_section({"known_sensors": []})
