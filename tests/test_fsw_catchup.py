"""Bounded work per tick (fsw_tick.hpp "Catch-up", docs/closed-loop.md): the binding's
``tick_slice`` is one bounded C++ call, ``tick`` serves all slices of a tick back to back."""

from __future__ import annotations

import numpy as np
import pytest

from flight.errors import InputError
from ground import bench


@pytest.fixture(scope="module")
def stream():
    # 640 ticks of the default scenario: fixes every 10 s, three arcs; the third burns 455 s
    # without fixes (tick 621 closes it).
    return bench.tick_stream(640, controller="feedback")


def _replay_slices(stream):
    fsw = bench.make_flight_software(stream.x0, stream.p0, "feedback")
    slices, states = [], []
    for t, z in zip(stream.t_ns, stream.fixes, strict=True):
        t = int(t)
        n = 0
        while True:
            cmd = fsw.tick_slice(t) if (n or np.isnan(z[0])) else fsw.tick_slice(t, z[:3], z[3:])
            n += 1
            if not fsw.catching_up:
                break
            # A catch-up slice fires nothing and asks for the same tick again.
            assert not cmd.fire and fsw.next_event_ns() == t and fsw.ekf.time_ns <= t
            assert n < 600
        slices.append(n)
        states.append(np.array(fsw.ekf.state, dtype=np.float64))
    return fsw, slices, states


def test_slices_served_one_by_one_equal_the_complete_tick(stream):
    ref = bench.make_flight_software(stream.x0, stream.p0, "feedback")
    ref_states = []
    for t, z in zip(stream.t_ns, stream.fixes, strict=True):
        ref.tick(int(t)) if np.isnan(z[0]) else ref.tick(int(t), z[:3], z[3:])
        ref_states.append(np.array(ref.ekf.state, dtype=np.float64))
    fsw, slices, states = _replay_slices(stream)
    # The first fix after the burn closes ~45 substeps: more than one 32-substep call.
    assert max(slices) >= 2
    assert fsw.counters.catchup_slices == sum(slices) - len(slices) > 0
    assert fsw.counters.fixes_dropped == 0
    assert all(a.tobytes() == b.tobytes() for a, b in zip(states, ref_states, strict=True))
    assert fsw.counters.as_dict() == ref.counters.as_dict()


def test_a_later_tick_replaces_one_catching_up_and_drops_its_fix(stream):
    fsw = bench.make_flight_software(stream.x0, stream.p0, "feedback")
    t0 = int(stream.t_ns[0])
    z = stream.fixes[0]
    fsw.tick(t0, z[:3], z[3:])
    t1 = t0 + 1200 * 10**9  # 120 substeps: 4 slices
    fsw.tick_slice(t1, z[:3], z[3:])
    assert fsw.catching_up and fsw.counters.fixes_offered == 1
    with pytest.raises(InputError, match=r"FlightSoftware\.tick_slice"):
        fsw.tick_slice(t1 - 1)  # before the tick in progress: kFswBadTime
    fsw.tick(t1 + 10**10)
    c = fsw.counters
    assert not fsw.catching_up and fsw.ekf.time_ns == t1 + 10**10
    assert (c.fixes_dropped, c.fixes_offered, c.ticks_rejected) == (1, 2, 1)
    with pytest.raises(InputError, match="both r_eci and v_eci"):
        fsw.tick_slice(t1 + 2 * 10**10, z[:3])
