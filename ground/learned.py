"""The learned correctors by name: ``lstm`` / ``gru`` (flight blob, C++ fixed point) and
``lstm-float`` (the exported ONNX model in ONNX Runtime). docs/learning.md.

A model directory (``cubecorr train`` + ``cubecorr export``) holds ``model.onnx``,
``flight.blob`` and ``export.json``; the shipped defaults are ``ground/data/models/lstm`` and
``ground/data/models/gru``. ``model_dir`` names either one model directory of the right cell, or
a directory with ``lstm/`` and ``gru/`` below it; "" means the shipped models.
"""

from __future__ import annotations

import json
from pathlib import Path

from flight import _core
from flight.errors import InputError

SHIPPED_MODELS = Path(__file__).parent / "data" / "models"
BLOB_NAME = "flight.blob"
ONNX_NAME = "model.onnx"
EXPORT_NAME = "export.json"
#: export.json "policy": the network's output is the whole correction ("direct", also a model
#: without the key) or is added to feedback's ("residual-feedback"; nn_corrector.hpp).
POLICIES: tuple[str, ...] = ("direct", "residual-feedback")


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
    try:
        path = model_path(cell, model_dir, EXPORT_NAME)
    except InputError:
        return "direct"
    try:
        policy = json.loads(path.read_text()).get("policy", "direct")
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError) as err:
        raise InputError(f"model_dir: {str(path)!r} is not a valid export.json ({err})") from err
    if policy not in POLICIES:
        raise InputError(f"model_dir: {str(path)!r} policy must be one of {', '.join(POLICIES)} "
                         f"(got {policy!r})")
    return policy


def is_residual_model(name: str, model_dir: str | Path = "") -> bool:
    cell = "lstm" if name == "lstm-float" else name
    return model_policy(cell, model_dir) == "residual-feedback"


def make_learned_corrector(name: str, model_dir: str | Path = "",
                           feedback: _core.FeedbackConfig | None = None) -> _core.Corrector:
    """``feedback``: the settings of the feedback corrector a residual model is added to."""
    if name in ("lstm", "gru"):
        blob = model_path(name, model_dir).read_bytes()
        cfg = _core.NnCorrectorConfig()
        cfg.residual = is_residual_model(name, model_dir)
        cfg.feedback = feedback or _core.FeedbackConfig()
        corrector = _core.NnCorrector(blob, cfg)
        if corrector.name != name:
            raise InputError(f"model_dir: the {name} blob holds a {corrector.name} network")
        return corrector
    if name == "lstm-float":
        from ground.onnx_corrector import OnnxCorrector

        fb = None
        if is_residual_model(name, model_dir):
            fb = _core.FeedbackCorrector(feedback or _core.FeedbackConfig())
        return OnnxCorrector(model_path("lstm", model_dir, ONNX_NAME), feedback=fb)
    raise InputError(f"learned corrector must be lstm, gru or lstm-float (got {name!r})")
