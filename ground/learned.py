"""The learned correctors by name: ``lstm`` / ``gru`` (flight blob, C++ fixed point) and
``lstm-float`` (the exported ONNX model in ONNX Runtime). docs/learning.md.

A model directory (``cubecorr train`` + ``cubecorr export``) holds ``model.onnx``,
``flight.blob`` and ``export.json``; the shipped defaults are ``ground/data/models/lstm`` and
``ground/data/models/gru``. ``model_dir`` names either one model directory of the right cell, or
a directory with ``lstm/`` and ``gru/`` below it; "" means the shipped models.
"""

from __future__ import annotations

from pathlib import Path

from flight import _core
from flight.errors import InputError

SHIPPED_MODELS = Path(__file__).parent / "data" / "models"
BLOB_NAME = "flight.blob"
ONNX_NAME = "model.onnx"


def model_path(cell: str, model_dir: str | Path = "", name: str = BLOB_NAME) -> Path:
    """The file ``name`` of the ``cell`` model under model_dir (see the module docstring)."""
    root = Path(model_dir) if str(model_dir) else SHIPPED_MODELS
    for cand in (root / cell / name, root / name):
        if cand.is_file():
            return cand
    raise InputError(f"model_dir {str(root)!r}: no {name} for the {cell} corrector "
                     f"(looked in {root / cell} and {root}); run cubecorr train and export")


def make_learned_corrector(name: str, model_dir: str | Path = "") -> _core.Corrector:
    if name in ("lstm", "gru"):
        blob = model_path(name, model_dir).read_bytes()
        corrector = _core.NnCorrector(blob)
        if corrector.name != name:
            raise InputError(f"model_dir: the {name} blob holds a {corrector.name} network")
        return corrector
    if name == "lstm-float":
        from ground.onnx_corrector import OnnxCorrector

        return OnnxCorrector(model_path("lstm", model_dir, ONNX_NAME))
    raise InputError(f"learned corrector must be lstm, gru or lstm-float (got {name!r})")
