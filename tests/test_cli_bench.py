"""``cubecorr bench --quick --json``: every key, every figure positive and finite, and callgrind
instruction counts that repeat exactly in a second run (about 30 s of CPU in all)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil

import pytest

from ground import bench, cli
from ground.cli import bench_cmd

pytestmark = pytest.mark.skipif(shutil.which("valgrind") is None,
                                reason="valgrind missing: install the Debian package 'valgrind'")

FUNCTION_KEYS = ("median_us", "p99_us", "instructions")


@pytest.fixture(scope="module")
def quick_json() -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli.main(["bench", "--quick", "--json"])
    assert code == 0
    lines = buf.getvalue().splitlines()
    assert len(lines) == 1, lines  # one JSON object on stdout, nothing else
    return json.loads(lines[0])


def _positive_finite(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def test_every_function_has_median_p99_and_instructions(quick_json):
    fns = quick_json["functions"]
    assert sorted(fns) == sorted(bench.FUNCTIONS)
    for name in bench.FUNCTIONS:
        for key in FUNCTION_KEYS:
            assert key in fns[name], (name, key)
            assert _positive_finite(fns[name][key]), (name, key, fns[name][key])
        assert isinstance(fns[name]["instructions"], int), name
        assert fns[name]["p99_us"] >= fns[name]["median_us"], name


def test_every_peer_has_median_and_ratios(quick_json):
    peers = quick_json["peers"]
    assert sorted(peers) == sorted(bench.PEERS)
    for name, against in bench.PEERS.items():
        assert _positive_finite(peers[name]["median_us"]), name
        assert sorted(peers[name]["ratios"]) == sorted(against), name
        for fn, ratio in peers[name]["ratios"].items():
            assert _positive_finite(ratio), (name, fn)
            expected = peers[name]["median_us"] / quick_json["functions"][fn]["median_us"]
            assert ratio == pytest.approx(expected, rel=1e-12), (name, fn)


def test_no_private_keys_in_json(quick_json):
    assert not [k for k in quick_json if k.startswith("_")]


def test_callgrind_counts_repeat_exactly(quick_json):
    s = bench.BenchSettings.quick_settings()
    n = s.callgrind_iterations
    assert quick_json["callgrind_iterations"] == n
    # The same fixtures as the CLI run (every generator is seeded and prefix-stable).
    nets = bench.paper_networks()
    ekf = bench.ekf_work(n)
    stream = bench.tick_stream(s.warmup + n)
    names = ("lstm_step_fixed", "fsw_tick")
    again = bench.callgrind_instructions(nets, ekf, stream, names, n, tick_offset=s.warmup)
    for name in names:
        assert again.iterations[name] == n
        assert again.instructions[name] == quick_json["functions"][name]["instructions"], name


def test_inclusive_parser_adds_own_and_callee_costs(tmp_path):
    p = tmp_path / "cg.out.1"
    p.write_text("events: Ir\nfn=cubecorr::Ekf::predict(long)\n10 5\n11 7\n"
                 "cfn=cubecorr::ekf_process_noise(x)\ncalls=2 40\n12 100\n"
                 "fn=other()\n13 1000\nfn=cubecorr::Ekf::predict(long)\n14 3\n")
    got = bench.inclusive_instructions(p, ("cubecorr::Ekf::predict(",))
    assert got == {"cubecorr::Ekf::predict(": 115}


def test_render_names_every_function_and_peer(quick_json):
    text = bench_cmd.render(quick_json)
    for name in (*bench.FUNCTIONS, *bench.PEERS):
        assert name in text


def test_missing_valgrind_names_the_package(monkeypatch):
    monkeypatch.setattr(bench.shutil, "which", lambda _name: None)
    with pytest.raises(bench.ValgrindMissingError, match="Debian package 'valgrind'"):
        bench.callgrind_instructions(None, None, None)  # type: ignore[arg-type]
