"""One ONNX Runtime step per call through IO binding: ORT's leanest call from Python.

``InferenceSession.run(None, feed)`` converts every NumPy input to an ``OrtValue`` and every
output back on each call. For the one-step 3 x 128 LSTM that marshalling is measurable against
the step itself (docs/inference.md, "A fair call for ONNX Runtime": ~13-17 us of a ~60-80 us
call on the Zen 3 host), and it is the binding's cost, not the engine's. Here the inputs and
outputs are bound once to ``OrtValue``\\ s that wrap NumPy buffers (CPU: no copy), and the
recurrent state is double-buffered between two bindings (step k reads side k % 2 and writes the
other), so a step is one copy of the features into the bound input and one
``run_with_iobinding``. The benchmarks time this path against the fixed-point engine's own
Python call (tools/bench_nn.py), so that each side pays one Python-to-native call.
"""

from __future__ import annotations

import numpy as np


class BoundOnnxStepper:
    """The exported one-step ONNX (inputs ``x``, ``h0``[, ``c0``]; outputs ``y``, ``h1``[,
    ``c1``]: ground/export.py) stepped through IO binding, the state kept inside.

    ``y`` is the output buffer of the last step (shape (1, 1, outputs)), overwritten by the
    next one.
    """

    def __init__(self, sess) -> None:
        import onnxruntime as ort

        ins = {i.name: tuple(int(d) for d in i.shape) for i in sess.get_inputs()}
        outs = {o.name: tuple(int(d) for d in o.shape) for o in sess.get_outputs()}
        self.lstm = "c0" in ins
        state_in = ["h0", "c0"] if self.lstm else ["h0"]
        state_out = ["h1", "c1"] if self.lstm else ["h1"]
        self.x = np.zeros(ins["x"], np.float32)
        self.y = np.zeros(outs["y"], np.float32)
        self._state = [[np.zeros(ins["h0"], np.float32) for _ in state_in] for _ in (0, 1)]
        wrap = ort.OrtValue.ortvalue_from_numpy
        # The OrtValues share the NumPy buffers; they live as long as the bindings.
        self._x_val, self._y_val = wrap(self.x), wrap(self.y)
        self._state_vals = [[wrap(b) for b in side] for side in self._state]
        self._bindings = []
        for side in (0, 1):
            b = sess.io_binding()
            b.bind_ortvalue_input("x", self._x_val)
            b.bind_ortvalue_output("y", self._y_val)
            for name, v in zip(state_in, self._state_vals[side], strict=True):
                b.bind_ortvalue_input(name, v)
            for name, v in zip(state_out, self._state_vals[1 - side], strict=True):
                b.bind_ortvalue_output(name, v)
            self._bindings.append(b)
        self.sess = sess
        self._k = 0

    def reset(self) -> None:
        """Zero state (as ``OnnxStepper.reset``)."""
        for side in self._state:
            for b in side:
                b[...] = 0.0
        self._k = 0

    def step(self, x: np.ndarray) -> None:
        """One step on features x (input_size,); the output is then in ``self.y``."""
        self.x.reshape(-1)[:] = x
        self.sess.run_with_iobinding(self._bindings[self._k & 1])
        self._k += 1

    def max_diff_from_run(self, xs: np.ndarray) -> float:
        """Max |y - y_run| over the rows of xs against ``sess.run`` with the state carried,
        both from zero state; leaves the stepper reset."""
        self.reset()
        names = ["h0", "c0"] if self.lstm else ["h0"]
        state = [np.zeros_like(b) for b in self._state[0]]
        worst = 0.0
        for row in np.asarray(xs, np.float32):
            out = self.sess.run(None, {"x": row.reshape(self.x.shape),
                                       **dict(zip(names, state, strict=True))})
            state = out[1:]
            self.step(row)
            worst = max(worst, float(np.max(np.abs(out[0] - self.y))))
        self.reset()
        return worst
