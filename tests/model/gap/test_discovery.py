"""Discovery beyond the catalogue (model.gap.discovery, SPEC section 11): the sparse
selection on signatures, the parsimony rule, and the whole step on emulated trials whose
hidden force the catalogue does not name."""

import numpy as np
import pytest

import model
from model.core.terms import Term
from model.data.bench import bench_trials
from model.gap import GapRules, diagnose
from model.gap.discovery.findings import alternatives, choose
from model.gap.discovery.signatures import Signatures, library, select_terms, term_sets
from model.gap.pipeline.screen import _Linearised
from model.gap.pipeline.stages import Score, Scored
from model.core.terms import kinds_for

#: real library kinds stand in for the synthetic columns
NAMES = [k.name for k in kinds_for("pendulum", "pendulum")]


def _signatures(n_seg=60, per=200, k=8, truth=((2, 0.8), (5, -0.4)), noise=0.05, seed=1):
    """Synthetic projected signatures: k random columns, a residual made of two of them
    plus white noise, segments of ``per`` rows."""
    rng = np.random.default_rng(seed)
    n = n_seg * per
    S = rng.normal(0.0, 1.0, (n, k))
    r = np.zeros(n)
    for j, c in truth:
        r -= c * S[:, j]  # r + S c = 0 at the truth
    r += rng.normal(0.0, noise, n)
    seg = np.repeat(np.arange(n_seg), per)
    lin = _Linearised(r, np.zeros((n, 0)), (), np.zeros((n, 0)), r, seg, n_seg)
    keys = [("pendulum", NAMES[j]) for j in range(k)]
    return Signatures(keys, S, {key: 1.0 for key in keys}, {}, lin)


def test_the_path_finds_the_true_terms_and_stops():
    sig = _signatures()
    path = select_terms(sig, "pendulum", threshold=10.0)
    assert [step["entered"] for step in path] == [NAMES[2], NAMES[5]]
    assert path[-1]["coefficients"] == pytest.approx([0.8, -0.4], abs=0.01)
    assert path[-1]["explained"] > 0.99


def test_no_term_enters_on_noise_alone():
    sig = _signatures(truth=())
    assert select_terms(sig, "pendulum", threshold=10.0) == []


def test_a_term_that_does_not_pay_for_itself_is_refused():
    """A true term whose robust Wald statistic is below ln(segments) + the threshold does
    not enter; the same term five times larger does."""
    weak = select_terms(_signatures(truth=((3, 0.001),)), "pendulum", threshold=10.0)
    assert weak == []
    strong = select_terms(_signatures(truth=((3, 0.005),)), "pendulum", threshold=10.0)
    assert [s["entered"] for s in strong] == [NAMES[3]]
    assert strong[0]["dbic"] > 10.0


def test_term_sets_are_the_prefixes_then_the_next_singles():
    sig = _signatures()
    paths = {"pendulum": select_terms(sig, "pendulum", threshold=10.0)}
    sets = term_sets(sig, paths, threshold=10.0)
    assert [tuple(k for k, _ in pairs) for _, pairs in sets][:2] == [(NAMES[2],),
                                                                     (NAMES[2], NAMES[5])]
    assert all(j == "pendulum" for j, _ in sets)


def _scored(closure):
    score = Score({}, closure, 0.0)
    return Scored(params=None, refit=None, free_run=score, short=score, fit={}, sims={},
                  channel_closure={})


def test_a_larger_set_must_pay_for_itself():
    one, two = (Term("pendulum", "omega", 1.0),), (Term("pendulum", "omega", 1.0),
                                                   Term("pendulum", "coulomb", 1.0))
    assert choose([(one, _scored(0.90)), (two, _scored(0.93))], "free_run") == 0
    assert choose([(one, _scored(0.80)), (two, _scored(0.93))], "free_run") == 1
    assert choose([(one, None), (two, _scored(0.5))], "free_run") == 1
    assert choose([(one, None)], "free_run") is None


def test_the_library_offers_each_joint_only_what_exists_there():
    assert {j for j, _ in library("pendulum")} == {"pendulum"}
    assert {j for j, _ in library("system")} == {"swing", "pendulum"}
    assert ("swing", "abs_tau_s_coulomb") not in library("system")


@pytest.mark.slow
def test_a_load_dependent_coulomb_friction_is_found_beyond_the_catalogue():
    """A Coulomb friction proportional to the spring torque (not in the catalogue; seed
    never tuned on): the verdict stays unexplained, and the discovery names the pendulum
    joint, a load-dependent Coulomb term near the truth, and closes most of the gap on the
    validation trial."""
    truth = model.default_params("pendulum").replace(
        terms=[Term("pendulum", "abs_tau_s_coulomb", -0.015)])
    tr = bench_trials("pendulum", truth, seed=80417, duration=300.0)
    doc = diagnose("pendulum", [tr[k] for k in ("train_1", "train_2", "train_3")],
                   [tr["validation"]], seed=3).document
    d = doc["discovery"]
    assert d["found"] and d["joint"] == "pendulum"
    assert doc["verdict"]["discovery"]["found"]
    assert d["closure_pct"] >= 70.0
    kinds = [t["kind"] for t in d["terms"]]
    assert "abs_tau_s_coulomb" in kinds or "abs_tau_g_coulomb" in kinds
    if kinds == ["abs_tau_s_coulomb"]:
        t = d["terms"][0]
        assert t["coefficient"] == pytest.approx(-0.015, rel=0.2)
        assert 0 < t["stderr"] < 0.2 * abs(t["coefficient"])


def test_alternatives_are_the_terms_the_found_span_reproduces():
    sig = _signatures(k=6)
    # column 4 is nearly column 2: an alternative way to write a force found as t2
    rng = np.random.default_rng(4)
    S = sig.S.copy()
    S[:, 4] = S[:, 2] + 0.05 * rng.normal(0.0, 1.0, S.shape[0])
    sig = Signatures(sig.keys, S, sig.steps, sig.aliased, sig.lin)
    alt = alternatives(sig, (Term("pendulum", NAMES[2], 1.0),))
    assert [a["kind"] for a in alt] == [NAMES[4]] and alt[0]["r2"] > 0.99


@pytest.mark.slow
def test_discovery_forced_on_a_case_without_a_gap_is_a_refusal():
    """No hidden force, 60 s trials (seed never tuned on): discovery asked for anyway finds
    nothing that pays for itself, and says why; the verdict stays none."""
    tr = bench_trials("pendulum", model.default_params("pendulum"), seed=60311, duration=60.0)
    doc = diagnose("pendulum", [tr[k] for k in ("train_1", "train_2", "train_3")],
                   [tr["validation"]], seed=1, rules=GapRules(discover="always")).document
    assert doc["verdict"]["effect"] == "none"
    d = doc["discovery"]
    assert d["found"] is False and d["reason"]
    assert doc["verdict"]["discovery"] == {"found": False, "reason": d["reason"]}
