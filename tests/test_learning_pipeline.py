"""The learning pipeline end to end on a tiny configuration (docs/learning.md): cubecorr dataset
(4 oracle episodes of the 3-day J2-J6 mission), train (1 epoch, 1 x 8 LSTM, 2 folds), export, and
the lstm / lstm-float correctors flying the result. Checks that every file is written and loads,
not accuracy. Plus the clear errors for a corrupted or truncated dataset, model dir and blob.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from flight import _core
from flight.errors import InputError
from flight.inference import load_network
from ground.cli import main
from ground.dataset import load_dataset
from ground.export import ort_session, requantize_model
from ground.learned import make_learned_corrector
from ground.simulation import SimulationSettings, simulate
from ground.train import load_checkpoint
from tests.scenarios import SHORT_J2J6_MISSION


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    root = tmp_path_factory.mktemp("learn")
    scen = root / "short.toml"
    scen.write_text(SHORT_J2J6_MISSION)
    ds, models = root / "ds", root / "models"
    assert main(["dataset", str(ds), "--scenario", str(scen), "--episodes", "4", "--workers",
                 "1", "--json"]) == 0
    assert main(["train", str(ds), "--out", str(models), "--arch", "lstm", "--epochs", "1",
                 "--layers", "1", "--hidden", "8", "--folds", "2", "--json"]) == 0
    assert main(["export", str(models / "lstm"), "--json"]) == 0
    return {"root": root, "scenario": scen, "ds": ds, "models": models}


def test_every_file_loads(pipeline):
    ds = load_dataset(pipeline["ds"])
    assert len(ds.x) == 4 and all(x.shape[1] == _core.NN_FEATURES for x in ds.x)
    assert all(len(x) == len(y) and y.shape[1] == 4 for x, y in zip(ds.x, ds.y, strict=True))
    d = pipeline["models"] / "lstm"
    _, cfg, _ = load_checkpoint(d)
    assert cfg.hidden == 8 and cfg.epochs == 1
    metrics = json.loads((d / "metrics.json").read_text())
    assert len(metrics["folds"]) == 2 and np.isfinite(metrics["cv_val_loss_mean"])
    assert (d / "training_curve.png").stat().st_size > 1000
    ort_session(d / "model.onnx")
    net = load_network((d / "flight.blob").read_bytes())
    assert net.info.input_size == _core.NN_FEATURES and net.info.output_size == 4
    export = json.loads((d / "export.json").read_text())
    assert export["onnx_vs_torch_max_abs"] <= 1e-5
    # The default labels are the residual on feedback, so the model is the residual form.
    assert ds.manifest["config"]["labels"] == "residual"
    assert export["policy"] == "residual-feedback"
    assert make_learned_corrector("lstm", pipeline["models"]).residual
    assert metrics["final_epochs"] == 1  # the folds' median best epoch of a 1-epoch run


def test_export_calibrates_on_every_dataset_episode(pipeline):
    """The blob's int16 input ranges come from all 4 episodes (training and held-out), with
    the export's margin: recomputed here from the Parquet rows, independently of the
    quantiser (offset = mid-range, scale = margin x half-range / 32767)."""
    from ground.export import EXPORT_QUANT
    from ground.flight_blob import read_fixed_blob

    d = pipeline["models"] / "lstm"
    held = np.load(d / "calibration.npz")
    assert sum(k.startswith("x") for k in held.files) == 1  # 4 episodes: one held out
    rows = np.concatenate(load_dataset(pipeline["ds"]).x)
    lo, hi = rows.min(0), rows.max(0)
    model = read_fixed_blob((d / "flight.blob").read_bytes())
    spread = hi > lo  # constant features get a tiny nonzero scale instead
    assert EXPORT_QUANT.input_margin == 8.0
    np.testing.assert_allclose(model.in_offset, (lo + hi) / 2, rtol=1e-6, atol=1e-30)
    np.testing.assert_allclose(model.in_scale[spread],
                               (8.0 * (hi - lo) / 2 / 32767)[spread], rtol=1e-6)
    q = json.loads((d / "export.json").read_text())["quantisation"]
    assert q["calibrated_on"] == "calibration_all.npz" and q["calibration_sequences"] == 4
    assert q["calibration_rows"] == len(rows) and q["calibration_inputs_clamped"] == 0


def test_requantize_reproduces_the_blob_from_onnx_alone(pipeline, tmp_path):
    d = tmp_path / "lstm"
    shutil.copytree(pipeline["models"] / "lstm", d)
    (d / "model.pt").unlink()  # as the shipped model directories: no checkpoint
    before = (d / "flight.blob").read_bytes()
    rec = json.loads((d / "export.json").read_text())
    (d / "flight.blob").write_bytes(b"")
    assert main(["export", str(d), "--requantize", "--json"]) == 0
    assert (d / "flight.blob").read_bytes() == before
    assert json.loads((d / "export.json").read_text()) == rec
    onnx = (d / "model.onnx").read_bytes()
    (d / "model.onnx").write_bytes(onnx[:-1] + bytes([onnx[-1] ^ 1]))
    with pytest.raises(InputError, match=r"not the file export\.json recorded"):
        requantize_model(d)
    assert main(["export", str(d), "--requantize"]) == 2
    (d / "export.json").unlink()
    assert main(["export", str(d), "--requantize"]) == 2


def test_oracle_sequence_recorded_from_a_dataset(pipeline, tmp_path):
    """tools/record_nn_sequences.py --from-dataset: the Parquet's episodes in order, unchanged,
    until --steps rows; the shipped models' own training dataset is refused."""
    import importlib.util

    from ground.learned import SHIPPED_MODELS

    path = Path(__file__).resolve().parents[1] / "tools" / "record_nn_sequences.py"
    spec = importlib.util.spec_from_file_location("record_nn_sequences", path)
    rec = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rec)
    ds = load_dataset(pipeline["ds"])
    rows, seed = rec.from_dataset(pipeline["ds"], len(ds.x[0]) + 1)  # takes two episodes
    assert len(rows) == 2 and seed == 0
    for got, want in zip(rows, ds.x[:2], strict=True):
        np.testing.assert_array_equal(got, want)
    out = tmp_path / "oracle.npz"
    rec.save(out, rows, seed, "oracle")
    z = np.load(out)
    assert list(z["episode_start"]) == [0, len(ds.x[0])] and str(z["flown_by"]) == "oracle"
    bad = tmp_path / "ds"
    shutil.copytree(pipeline["ds"], bad)
    man = json.loads((bad / "dataset.json").read_text())
    trained_on = json.loads((SHIPPED_MODELS / "lstm" / "train.json").read_text())
    (bad / "dataset.json").write_text(json.dumps(
        {**man, "campaign_id": trained_on["dataset_manifest"]["campaign_id"]}))
    with pytest.raises(SystemExit, match="training dataset of the shipped"):
        rec.from_dataset(bad, 10)


def test_the_exported_model_flies(pipeline, tmp_path):
    import tomllib

    from ground.scenario import scenario_from_dict

    sc = scenario_from_dict(tomllib.loads(SHORT_J2J6_MISSION))
    st = SimulationSettings(model_dir=str(pipeline["models"]))
    fixed = simulate(sc, "lstm", seed=2, alpha_deg=3.0, settings=st)
    flt = simulate(sc, "lstm-float", seed=2, alpha_deg=3.0, settings=st)
    assert fixed.fsw_counters["corrector_failures"] == flt.fsw_counters["corrector_failures"] == 0
    assert fixed.fsw_counters["dv_corrections_mps"] > 0.0
    assert np.isfinite(fixed.miss_distance_m) and np.isfinite(flt.miss_distance_m)


def test_corrupted_or_truncated_dataset_is_refused(pipeline, tmp_path):
    bad = tmp_path / "ds"
    shutil.copytree(pipeline["ds"], bad)
    data = (bad / "dataset.parquet").read_bytes()
    (bad / "dataset.parquet").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="corrupt or truncated"):
        load_dataset(bad)
    (bad / "dataset.parquet").write_bytes(data)
    man = json.loads((bad / "dataset.json").read_text())
    (bad / "dataset.json").write_text(json.dumps({**man, "rows": man["rows"] + 1}))
    with pytest.raises(InputError, match="manifest says"):
        load_dataset(bad)
    (bad / "normalization.json").unlink()
    with pytest.raises(InputError, match=r"normalization\.json is missing"):
        load_dataset(bad)
    assert main(["train", str(bad), "--out", str(tmp_path / "m"), "--epochs", "1"]) == 2


def test_corrupted_model_dir_is_refused(pipeline, tmp_path):
    bad = tmp_path / "lstm"
    shutil.copytree(pipeline["models"] / "lstm", bad)
    ck = (bad / "model.pt").read_bytes()
    (bad / "model.pt").write_bytes(ck[: len(ck) // 3])
    with pytest.raises(InputError, match=r"model\.pt is corrupt or truncated"):
        load_checkpoint(bad)
    assert main(["export", str(bad)]) == 2
    (bad / "model.pt").unlink()
    with pytest.raises(InputError, match=r"model\.pt is missing"):
        load_checkpoint(bad)
    with pytest.raises(InputError, match="the gru blob holds a lstm network"):
        make_learned_corrector("gru", bad)
    (bad / "flight.blob").unlink()
    with pytest.raises(InputError, match=r"no flight\.blob for the lstm corrector"):
        make_learned_corrector("lstm", bad)


def test_corrupted_blob_is_refused(pipeline, tmp_path):
    blob = bytearray((pipeline["models"] / "lstm" / "flight.blob").read_bytes())
    blob[100] ^= 0x40
    (tmp_path / "flight.blob").write_bytes(bytes(blob))
    with pytest.raises(InputError, match="CRC"):
        make_learned_corrector("lstm", tmp_path)
    (tmp_path / "flight.blob").write_bytes(bytes(blob[:200]))
    with pytest.raises(InputError, match="NnCorrector"):
        make_learned_corrector("lstm", tmp_path)


def test_dagger_dataset_flies_the_residual_policy(pipeline, tmp_path):
    """``cubecorr dataset --policy-model-dir M`` (DAgger, docs/learning.md): the episodes are
    flown by the residual model M instead of feedback, so their states, and from the first
    corrected arc on their features, differ from the feedback-flown dataset's on the same
    conditions; the first decision (nothing corrected yet) is the same."""
    ds2 = tmp_path / "dagger"
    assert main(["dataset", str(ds2), "--scenario", str(pipeline["scenario"]), "--episodes",
                 "1", "--workers", "1", "--policy-model-dir", str(pipeline["models"] / "lstm"),
                 "--json"]) == 0
    dagger, base = load_dataset(ds2), load_dataset(pipeline["ds"])
    assert dagger.manifest["config"]["policy_model_dir"] == str(pipeline["models"] / "lstm")
    x_d, x_b = dagger.x[0], base.x[0]
    np.testing.assert_array_equal(x_d[0], x_b[0])
    n = min(len(x_d), len(x_b))
    assert len(x_d) != len(x_b) or not np.array_equal(x_d[:n], x_b[:n])


def test_dagger_policy_dir_without_a_model_is_refused(pipeline, tmp_path):
    assert main(["dataset", str(tmp_path / "d"), "--scenario", str(pipeline["scenario"]),
                 "--episodes", "1", "--workers", "1", "--policy-model-dir",
                 str(tmp_path / "nothing"), "--json"]) == 2


def test_export_can_drop_an_output(pipeline, tmp_path):
    """--drop-outputs shift_s: the exported network gives exactly 0.0 there (ONNX, the float
    blob and the quantised blob), and the other outputs are the full export's, bit for bit in
    ONNX (the zeroed head row touches no other output)."""
    from ground.export import OnnxStepper

    d = tmp_path / "lstm"
    shutil.copytree(pipeline["models"] / "lstm", d)
    full = ort_session(d / "model.onnx")
    assert main(["export", str(d), "--drop-outputs", "shift_s", "--json"]) == 0
    rec = json.loads((d / "export.json").read_text())
    assert rec["dropped_outputs"] == ["shift_s"]
    dropped = ort_session(d / "model.onnx")
    xs = np.concatenate(load_dataset(pipeline["ds"]).x)[:40].astype(np.float32)
    y_full, y_drop = OnnxStepper(full).run(xs), OnnxStepper(dropped).run(xs)
    assert np.all(y_drop[:, 3] == 0.0) and np.any(y_full[:, 3] != 0.0)
    np.testing.assert_array_equal(y_drop[:, :3], y_full[:, :3])
    for blob in ("flight.blob", "flight_float.blob"):
        net = load_network((d / blob).read_bytes())
        assert np.all(net.run(xs.astype(np.float64))[:, 3] == 0.0), blob
    assert rec["quantisation"]["max_abs_error"]["shift_s"] == 0.0
    # --requantize (how the shipped blobs are re-made) keeps the record and the zero.
    (d / "model.pt").unlink()
    assert main(["export", str(d), "--requantize", "--input-weight-bits", "16", "--json"]) == 0
    again = json.loads((d / "export.json").read_text())
    assert again["dropped_outputs"] == ["shift_s"]
    assert again["quantisation"]["input_weight_bits"] == 16
    net = load_network((d / "flight.blob").read_bytes())
    y_q = net.run(xs.astype(np.float64))
    assert np.all(y_q[:, 3] == 0.0) and np.any(y_q[:, :3] != 0.0)


def test_thin_calibration_keeps_every_nth_episode(pipeline, tmp_path):
    """tools/thin_calibration.py: calibration_all.npz keeps episodes 0, N, 2N, ... unchanged
    and renumbered, calibration.npz its first held-out episodes with their labels; the
    requantised blob then calibrates on exactly those rows (its input offsets are their
    mid-range), and bad arguments exit 2."""
    import importlib.util

    from ground.flight_blob import read_fixed_blob

    spec = importlib.util.spec_from_file_location(
        "thin_calibration", Path(__file__).parents[1] / "tools" / "thin_calibration.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    d = tmp_path / "lstm"
    shutil.copytree(pipeline["models"] / "lstm", d)
    before_all = dict(np.load(d / "calibration_all.npz"))  # read before the files change
    before_held = dict(np.load(d / "calibration.npz"))
    assert tool.main([str(d), "--every", "3", "--held", "1"]) == 0
    after_all, after_held = np.load(d / "calibration_all.npz"), np.load(d / "calibration.npz")
    assert sorted(after_all.files) == ["x0", "x1"]  # episodes 0 and 3 of 4
    np.testing.assert_array_equal(after_all["x0"], before_all["x0"])
    np.testing.assert_array_equal(after_all["x1"], before_all["x3"])
    assert sorted(after_held.files) == ["x0", "y0"]
    np.testing.assert_array_equal(after_held["y0"], before_held["y0"])
    assert main(["export", str(d), "--requantize", "--json"]) == 0
    rows = np.concatenate([before_all["x0"], before_all["x3"]])
    model = read_fixed_blob((d / "flight.blob").read_bytes())
    np.testing.assert_allclose(model.in_offset, (rows.min(0) + rows.max(0)) / 2, rtol=1e-6,
                               atol=1e-30)
    assert json.loads((d / "export.json").read_text())["quantisation"]["calibration_rows"] \
        == len(rows)
    assert tool.main([str(d), "--every", "0"]) == 2
    assert tool.main([str(tmp_path / "nothing")]) == 2


def test_export_refuses_bad_dropped_outputs(pipeline, tmp_path):
    from ground.export import export_model

    d = tmp_path / "lstm"
    shutil.copytree(pipeline["models"] / "lstm", d)
    with pytest.raises(InputError, match="dv_z is not an output"):
        export_model(d, drop_outputs=("dv_z",))
    with pytest.raises(InputError, match="at least one output must stay"):
        export_model(d, drop_outputs=("dv_r_mps", "dv_t_mps", "dv_n_mps", "shift_s"))
    assert main(["export", str(d), "--drop-outputs", "nope"]) == 2
    assert main(["export", str(d), "--requantize", "--drop-outputs", "shift_s"]) == 2
    info = json.loads((d / "export.json").read_text())  # a hand-edited record, refused by name
    (d / "export.json").write_text(json.dumps({**info, "dropped_outputs": ["timing"]}))
    with pytest.raises(InputError, match="dropped_outputs"):
        requantize_model(d)
