"""The --faults spec and the link fault injector (ground/hil/faults.py): presets, units, errors
that name the item, and injection rates that match the spec (seeded, so exact counts)."""

from __future__ import annotations

import pytest

from flight.errors import InputError
from ground.hil.faults import PRESETS, FaultInjector, FaultSpec, parse_faults


def test_presets_and_items():
    assert parse_faults("none") == FaultSpec() == parse_faults("")
    assert parse_faults("loss").loss == 0.1
    assert parse_faults("corrupt").corrupt == 0.01
    g = parse_faults("gnss-outage")
    assert (g.gnss_outage_s, g.gnss_outage_start_s) == (1800.0, 21600.0)
    assert g.in_outage(21600.0) and g.in_outage(23399.0) and not g.in_outage(23400.0)
    assert parse_faults("thruster-fail").thruster_fail_command == 0
    s = parse_faults("loss=0.05, reorder=0.2,gnss-outage=1.5h@2d,thruster-fail=3,seed=9")
    assert (s.loss, s.reorder, s.gnss_outage_s, s.gnss_outage_start_s) == (0.05, 0.2, 5400.0,
                                                                            172800.0)
    assert s.thruster_fail_command == 3 and s.seed == 9
    assert set(PRESETS) == {"none", "loss", "corrupt", "duplicate", "gnss-outage",
                            "thruster-fail"}


@pytest.mark.parametrize("spec, words", [
    ("loss=1.0", "loss must be a probability"),
    ("corrupt=nan", "corrupt must be a probability"),
    ("gnss-outage=30m", "DURATION@START"),
    ("gnss-outage=30@1h", "unit"),
    ("thruster-fail=-1", "integer"),
    ("jam=0.1", "unknown item 'jam'"),
    ("loss", None),
    ("banana", "key=value"),
])
def test_bad_specs_name_the_item(spec, words):
    if words is None:
        parse_faults(spec)
        return
    with pytest.raises(InputError, match=words):
        parse_faults(spec)


def test_injector_rates_and_corruption():
    inj = FaultInjector(parse_faults("loss=0.1,corrupt=0.05,duplicate=0.02,reorder=0.03"), 4)
    sent = []
    n = 20000
    data = bytes(range(40))
    for _ in range(n):
        sent.extend(inj.outgoing(data))
    st = inj.stats
    assert abs(st.lost_out / n - 0.1) < 0.01
    kept = n - st.lost_out
    assert abs(st.corrupted / kept - 0.05) < 0.01
    assert abs(st.duplicated / kept - 0.02) < 0.006
    assert abs(st.reordered / kept - 0.03) < 0.006
    assert len(sent) == kept + st.duplicated + st.reordered
    flipped = [d for d in sent if d != data]
    assert all(sum(bin(a ^ b).count("1") for a, b in zip(d, data, strict=True)) == 1
               for d in flipped)  # exactly one bit per corrupted datagram
    # Seeded: the same seed injects the same faults, another seed different ones.
    spec = parse_faults("loss=0.1,corrupt=0.05,duplicate=0.02,reorder=0.03")
    a, b, c = FaultInjector(spec, 4), FaultInjector(spec, 4), FaultInjector(spec, 5)
    seq_a = [a.outgoing(data) for _ in range(500)]
    assert seq_a == [b.outgoing(data) for _ in range(500)]
    assert seq_a != [c.outgoing(data) for _ in range(500)]
