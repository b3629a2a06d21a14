"""Processor-in-the-loop (issue 10): the fixed-point LSTM/GRU step cross-compiled for a Cortex-M7
and run on QEMU mps2-an500 gives bit-identical results to the host, with a deterministic
instruction count (ground/pil.py, docs/pil.md).

Only the small cases run here (``pil.TEST_CASES``: 2 x 32 LSTMs and GRUs in int8, int16 and
int8 with int16 input weights, fused and unfused, among them wide inputs that take the SMLAD
kernel's 64-bit epilogue and the unfused SMLALD pass; a few seconds each); ``cubecorr pil`` adds
the paper-sized 3 x 128 networks and the shipped LSTM. The Makefile's APT_PACKAGES installs the
toolchain, so CI runs these tests; elsewhere they skip with a message naming the missing Debian
package.
"""

from __future__ import annotations

import numpy as np
import pytest

from ground import cpu_profiles, pil


@pytest.fixture(scope="module")
def toolchain() -> None:
    try:
        pil.check_toolchain()
    except pil.ToolchainMissingError as e:
        pytest.skip(f"PIL toolchain missing: {e}")


@pytest.fixture(scope="module")
def two_runs(toolchain, tmp_path_factory) -> tuple[pil.PilResult, pil.PilResult]:
    # Two independent builds (golden generation, cross-compile) and runs of the small case.
    return tuple(pil.run_pil(pil.TEST_CASES, tmp_path_factory.mktemp(f"pil{k}"), timeout_s=60.0)
                 for k in range(2))


def test_target_outputs_equal_host_fixed_point(two_runs):
    r = two_runs[0]
    assert [c.name for c in r.cases] == [c.name for c in pil.TEST_CASES]
    for case, spec in zip(r.cases, pil.TEST_CASES, strict=True):
        assert case.mismatches == [], case.name
        key = pil.step_key(spec)
        print(f"\nPIL {case.name}: bit-exact, {key} "
              f"{case.functions[key].instructions:,} instructions/step")
    assert r.bit_exact


def test_wide_case_exercises_the_64_bit_epilogue():
    # The WIDE case exists for the Cortex-M kernel's slow path: a layer-0 multiplier shift
    # below the fused int32 path's bound, 23 + log2(24 padded columns) rounded up = 28
    # (lstm_fixed.cpp, fast32_). MID takes the fused path with short shifts (28..32,
    # rescale_lo32), SMALL the fused path with every shift >= 33, the shipped blob's int16
    # layer-0 W the fused SMLALD pass (its per-row bound below), and WIDE_INT16_INPUT the
    # unfused one.
    from ground.nn_synthetic import N_FEATURES, N_OUTPUTS, feature_sequences, random_weights
    from ground.quantize import quantize

    def shifts(spec: pil.PilCaseSpec) -> tuple[int, int]:
        """(min over layer 0's W, min over every other matrix: layer 0's R, the deeper layers)"""
        rng = np.random.default_rng(spec.seed)
        w = random_weights(rng, spec.cell, N_FEATURES, spec.hidden, N_OUTPUTS, spec.layers)
        m = quantize(w, feature_sequences(rng, 4, 300) * spec.input_gain)
        rest = [m.layers[0].shift_h.min()] + [min(la.shift_x.min(), la.shift_h.min())
                                              for la in m.layers[1:]]
        return int(m.layers[0].shift_x.min()), int(min(rest))

    from ground.flight_blob import read_fixed_blob

    assert shifts(pil.WIDE)[0] < 28 and min(shifts(pil.SMALL)) >= 33
    mid_w0, mid_rest = shifts(pil.MID)
    assert 28 <= mid_w0 < 33 and mid_rest >= 33  # only layer 0's W is short
    shipped = read_fixed_blob(pil.golden(pil.SHIPPED_LSTM).blob)
    assert shipped.int16_input_weights and fused_int16_w_rows(shipped).all()
    # The int16 W's unfused SMLALD pass, with shifts below 32 (rescale_wide's short branch).
    wide16 = read_fixed_blob(pil.golden(pil.WIDE_INT16_INPUT).blob)
    assert wide16.int16_input_weights and not fused_int16_w_rows(wide16).any()
    assert wide16.layers[0].shift_x.max() < 32


def fused_int16_w_rows(m) -> np.ndarray:
    """Rows of an int16 layer-0 W that meet the Cortex-M7 fused path's bound (FixedRnn::load:
    sum_c |W[r,c]| m < 2^(sh+15) and sh >= 33), computed here from the blob."""
    la = m.layers[0]
    abs_sum = np.abs(la.w.astype(np.int64)).sum(axis=1)
    sh = la.shift_x.astype(np.int64)
    bound = np.left_shift(np.int64(1), np.minimum(sh + 15, 62))
    return (sh >= 33) & ((sh + 15 >= 63) | (abs_sum * la.mult_x.astype(np.int64) < bound))


def test_instruction_counts_positive_and_identical_across_runs(two_runs):
    assert [c.functions for c in two_runs[0].cases] == [c.functions for c in two_runs[1].cases]
    a, b = (r.cases[0].functions for r in two_runs)
    for name in ("load", "lstm_step_fixed", "lstm_step_q", "quantize"):
        assert a[name].instructions > 0, name
    assert a["lstm_step_fixed"].reps == pil.SMALL.steps
    # One step's count is stable to the SysTick granularity (40 instructions) across steps...
    f = a["lstm_step_fixed"]
    assert f.ticks_max - f.ticks_min <= 1
    # ...and the whole run repeats exactly (QEMU -icount is deterministic).
    assert a == b
    assert two_runs[0].global_functions == two_runs[1].global_functions


def test_footprint_fits_the_stm32f7_profile(two_runs):
    r = two_runs[0]
    p = cpu_profiles.load("stm32f7")
    assert 0 < r.flash_bytes <= p.flash_bytes
    # The FixedRnn object (static capacity for 3 x 128) sits in .bss, not in a flash image.
    assert r.sections[".bss"] >= r.sizeof_fixed_rnn > 0
    assert r.sections[".data"] < 4096
    assert r.sizeof_fixed_rnn < r.ram_bytes <= p.sram_bytes
    assert 0 < r.stack_bytes < r.sections[".stack"]


def test_json_has_the_issue_keys(two_runs):
    d = pil.to_json(two_runs[0])
    for key in ("functions", "bit_exact", "flash_bytes", "ram_bytes", "stack_bytes", "profile"):
        assert key in d, key
    assert d["bit_exact"] is True
    assert d["functions"]["lstm_step_fixed"]["instructions"] > 0
    assert d["profile"]["name"] == "stm32f7" and d["profile"]["cpi"] == 1.0
    assert d["functions"]["gru_step_fixed"]["instructions"] > 0
    # Small cases only: the budgets are judged on what ran, and the rest is listed as such.
    assert d["verdicts"]["lstm_step_fixed"] == "pass"
    assert d["verdicts"]["memory"] == "pass"
    assert "fsw_tick" in d["not_measured"] and "fsw_tick" not in d["verdicts"]


def test_comparison_detects_a_changed_output(two_runs):
    # The check itself can fail: flip one output bit and one accumulator in the target's text.
    g = pil.golden(pil.SMALL)
    out = two_runs[0].raw_output  # holds every test case; compare() picks SMALL's lines
    assert pil.compare([g], out)[0].bit_exact
    lines = out.splitlines()
    iy = next(i for i, ln in enumerate(lines) if ln.startswith("PIL y "))
    head, bits = lines[iy].rsplit(" ", 1)
    lines_y = [*lines[:iy], f"{head} {int(bits, 16) ^ 1:016x}", *lines[iy + 1:]]
    bad_y = pil.compare([g], "\n".join(lines_y))[0]
    assert not bad_y.bit_exact and "step() outputs differ" in bad_y.mismatches[0]
    ia = next(i for i, ln in enumerate(lines) if ln.startswith("PIL acc "))
    head, v = lines[ia].rsplit(" ", 1)
    lines_a = [*lines[:ia], f"{head} {int(v) + 1}", *lines[ia + 1:]]
    bad_a = pil.compare([g], "\n".join(lines_a))[0]
    assert not bad_a.bit_exact and "accumulators differ" in bad_a.mismatches[0]


def test_missing_toolchain_names_the_debian_package(monkeypatch):
    monkeypatch.setattr(pil.shutil, "which", lambda _tool: None)
    with pytest.raises(pil.ToolchainMissingError, match="gcc-arm-none-eabi"):
        pil.check_toolchain()


def test_cli_pil_json_has_the_issue_keys(toolchain, tmp_path, capsys):
    from ground.cli import main

    code = main(["pil", "--small-only", "--build-dir", str(tmp_path), "--json"])
    out = capsys.readouterr().out
    assert code == 0
    import json

    doc = json.loads(out)
    for key in ("functions", "bit_exact", "flash_bytes", "ram_bytes", "stack_bytes", "profile",
                "verdicts"):
        assert key in doc
    assert doc["bit_exact"] is True
    assert doc["functions"]["lstm_step_fixed"]["instructions"] > 0
    assert not any(k.startswith("_") for k in doc)


@pytest.fixture(scope="module")
def all_cases(toolchain, tmp_path_factory) -> pil.PilResult:
    # The paper-sized networks too (about 3 s more): the budgets and the fixture are about them.
    return pil.run_pil(pil.ALL_CASES, tmp_path_factory.mktemp("pil_all"), timeout_s=120.0)


def test_instruction_counts_within_10_percent_of_the_fixture(all_cases):
    import json

    recorded = json.loads(pil.COUNTS_FIXTURE.read_text())["pil"]
    names = {c.name for c in pil.ALL_CASES}
    assert names <= set(recorded)
    assert all_cases.bit_exact
    nn = {k: v for k, v in recorded.items() if k in names}  # the EKF's: test_float_core_...
    assert pil.regressions(pil.counts(all_cases), nn) == []


def test_regression_check_fails_on_a_rise_over_10_percent():
    rec = {"c": {"lstm_step_fixed": 100_000}}
    assert pil.regressions({"c": {"lstm_step_fixed": 110_000}}, rec) == []
    assert len(pil.regressions({"c": {"lstm_step_fixed": 110_001}}, rec)) == 1
    assert "not measured" in pil.regressions({"c": {}}, rec)[0]


def test_paper_lstm_step_meets_the_stm32f7_budget(all_cases):
    # Issue 10: the 3 x 128 LSTM step <= 540,000 instructions (2.5 ms at 216 MHz, CPI 1).
    d = pil.to_json(all_cases)
    assert d["functions"]["lstm_step_fixed"]["case"] == pil.PAPER.name
    assert d["functions"]["lstm_step_fixed"]["instructions"] <= 540_000
    assert d["verdicts"]["lstm_step_fixed"] == "pass"
    assert d["functions"]["gru_step_fixed"]["case"] == pil.PAPER_GRU.name


@pytest.fixture(scope="module")
def core_dir(toolchain, tmp_path_factory):
    # One build directory for the EKF image and the planner + tick image: they share the
    # objects of the EKF's sources, so the second build compiles only the rest.
    return tmp_path_factory.mktemp("pil_core")


@pytest.fixture(scope="module")
def core(core_dir):
    from ground import pil_core

    return pil_core.run_core_pil(core_dir, timeout_s=120.0)


@pytest.fixture(scope="module")
def fsw(core_dir, core):
    from ground import pil_fsw

    return pil_fsw.run_fsw_pil(core_dir, timeout_s=120.0)


@pytest.mark.slow  # two Eigen-heavy builds of the EKF (target and host), ~45 s of CPU
def test_float_core_ekf_on_the_target(core):
    from ground import pil_core

    # Bit for bit against the shipped host module: both builds have Eigen's SIMD off
    # (EIGEN_DONT_VECTORIZE) and FP contraction off, so the same IEEE operations run in the
    # same order on both machines (docs/pil.md "Bit-exactness across builds").
    assert not core.mismatches
    assert core.bit_exact and core.identical_fraction == 1.0 and core.max_rel_diff == 0.0
    assert core.within_tolerance and pil_core.EKF_REL_TOLERANCE > 0.0
    f = core.functions["ekf_cycle"]
    assert f.reps == pil_core.EKF_CYCLES and f.instructions > 0
    assert f.instructions == pytest.approx(core.functions["ekf_predict"].instructions
                                           + core.functions["ekf_update"].instructions, abs=80)
    import json

    recorded = json.loads(pil.COUNTS_FIXTURE.read_text())["pil"]["ekf_scenario"]
    measured = {k: v.instructions for k, v in core.functions.items()}
    assert pil.regressions({"ekf_scenario": measured}, {"ekf_scenario": recorded}) == []
    assert 0 < core.stack_bytes < 32768 and core.ram_bytes < 512 * 1024


def _recorded(case: str) -> dict[str, int]:
    import json

    return json.loads(pil.COUNTS_FIXTURE.read_text())["pil"][case]


@pytest.mark.slow  # the planner and tick sources for the target (~1 min of CPU) + 1,500 ticks
def test_planner_and_tick_on_the_target(fsw):
    from ground import pil_fsw

    # The target flew the host's schedule: the same plan integers, the same commands at the
    # same nanoseconds, the same counters (8 commands, 5 LSTM-decision ticks, 2 refused gaps
    # with session 15's network, which flies 7.5 deg arcs; 9 commands with 15 deg ones)...
    assert fsw.same_decisions
    assert fsw.sizes["flight_software"] > 0 and fsw.functions["plan_solve"].reps == 2
    # ...with every tick's EKF state, the final covariance and every command (the LSTM's
    # corrections included) equal to the host module's, bit for bit...
    assert fsw.ticks_state.bit_exact and fsw.covariance.bit_exact and fsw.commands.bit_exact
    assert fsw.commands.n == 8 * len(pil_fsw.CMD_FIELDS)
    # ...while the plan parts in the last bits where newlib's sin, cos, atan2, hypot ... differ
    # from glibc's: the trace finds such calls, and the plan stays within the tolerance.
    assert fsw.plan.max_rel <= pil_fsw.FSW_REL_TOLERANCE and fsw.within_tolerance
    plan_libm_differ = sum(v["differ"] for v in fsw.libm["plan"].values())
    assert fsw.plan.bit_exact or plan_libm_differ > 0
    print(f"\nPIL fsw: {fsw.float_bit_exact()}")
    counts = {k: v.instructions for k, v in fsw.function_counts().items()}
    recorded = _recorded(pil.FSW_CASE)
    assert pil.regressions({pil.FSW_CASE: counts}, {pil.FSW_CASE: recorded}) == []
    summary = fsw.tick_summary()
    # Per-tick counts are each one SysTick reading: the classes are what the issue asks for.
    assert summary["lstm_decision"]["ticks"] >= 5 and summary["fix"]["ticks"] > 1000
    assert summary["lstm_decision"]["instructions"] > summary["fix"]["instructions"]
    # The maximal gap: 63 chunks of 256 RK4 steps, far over any budget as one call, served in
    # bounded catch-up slices (fsw_tick.hpp): hundreds of calls, the target took the host's.
    mg = summary["max_gap"]
    assert mg["gap_s_max"] >= (pil_fsw.MAX_PREDICT_CHUNKS - 1) * fsw.chunk_s
    assert mg["tick_total_max"] > 100 * summary["fix"]["instructions"]
    assert mg["slices"] >= (pil_fsw.MAX_PREDICT_CHUNKS - 1) * pil_fsw.EKF_MAX_SUBSTEPS // 32
    assert fsw.slices_equal and summary["after_arc"]["slices_max"] > 1
    assert summary["refused_gap"]["ticks"] >= 1
    # Every call of every tick class inside the stm32f7 tick budget (5 ms = 1,080,000).
    budget = cpu_profiles.load("stm32f7").budget_instructions("fsw_tick")
    for name, v in summary.items():
        if name not in ("worst_in_stream", "refused_gap"):
            assert v["instructions_max"] <= budget, (name, v)
    # The flight configuration's image fits the stm32f7's SRAM with its stack region, and the
    # stack high-water mark stays inside the region (16 KiB).
    assert fsw.ram_bytes <= cpu_profiles.load("stm32f7").sram_bytes
    assert 0 < fsw.stack_bytes < 14 * 1024


def test_fsw_comparison_detects_a_changed_state_bit(fsw):
    # The check itself can fail: flip the last bit of one state value the target and the host
    # agree on, and exactly that value is counted as different.
    from ground import pil_fsw

    g = pil_fsw.golden_fsw()
    out = fsw.raw_output
    base = pil_fsw.compare(g, out)["ticks_state"]
    assert base.identical == fsw.ticks_state.identical > 0
    lines = out.splitlines()
    for i, ln in enumerate(lines):
        if ln.startswith("PIL x "):
            words = ln.split()
            k = int(words[2])
            j = next((j for j in range(9) if int(words[3 + j], 16)
                      == int(np.float64(g.x[k, j]).view(np.uint64))), None)
            if j is not None:
                at = i
                break
    words[3 + j] = f"{int(words[3 + j], 16) ^ 1:016x}"
    bad = pil_fsw.compare(g, "\n".join([*lines[:at], " ".join(words), *lines[at + 1:]]))
    assert bad["ticks_state"].identical == base.identical - 1
    assert not bad["ticks_state"].bit_exact
