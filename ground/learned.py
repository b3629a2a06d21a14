"""The learned correctors by name: ``lstm`` / ``gru`` (flight blob, C++ fixed point) and
``lstm-float`` (the exported ONNX model in ONNX Runtime). docs/learning.md.

A model directory (``cubecorr train`` + ``cubecorr export``) holds ``model.onnx``,
``flight.blob`` and ``export.json``; the shipped defaults are ``ground/data/models/lstm`` and
``ground/data/models/gru``. ``model_dir`` names either one model directory of the right cell, or
a directory with ``lstm/`` and ``gru/`` below it; "" means the shipped models.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from flight import _core
from flight.errors import InputError
from flight.planner import MAX_ARC_HALF_ANGLE_DEG

SHIPPED_MODELS = Path(__file__).parent / "data" / "models"
BLOB_NAME = "flight.blob"
ONNX_NAME = "model.onnx"
EXPORT_NAME = "export.json"
#: export.json "policy": the network's output is the whole correction ("direct", also a model
#: without the key) or is added to feedback's ("residual-feedback"; nn_corrector.hpp).
POLICIES: tuple[str, ...] = ("direct", "residual-feedback")
#: export.json "feedback_base": the FeedbackConfig settings of the feedback a residual model was
#: trained on (its labels are residuals on that corrector, ground/residual_labels.py), which it
#: must fly on. Only the settings whose default has changed since residual models exist.
FEEDBACK_BASE_FIELDS: tuple[str, ...] = ("retarget_e",)
#: The base of a residual model whose export.json has no "feedback_base": every model exported
#: before session 9 was trained and calibrated on feedback without the closing manoeuvres'
#: e-vector rows. (The shipped session-4 models were labelled before feedback spread its
#: corrections, and have flown on the spreading feedback since their session-5 calibration on
#: it; spreading is not a base field: docs/learning.md, "The base a model flies on".)
LEGACY_FEEDBACK_BASE: dict[str, bool] = {"retarget_e": False}
#: export.json "arc_half_angle_deg": the planner's arc half-width (PlannerConfig.
#: arc_half_angle_rad) of the episodes a model was trained on, which it flies: the next arc's
#: planned dv is one of its features, and an arc of half the width is outside what it saw.
#: Models exported without the key were trained before session 14, on 15 deg arcs.
LEGACY_ARC_HALF_ANGLE_DEG = 15.0


def cell_of(name: str) -> str:
    """The network cell a learned controller flies (``lstm-float`` runs the LSTM's ONNX)."""
    return "lstm" if name == "lstm-float" else name


def model_path(cell: str, model_dir: str | Path = "", name: str = BLOB_NAME) -> Path:
    """The file ``name`` of the ``cell`` model under model_dir (see the module docstring)."""
    root = Path(model_dir) if str(model_dir) else SHIPPED_MODELS
    for cand in (root / cell / name, root / name):
        if cand.is_file():
            return cand
    raise InputError(f"model_dir {str(root)!r}: no {name} for the {cell} corrector "
                     f"(looked in {root / cell} and {root}); run cubecorr train and export")


def model_policy(cell: str, model_dir: str | Path = "") -> str:
    """The policy the ``cell`` model was trained for (export.json "policy"; "direct" when the
    file or the key is absent: models exported before the residual form)."""
    path, info = _export_info(cell, model_dir)
    policy = info.get("policy", "direct")
    if policy not in POLICIES:
        raise InputError(f"model_dir: {str(path)!r} policy must be one of {', '.join(POLICIES)} "
                         f"(got {policy!r})")
    return policy


def _export_info(cell: str, model_dir: str | Path) -> tuple[Path | None, dict]:
    try:
        path = model_path(cell, model_dir, EXPORT_NAME)
    except InputError:
        return None, {}
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"model_dir: {str(path)!r} is not a valid export.json ({err})") from err
    if not isinstance(info, dict):
        raise InputError(f"model_dir: {str(path)!r} is not a valid export.json (not an object)")
    return path, info


def model_feedback_base(name: str, model_dir: str | Path = "") -> dict[str, bool]:
    """The feedback settings a residual model flies on (export.json "feedback_base", or
    LEGACY_FEEDBACK_BASE when the key is absent)."""
    cell = cell_of(name)
    path, info = _export_info(cell, model_dir)
    base = info.get("feedback_base", LEGACY_FEEDBACK_BASE)
    if not (isinstance(base, dict) and set(base) <= set(FEEDBACK_BASE_FIELDS)
            and all(isinstance(v, bool) for v in base.values())):
        raise InputError(f"model_dir: {str(path)!r} feedback_base must map some of "
                         f"{', '.join(FEEDBACK_BASE_FIELDS)} to true/false (got {base!r})")
    return {**LEGACY_FEEDBACK_BASE, **base}


def checked_arc_half_angle_deg(deg: object, where: str) -> float:
    """``deg`` as an arc half-width [deg] in (0, MAX_ARC_HALF_ANGLE_DEG], or an InputError
    naming ``where``'s field."""
    if not (isinstance(deg, (int, float)) and not isinstance(deg, bool)
            and 0.0 < deg <= MAX_ARC_HALF_ANGLE_DEG):
        raise InputError(f"{where} arc_half_angle_deg must be a number in "
                         f"(0, {MAX_ARC_HALF_ANGLE_DEG:g}] (got {deg!r})")
    return float(deg)


def model_arc_half_angle_rad(name: str, model_dir: str | Path = "") -> float:
    """The arc half-width [rad] a learned model flies (export.json "arc_half_angle_deg", or
    LEGACY_ARC_HALF_ANGLE_DEG when the key or the file is absent)."""
    path, info = _export_info(cell_of(name), model_dir)
    deg = info.get("arc_half_angle_deg", LEGACY_ARC_HALF_ANGLE_DEG)
    return math.radians(checked_arc_half_angle_deg(deg, f"model_dir: {str(path)!r}"))


#: The controllers that fly a model file (their results depend on more than the run parameters).
LEARNED_CONTROLLERS: tuple[str, ...] = ("lstm", "gru", "lstm-float")


def model_fingerprints(controllers: list[str], model_dir: str | Path = "") -> dict[str, str]:
    """For each learned controller in ``controllers``: the SHA-256 (16 hex digits) of the file
    it flies (flight.blob, or model.onnx for lstm-float) followed by its export.json (policy,
    feedback base, dropped outputs). A campaign puts these in its id, so that results flown
    with one model are never resumed as, or mixed with, another's."""
    out: dict[str, str] = {}
    for name in controllers:
        if name not in LEARNED_CONTROLLERS:
            continue
        cell = cell_of(name)
        flown = model_path(cell, model_dir, ONNX_NAME if name == "lstm-float" else BLOB_NAME)
        digest = hashlib.sha256(flown.read_bytes())
        export, _ = _export_info(cell, model_dir)  # the export.json the corrector reads
        digest.update(export.read_bytes() if export else b"")
        out[name] = digest.hexdigest()[:16]
    return out


def dropped_rows(info: dict, where: str) -> tuple[int, ...]:
    """Output indices of an export.json's "dropped_outputs" (none when the key is absent);
    ``InputError`` naming ``where`` unless it is a list of label names."""
    from ground.dataset import LABELS

    dropped = info.get("dropped_outputs", [])
    if not (isinstance(dropped, list) and set(dropped) <= set(LABELS)):
        raise InputError(f"{where} dropped_outputs must be a list of {', '.join(LABELS)} "
                         f"(got {dropped!r})")
    return tuple(j for j, label in enumerate(LABELS) if label in dropped)


def model_dropped_outputs(name: str, model_dir: str | Path = "") -> tuple[int, ...]:
    """Indices of the outputs the exported network holds at exactly 0 (export.json
    "dropped_outputs", ``cubecorr export --drop-outputs``). Their range over any sequence is
    0, so fixed-vs-float figures are taken on the others."""
    path, info = _export_info(cell_of(name), model_dir)
    return dropped_rows(info, f"model_dir: {str(path)!r}")


def apply_feedback_base(cfg: _core.FeedbackConfig, base: dict[str, bool]) -> _core.FeedbackConfig:
    """A copy of cfg with the base's settings written into it (cfg itself is left as it is)."""
    out = _core.FeedbackConfig()
    cls = type(cfg)
    for name in dir(cls):  # every def_readwrite field of the binding
        if isinstance(getattr(cls, name), property):
            setattr(out, name, getattr(cfg, name))
    for key, value in base.items():
        setattr(out, key, value)
    return out


def is_residual_model(name: str, model_dir: str | Path = "") -> bool:
    cell = cell_of(name)
    return model_policy(cell, model_dir) == "residual-feedback"


def make_learned_corrector(name: str, model_dir: str | Path = "",
                           feedback: _core.FeedbackConfig | None = None) -> _core.Corrector:
    """``feedback``: the settings of the feedback corrector a residual model is added to; the
    model's own base (model_feedback_base) is written into it, so that the network flies on
    the corrector its labels were taken against."""
    residual = is_residual_model(name, model_dir)
    if residual:
        feedback = apply_feedback_base(feedback or _core.FeedbackConfig(),
                                       model_feedback_base(name, model_dir))
    if name in ("lstm", "gru"):
        blob = model_path(name, model_dir).read_bytes()
        cfg = _core.NnCorrectorConfig()
        cfg.residual = residual
        cfg.feedback = feedback or _core.FeedbackConfig()
        corrector = _core.NnCorrector(blob, cfg)
        if corrector.name != name:
            raise InputError(f"model_dir: the {name} blob holds a {corrector.name} network")
        return corrector
    if name == "lstm-float":
        from ground.onnx_corrector import OnnxCorrector

        fb = _core.FeedbackCorrector(feedback) if residual else None
        return OnnxCorrector(model_path("lstm", model_dir, ONNX_NAME), feedback=fb)
    raise InputError(f"learned corrector must be lstm, gru or lstm-float (got {name!r})")
