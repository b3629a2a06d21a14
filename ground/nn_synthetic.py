"""Synthetic stand-ins for the correction network's data, for tests and benchmarks.

Closed-loop episodes (and a trained network) do not exist yet, so the inference tests use:

- :func:`feature_sequences` -- smooth sequences shaped like the DESIGN.md feature vector
  (normalised, as the dataset's statistics will make them);
- :func:`random_weights` -- a network with PyTorch's default initialisation U(-1/sqrt(H),
  1/sqrt(H)), in the internal gate order of ``ground.flight_blob.RnnWeights``.

Feature layout (:data:`FEATURES`, 23 entries), per decision epoch:

- mean-element error to the next waypoint [a, ex, ey, i, raan, u], normalised (6);
- the waypoint's mean elements, normalised (6);
- time to the next burn, normalised (1);
- EKF pointing-bias estimate (2) and its sigma (2);
- last commanded dV_rtn (3) and last achieved dV_rtn (3).

Outputs (4): dV correction in RTN for the next burn (3) and its timing shift (1).
"""

from __future__ import annotations

import numpy as np

from ground.flight_blob import GATES, RnnWeights

FEATURES: tuple[str, ...] = (
    "da", "dex", "dey", "di", "draan", "du",
    "wp_a", "wp_ex", "wp_ey", "wp_i", "wp_raan", "wp_u",
    "t_to_burn",
    "bias_1", "bias_2", "bias_sigma_1", "bias_sigma_2",
    "dv_cmd_r", "dv_cmd_t", "dv_cmd_n", "dv_ach_r", "dv_ach_t", "dv_ach_n",
)
N_FEATURES = len(FEATURES)  # 23
N_OUTPUTS = 4  # dV_rtn (3) + timing shift (1)


def feature_sequences(rng: np.random.Generator, n_seq: int, steps: int,
                      burn_period: int = 50) -> np.ndarray:
    """(n_seq, steps, 23) smooth, normalised feature sequences (one burn per burn_period).

    Every draw is bounded (uniform), as normalised features are, so calibration data from
    the same generator covers the range of evaluation data.
    """
    t = np.arange(steps, dtype=np.float64)
    out = np.zeros((n_seq, steps, N_FEATURES))
    for s in range(n_seq):
        # Element errors: decaying oscillations at the orbit-phase rate plus a slow drift.
        freq = rng.uniform(0.01, 0.05, 6)
        phase = rng.uniform(0.0, 2.0 * np.pi, 6)
        decay = np.exp(-t[:, None] / rng.uniform(500.0, 3000.0, 6))
        drift = rng.uniform(-0.3, 0.3, 6) * np.sin(2.0 * np.pi * t[:, None] / steps)
        amp = rng.uniform(0.5, 1.5, 6)
        out[s, :, 0:6] = amp * decay * np.sin(freq * t[:, None] + phase) + drift
        # Waypoint: piecewise constant, a new one every few burns.
        seg = (t // (4 * burn_period)).astype(int)
        wps = rng.uniform(-1.0, 1.0, (seg.max() + 1, 6))
        out[s, :, 6:12] = wps[seg]
        # Time to next burn: a sawtooth 1 -> 0.
        out[s, :, 12] = 1.0 - (t % burn_period) / burn_period
        # Pointing bias estimate: converging to the true bias; sigma shrinking.
        true_bias = rng.uniform(-1.0, 1.0, 2)
        tau = rng.uniform(100.0, 400.0, 2)
        conv = 1.0 - np.exp(-t[:, None] / tau)
        out[s, :, 13:15] = true_bias * conv + 0.05 * np.sin(0.02 * t[:, None])
        out[s, :, 15:17] = 2.0 * np.exp(-t[:, None] / tau) + 0.1
        # Commanded / achieved dV: held between burns, achieved = commanded with errors.
        burns = (t // burn_period).astype(int)
        cmd = rng.uniform(-1.0, 1.0, (burns.max() + 1, 3))
        gain = 1.0 + rng.uniform(-0.05, 0.05, cmd.shape)  # magnitude error
        ach = cmd * gain + rng.uniform(-0.05, 0.05, cmd.shape)
        out[s, :, 17:20] = cmd[burns]
        out[s, :, 20:23] = ach[burns]
    return out


def random_weights(rng: np.random.Generator, cell: str, input_size: int, hidden: int,
                   output: int, layers: int, *, linear_before_reset: bool = True,
                   head_relu: bool = False) -> RnnWeights:
    """Weights drawn as PyTorch initialises nn.LSTM/nn.GRU/nn.Linear: U(-1/sqrt(H), 1/sqrt(H))."""
    g = GATES[cell]
    k = 1.0 / np.sqrt(hidden)

    def u(*shape: int) -> np.ndarray:
        return rng.uniform(-k, k, shape)

    return RnnWeights(
        cell=cell,
        w=tuple(u(g * hidden, input_size if li == 0 else hidden) for li in range(layers)),
        r=tuple(u(g * hidden, hidden) for _ in range(layers)),
        b_x=tuple(u(g * hidden) for _ in range(layers)),
        b_h=tuple(u(g * hidden) for _ in range(layers)),
        head_w=u(output, hidden), head_b=u(output), head_relu=head_relu,
        linear_before_reset=linear_before_reset and cell == "gru")
