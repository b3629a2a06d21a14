"""The residual learned corrector (nn_corrector.hpp NnCorrectorConfig::residual, ground/learned.py
export.json "policy") and its labels (ground/residual_labels.py, OracleCorrector.
expected_residual). docs/learning.md, "Residual on feedback".
"""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from flight import _core
from flight.errors import InputError
from ground.flight_blob import read_fixed_blob, write_fixed_blob
from ground.learned import (
    SHIPPED_MODELS,
    apply_feedback_base,
    make_learned_corrector,
    model_arc_half_angle_rad,
    model_dropped_outputs,
    model_feedback_base,
    model_policy,
)
from ground.onnx_corrector import OnnxCorrector
from ground.oracle import _Arc
from ground.residual_labels import LabelConfig, ResidualLabeller
from ground.scenario import scenario_from_dict
from ground.simulation import SimulationSettings, feedback_config, fsw_config, simulate
from tests.scenarios import SHORT_J2J6_MISSION

ALPHA_DEG = 5.0


@pytest.fixture(scope="module")
def short():
    return scenario_from_dict(tomllib.loads(SHORT_J2J6_MISSION))


def _model_dir(root, blob: bytes, policy: str, base: dict | None = None,
               arc_half_angle_deg: float | None = None):
    d = root / "lstm"
    d.mkdir(parents=True)
    (d / "flight.blob").write_bytes(blob)
    info = {"arch": "lstm", "policy": policy, **({"feedback_base": base} if base else {}),
            **({"arc_half_angle_deg": arc_half_angle_deg} if arc_half_angle_deg else {})}
    (d / "export.json").write_text(json.dumps(info))
    return root


def test_zero_network_residual_is_feedback_bit_for_bit(short, tmp_path):
    # The shipped LSTM with its head zeroed: the network runs but outputs exactly 0.
    model = read_fixed_blob((SHIPPED_MODELS / "lstm" / "flight.blob").read_bytes())
    model = replace(model, head_w=np.zeros_like(model.head_w),
                    head_b=np.zeros_like(model.head_b))
    root = _model_dir(tmp_path / "zero", write_fixed_blob(model), "residual-feedback",
                      {"retarget_e": True}, math.degrees(short.arc_half_angle_rad))
    st = SimulationSettings(model_dir=str(root))
    res = simulate(short, "lstm", seed=3, alpha_deg=ALPHA_DEG, settings=st)
    fb = simulate(short, "feedback", seed=3, alpha_deg=ALPHA_DEG)
    assert res.fsw_counters["corrector_failures"] == 0
    assert res.fsw_counters["trims"] > 0 and res.arcs_flown > 2  # trims and arcs were flown
    assert res.final_r_eci_m == fb.final_r_eci_m
    assert res.miss_distance_m == fb.miss_distance_m and res.dv_used_mps == fb.dv_used_mps
    assert res.fsw_counters == fb.fsw_counters
    # A model without "feedback_base" (exported before session 9) flies on the feedback it
    # was trained on, without the closing manoeuvres' e rows, and one without
    # "arc_half_angle_deg" (before session 14) the 15 deg arcs of its training episodes:
    # that feedback on those plans, bit for bit.
    legacy = _model_dir(tmp_path / "legacy", write_fixed_blob(model), "residual-feedback")
    res_l = simulate(short, "lstm", seed=3, alpha_deg=ALPHA_DEG,
                     settings=SimulationSettings(model_dir=str(legacy)))
    fb_l = simulate(replace(short, arc_half_angle_rad=math.radians(15.0)), "feedback", seed=3,
                    alpha_deg=ALPHA_DEG, settings=SimulationSettings(retarget_e=False))
    assert res_l.dv_planned_mps == fb_l.dv_planned_mps != res.dv_planned_mps
    assert res_l.final_r_eci_m == fb_l.final_r_eci_m and res_l.fsw_counters == fb_l.fsw_counters
    assert res_l.final_r_eci_m != res.final_r_eci_m  # the two bases fly differently here
    # The same zero network in the direct form is open loop, not feedback.
    direct = _model_dir(tmp_path / "direct", write_fixed_blob(model), "direct")
    ol = simulate(short, "lstm", seed=3, alpha_deg=ALPHA_DEG,
                  settings=SimulationSettings(model_dir=str(direct)))
    assert ol.fsw_counters["dv_corrections_mps"] == 0.0 and ol.fsw_counters["trims"] == 0


def _with_timing(blob: bytes) -> bytes:
    """The shipped LSTM holds its timing output at exactly 0 (dropped, export.json); this copy
    gives it a constant ~9 s (head bias 300 x 3.05e-5 ks) so that the timing sum is exercised."""
    model = read_fixed_blob(blob)
    assert model.head_b[3] == 0 and not np.any(model.head_w[3])
    model.head_b[3] = 300
    return write_fixed_blob(model)


def test_residual_adds_the_network_to_feedback(short, tmp_path):
    """At every decision of a feedback-flown loop: residual == feedback + direct network, with
    the shipped LSTM's blob (a constant timing output added); lstm-float's residual form
    likewise with ONNX."""
    blob = _with_timing((SHIPPED_MODELS / "lstm" / "flight.blob").read_bytes())
    # The feedback the shipped model flies on (its export.json "feedback_base").
    fb_cfg = apply_feedback_base(feedback_config(SimulationSettings()),
                                 model_feedback_base("lstm"))
    rc = _core.NnCorrectorConfig()
    rc.residual, rc.feedback = True, fb_cfg
    residual, direct = _core.NnCorrector(blob, rc), _core.NnCorrector(blob)
    feedback = _core.FeedbackCorrector(fb_cfg)
    root = tmp_path / "float"
    shutil.copytree(SHIPPED_MODELS / "lstm", root / "lstm")
    meta = json.loads((root / "lstm" / "export.json").read_text())
    (root / "lstm" / "export.json").write_text(json.dumps({**meta,
                                                           "policy": "residual-feedback"}))
    assert make_learned_corrector("lstm-float", root, fb_cfg)._feedback is not None
    flt = make_learned_corrector("lstm-float", root, fb_cfg)
    flt_direct = OnnxCorrector(SHIPPED_MODELS / "lstm" / "model.onnx")
    seen = {"arc": 0, "coast": 0, "nonzero": 0, "timing": 0}

    class Check(_core.Corrector):
        def __init__(self) -> None:
            super().__init__("check")

        def decide(self, inp):
            r, f, d = residual.decide(inp), feedback.decide(inp), direct.decide(inp)
            rf, df = flt.decide(inp), flt_direct.decide(inp) or _core.Adjustment()
            arc = inp.before_arc and not inp.trim
            seen["arc" if arc else "coast"] += 1
            dv_d = np.asarray(d.dv_correction_rtn_mps)
            seen["nonzero"] += bool(arc and np.any(dv_d != 0.0))
            seen["timing"] += bool(arc and d.timing_shift_s != 0.0)
            np.testing.assert_array_equal(np.asarray(r.dv_correction_rtn_mps),
                                          np.asarray(f.dv_correction_rtn_mps) + dv_d)
            assert r.timing_shift_s == f.timing_shift_s + d.timing_shift_s
            assert (r.request_replan, r.coast_burn) == (f.request_replan, f.coast_burn)
            np.testing.assert_allclose(np.asarray(rf.dv_correction_rtn_mps),
                                       np.asarray(f.dv_correction_rtn_mps)
                                       + np.asarray(df.dv_correction_rtn_mps), atol=1e-12)
            return f

    out = simulate(short, "feedback", seed=4, alpha_deg=ALPHA_DEG,
                   corrector_factory=lambda truth, sc: Check())
    assert out.fsw_counters["corrector_failures"] == 0
    assert seen["arc"] > 2 and seen["coast"] > 2 and seen["nonzero"] > 0 and seen["timing"] > 0


def test_policy_is_read_from_export_json(tmp_path):
    blob = (SHIPPED_MODELS / "lstm" / "flight.blob").read_bytes()
    assert model_policy("lstm", _model_dir(tmp_path / "a", blob, "residual-feedback")) \
        == "residual-feedback"
    assert make_learned_corrector("lstm", tmp_path / "a").residual
    assert not make_learned_corrector("lstm", _model_dir(tmp_path / "d", blob, "direct")).residual
    (tmp_path / "e" / "lstm").mkdir(parents=True)  # no export.json: a first-form model
    (tmp_path / "e" / "lstm" / "flight.blob").write_bytes(blob)
    assert model_policy("lstm", tmp_path / "e") == "direct"
    # The shipped models are the residual form (ground/data/models/README.md).
    assert model_policy("lstm") == model_policy("gru") == "residual-feedback"
    with pytest.raises(InputError, match="policy must be one of"):
        model_policy("lstm", _model_dir(tmp_path / "b", blob, "bogus"))


def _state_at_first_arc(short, alpha_deg: float):
    """The first arc decision of a feedback-flown run: its input's pieces and the truth."""
    got = {}

    class Grab(_core.Corrector):
        def __init__(self, truth) -> None:
            super().__init__("grab")
            self.truth = truth
            self.fb = _core.FeedbackCorrector(feedback_config(SimulationSettings()))

        def decide(self, inp):
            adj = self.fb.decide(inp)
            if inp.before_arc and not inp.trim and inp.arc_index >= 0 and not got:
                a = inp.plan.arcs[inp.arc_index]
                got["arc"] = _Arc(a.t_start_s + inp.t_ns / 1e9 - inp.t_plan_s,
                                  np.asarray(a.dv_rtn_mps))
                got["mass"], got["t"] = inp.mass_kg, inp.t_ns / 1e9
                got["base"] = np.array([*adj.dv_correction_rtn_mps, adj.timing_shift_s])
                got["waypoint"] = inp.next_waypoint
                got["truth_state"] = self.truth.state()
                got["mass_true"] = self.truth.mass_kg
            return adj

    simulate(short, "feedback", seed=5, alpha_deg=alpha_deg,
             corrector_factory=lambda truth, sc: Grab(truth))
    return got


def _labeller_at(short, got, alpha_deg: float, truth_seed: int, **kw) -> ResidualLabeller:
    from ground.simulation import with_alpha
    from ground.truth import TruthModel

    sc = with_alpha(short, alpha_deg)
    truth = TruthModel(sc, np.random.default_rng(truth_seed))
    truth.propagator.reset(got["truth_state"], got["t"])
    truth.force.mass_kg = got["mass_true"]
    return ResidualLabeller(sc, truth, feedback_config(SimulationSettings()), **kw)


def test_residual_label_is_a_function_of_the_state_and_reaches_the_waypoint(short):
    alpha = 15.0
    got = _state_at_first_arc(short, alpha)
    seeds = [(9, 0, k) for k in range(3)]
    args = (got["arc"], got["mass"], got["t"], got["base"], got["waypoint"])
    labels = []
    for truth_seed in (1, 2):  # two different futures of the truth, the same state now
        lab = _labeller_at(short, got, alpha, truth_seed)
        r, w0, w1, flights = lab.label(*args, seeds)
        labels.append(r)
        assert flights == 3 + 4
    np.testing.assert_array_equal(labels[0], labels[1])  # not the truth's own future
    # Flown (not predicted): the label brings the draws' mean waypoint error (da, a di) down,
    # and the linear prediction w1 agrees with the flown mean to a tenth of the start.
    def mean_err(u):
        return float(np.linalg.norm(np.mean(
            [lab.waypoint_error(got["arc"], u, got["mass"], got["t"], got["waypoint"], sd)
             for sd in seeds], 0)))

    before, after = mean_err(got["base"]), mean_err(got["base"] + labels[0])
    print(f"mean waypoint error: feedback {before:.1f} m, + label {after:.1f} m "
          f"(predicted {w1:.1f} m); label {np.round(labels[0], 4)}")
    assert math.isclose(before, w0, rel_tol=1e-12)
    assert after < 0.5 * before
    assert abs(after - w1) <= 0.1 * before
    # Other draws give another label: the draws, not the truth, are the randomness.
    r_other, *_ = lab.label(*args, [(10, 0, k) for k in range(3)])
    assert not np.array_equal(r_other, labels[0])
    # Without execution errors feedback's own target is the label's: the residual is what its
    # linear model misses, small next to the arc (an independent check of the sign and scale).
    quiet = _labeller_at(short, got, 0.0, 1)
    quiet_r, *_ = quiet.label(*args, seeds)
    assert np.linalg.norm(quiet_r[:3]) < 0.2 * np.linalg.norm(got["arc"].dv_rtn_mps)


def test_labeller_flies_feedback_and_records_residual_labels(short):
    fb_cfg = feedback_config(SimulationSettings())
    lab = {}

    def make(truth, sc):
        lab["c"] = ResidualLabeller(sc, truth, fb_cfg, draws=2, seed=7)
        return lab["c"]

    res = simulate(short, "feedback", seed=6, alpha_deg=ALPHA_DEG, corrector_factory=make)
    fb = simulate(short, "feedback", seed=6, alpha_deg=ALPHA_DEG)
    assert res.final_r_eci_m == fb.final_r_eci_m  # labelling does not change the flight
    decs = lab["c"].decisions
    c = res.fsw_counters
    # One label per decision before an arc.
    assert len(decs) == c["decisions"] - c["coast_decisions"] - c["trim_decisions"] > 2
    assert all(d.label.shape == (4,) and np.all(np.isfinite(d.label)) for d in decs)
    assert all(d.flights == 2 + 4 for d in decs)
    with pytest.raises(InputError, match="draws"):
        ResidualLabeller(short, None, fb_cfg, draws=0)


def test_nominal_target_asks_only_for_what_the_execution_errors_cost(short):
    """LabelConfig(target="nominal"): the label aims at feedback's own error-free outcome, not
    at the plan's waypoint. Without execution errors every draw *is* that outcome, so the label
    is exactly zero, where the waypoint label is not (it also asks for what feedback's linear
    model and its spreading of corrections leave); with errors it is a one-flight-dearer label."""
    got = _state_at_first_arc(short, 15.0)
    seeds = [(9, 0, k) for k in range(3)]
    args = (got["arc"], got["mass"], got["t"], got["base"], got["waypoint"])
    quiet = _labeller_at(short, got, 0.0, 1, config=LabelConfig(target="nominal"))
    r0, w0, _, flights = quiet.label(*args, seeds)
    assert flights == 3 + 4 + 1
    assert w0 == 0.0 and np.all(r0 == 0.0)
    r_wp, *_ = _labeller_at(short, got, 0.0, 1).label(*args, seeds)
    assert np.linalg.norm(r_wp[:3]) > 0.0
    noisy = _labeller_at(short, got, 15.0, 1, config=LabelConfig(target="nominal"))
    r15, w15, w15_after, _ = noisy.label(*args, seeds)
    assert w15 > 0.0 and w15_after < w15 and np.all(np.isfinite(r15))


def test_label_target_is_validated():
    with pytest.raises(InputError, match="label_target"):
        LabelConfig(target="somewhere")
    from ground.dataset import DatasetConfig, config_dict

    with pytest.raises(InputError, match="--label-target"):
        DatasetConfig(label_target="somewhere").validate()
    with pytest.raises(InputError, match="--label-target needs --labels residual"):
        DatasetConfig(labels="oracle", label_target="nominal").validate()
    # The default stays out of the campaign hash (datasets made before it keep their id).
    assert "label_target" not in config_dict(DatasetConfig())
    assert config_dict(DatasetConfig(label_target="nominal"))["label_target"] == "nominal"


def test_feedback_base_is_read_from_export_json(tmp_path):
    """A residual model flies on the feedback its labels were taken against (export.json
    "feedback_base"); models exported before the key flew without the e rows."""
    blob = (SHIPPED_MODELS / "lstm" / "flight.blob").read_bytes()
    legacy = _model_dir(tmp_path / "l", blob, "residual-feedback")
    assert model_feedback_base("lstm", legacy) == {"retarget_e": False}
    on = _model_dir(tmp_path / "n", blob, "residual-feedback", {"retarget_e": True})
    assert model_feedback_base("lstm", on) == {"retarget_e": True}
    assert make_learned_corrector("lstm", on).config.feedback.retarget_e
    assert not make_learned_corrector("lstm", legacy).config.feedback.retarget_e
    # The shipped models (session 11) were trained on today's base (ground/data/models/README.md).
    assert model_feedback_base("lstm") == model_feedback_base("gru") == {"retarget_e": True}
    # The copy keeps every other setting, and the caller's config is not changed.
    cfg = feedback_config(SimulationSettings(replan_threshold_m=1234.0))
    cfg.deadband_m, cfg.trim_max_dv_mps, cfg.spread_corrections = 7.0, 1.5, False
    out = apply_feedback_base(cfg, {"retarget_e": False})
    assert out.retarget_e is False and cfg.retarget_e is True
    assert (out.deadband_m, out.trim_max_dv_mps, out.spread_corrections,
            out.replan_threshold_m) == (7.0, 1.5, False, 1234.0)
    for bad in ({"retarget_e": 1}, {"deadband_m": 5.0}, [True]):
        with pytest.raises(InputError, match="feedback_base"):
            model_feedback_base("lstm", _model_dir(tmp_path / f"b{len(str(bad))}", blob,
                                                   "residual-feedback", bad))


def test_dropped_outputs_are_read_from_export_json(tmp_path):
    """export.json "dropped_outputs" (cubecorr export --drop-outputs) as output indices; none
    without the key; anything but a list of label names is refused, naming the field."""
    blob = (SHIPPED_MODELS / "lstm" / "flight.blob").read_bytes()
    d = _model_dir(tmp_path / "none", blob, "residual-feedback")
    assert model_dropped_outputs("lstm", d) == ()
    info = json.loads((d / "lstm" / "export.json").read_text())
    for value, expected in ((["shift_s"], (3,)), (["dv_n_mps", "dv_r_mps"], (0, 2))):
        (d / "lstm" / "export.json").write_text(json.dumps({**info, "dropped_outputs": value}))
        assert model_dropped_outputs("lstm-float", d) == expected
    for bad in (["timing"], "shift_s", [3]):
        (d / "lstm" / "export.json").write_text(json.dumps({**info, "dropped_outputs": bad}))
        with pytest.raises(InputError, match="dropped_outputs"):
            model_dropped_outputs("lstm", d)
    # The shipped models hold the learned timing at 0 (docs/learning.md, "Session 11").
    assert model_dropped_outputs("lstm") == model_dropped_outputs("gru") == (3,)


def test_export_records_the_training_feedback_base(tmp_path):
    """export.json "feedback_base" comes from the training dataset's manifest: a dataset that
    records the e rows gives {"retarget_e": true}, one made before the key {"retarget_e": false}
    (ground/export.py feedback_base_of_training)."""
    from ground.dataset import DatasetConfig, config_dict, episode_params
    from ground.export import feedback_base_of_training

    for cfg, expected in ((DatasetConfig(), True), (DatasetConfig(feedback_retarget_e=False),
                                                    False)):
        d = tmp_path / str(expected)
        d.mkdir()
        (d / "train.json").write_text(json.dumps(
            {"dataset_manifest": {"config": config_dict(cfg)}}))
        assert feedback_base_of_training(d) == {"retarget_e": expected}
        # The legacy base leaves the campaign members (and so the campaign id) as they were.
        assert ("feedback_retarget_e" in episode_params(cfg, 0, {})) is expected
    (tmp_path / "none").mkdir()  # no train.json: the legacy base
    assert feedback_base_of_training(tmp_path / "none") == {"retarget_e": False}


def test_a_model_flies_the_arcs_of_its_training_episodes(tmp_path, short):
    """export.json "arc_half_angle_deg" (ground/learned.py): the planner arc half-width of the
    model's training episodes, which it flies; models exported before session 14 (no key) were
    trained on 15 deg arcs, the shipped ones since session 15 on 7.5 deg. Anything but a number
    in (0, 15] is refused, naming the field."""
    blob = (SHIPPED_MODELS / "lstm" / "flight.blob").read_bytes()
    legacy = _model_dir(tmp_path / "legacy", blob, "residual-feedback")
    assert model_arc_half_angle_rad("lstm", legacy) == math.radians(15.0)
    assert model_arc_half_angle_rad("lstm") == model_arc_half_angle_rad("gru") == \
        math.radians(7.5)
    new = _model_dir(tmp_path / "new", blob, "residual-feedback", None, 7.5)
    assert model_arc_half_angle_rad("lstm-float", new) == math.radians(7.5)
    # The tick of a learned controller plans with them; feedback with the scenario's.
    assert fsw_config(short, SimulationSettings(model_dir=str(legacy)),
                      "lstm").planner.arc_half_angle_rad == math.radians(15.0)
    assert fsw_config(short, SimulationSettings(), "feedback").planner.arc_half_angle_rad == \
        short.arc_half_angle_rad == math.radians(7.5)
    info = json.loads((new / "lstm" / "export.json").read_text())
    for bad in (0.0, 16.0, "7.5", True, None):
        (new / "lstm" / "export.json").write_text(json.dumps({**info,
                                                              "arc_half_angle_deg": bad}))
        with pytest.raises(InputError, match=r"arc_half_angle_deg must be a number in \(0, 15\]"):
            model_arc_half_angle_rad("lstm", new)


def test_export_records_the_training_arcs(tmp_path):
    """export.json "arc_half_angle_deg" comes from the training dataset's manifest (cubecorr
    dataset writes the scenario's); a dataset made before the key flew 15 deg arcs."""
    from ground.export import arc_half_angle_of_training

    d = tmp_path / "new"
    d.mkdir()
    (d / "train.json").write_text(json.dumps({"dataset_manifest": {"arc_half_angle_deg": 7.5}}))
    assert arc_half_angle_of_training(d) == 7.5
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "train.json").write_text(json.dumps({"dataset_manifest": {}}))
    assert arc_half_angle_of_training(tmp_path / "old") == 15.0
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "train.json").write_text(json.dumps(
        {"dataset_manifest": {"arc_half_angle_deg": "wide"}}))
    with pytest.raises(InputError, match=r"arc_half_angle_deg must be a number in \(0, 15\]"):
        arc_half_angle_of_training(tmp_path / "bad")


def test_the_direct_network_paths_plan_with_the_models_arcs(monkeypatch):
    """The bench's and the PIL's direct-network flight software (ground/bench.py
    make_flight_software direct_nn, ground/pil_fsw.py) plan with the network's arcs
    (ground/learned.py model_arc_half_angle_rad), not the scenario's. The shipped networks fly
    the scenario's 7.5 deg since session 15, so a network of 15 deg arcs stands in for them
    here: the PIL compares the host with itself, so only this catches a path that loses them."""
    from ground import bench, learned, pil_fsw

    wide = math.radians(15.0)
    assert model_arc_half_angle_rad("lstm") != wide  # the stand-in differs from the shipped
    monkeypatch.setattr(learned, "model_arc_half_angle_rad", lambda name, model_dir="": wide)
    assert pil_fsw._fsw_config().planner.arc_half_angle_rad == wide
    stream = bench.tick_stream(1, controller="lstm", direct_nn=True)
    fsw = bench.make_flight_software(stream.x0, stream.p0, "lstm", direct_nn=True)
    narrow = bench.make_flight_software(stream.x0, stream.p0, "feedback")
    assert fsw.plan.maneuvers[1].n_arcs < narrow.plan.maneuvers[1].n_arcs
