"""``lstm-float``: the exported ONNX model in ONNX Runtime behind the tick's corrector
interface (through the Python trampoline, py_corrector.hpp). Ground-side reference for the
fixed-point ``lstm`` (nn_corrector.hpp): the same features (``flight._core.nn_features``), the
same before-arc-only stepping, the same correction cap (``NnCorrectorConfig`` defaults), the
same residual form when the model is residual.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flight import _core
from ground.export import OUTPUT_SCALE, OnnxStepper, ort_session


class OnnxCorrector(_core.Corrector):
    """``feedback``: the residual form (nn_corrector.hpp): feedback's answer at every decision,
    the network's capped output added at decisions before an arc."""

    def __init__(self, onnx_path: str | Path,
                 feedback: _core.FeedbackCorrector | None = None) -> None:
        super().__init__("lstm-float")
        self._feedback = feedback
        self._net = OnnxStepper(ort_session(Path(onnx_path)))
        cfg = _core.NnCorrectorConfig()
        self.cap_fraction, self.cap_abs_mps = cfg.cap_fraction, cfg.cap_abs_mps
        self.steps = 0

    def decide(self, inp: _core.DecisionInput) -> _core.Adjustment | None:
        adj = self._feedback.decide(inp) if self._feedback is not None else _core.Adjustment()
        if not inp.before_arc or inp.trim or inp.arc_index < 0:
            return adj
        y = self._net.step(_core.nn_features(inp))
        self.steps += 1
        dv = y[:3].copy()
        arc_dv = np.asarray(inp.plan.arcs[inp.arc_index].dv_rtn_mps)
        cap = self.cap_fraction * float(np.linalg.norm(arc_dv)) + self.cap_abs_mps
        size = float(np.linalg.norm(dv))
        if size > cap:
            dv *= cap / size
        adj.dv_correction_rtn_mps = np.asarray(adj.dv_correction_rtn_mps) + dv
        adj.timing_shift_s = float(adj.timing_shift_s + y[3] / OUTPUT_SCALE[3])  # ks -> s
        return adj
