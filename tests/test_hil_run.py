"""HIL missions (ground/hil/runner.py, `cubecorr hil`): the flight software in its own process
over the CCSDS link ends bit-identical to the in-process `simulate` for the same scenario and
seed; every fault of issue 9 is survived without a crash or a NaN and is seen by the counter
meant to catch it; hostile telecommands over the socket are rejected and the mode stays; a flight
blob uploads in segments. The short 3-day J2-J6 mission of the CLI tests keeps each run at a few
seconds."""

from __future__ import annotations

import dataclasses
import json
import math
import zlib

import numpy as np
import pytest

import ground.cli as cli
from flight import _core
from flight.errors import InputError
from ground.flight_blob import write_float_blob
from ground.hil import packets
from ground.hil.faults import parse_faults
from ground.hil.link import Link, LinkSettings
from ground.hil.packets import Apid, Mode
from ground.hil.process import FswProcess
from ground.hil.proxy import FswRejectedError, HilFlightSoftware, config_fields, target_fields
from ground.hil.runner import HilSettings, run_hil, shutdown
from ground.learned import SHIPPED_MODELS
from ground.nn_synthetic import N_FEATURES, random_weights
from ground.scenario import load_scenario
from ground.simulation import SimulationSettings, fsw_config, make_corrector, simulate

from scenarios import SHORT_J2J6_MISSION

CONTROLLER, SEED, ALPHA = "feedback", 3, 2.0
#: A short first timeout keeps the 10 %-loss run at seconds; retransmissions answered from the
#: FSW's cache make a too-short timeout cost time only, never correctness.
FAST = HilSettings(link=LinkSettings(timeout_s=0.0005, max_timeout_s=0.1, max_retries=40))


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("hil") / "short.toml"
    path.write_text(SHORT_J2J6_MISSION)
    return load_scenario(path)


@pytest.fixture(scope="module")
def in_process(scenario):
    return simulate(scenario, CONTROLLER, seed=SEED, alpha_deg=ALPHA)


@pytest.fixture(scope="module")
def fault_free(scenario):
    return run_hil(scenario, CONTROLLER, seed=SEED, alpha_deg=ALPHA, settings=FAST)


def test_hil_equals_in_process_bit_for_bit(in_process, fault_free):
    hil = fault_free.simulation
    d = np.asarray(hil.final_r_eci_m) - np.asarray(in_process.final_r_eci_m)
    assert np.linalg.norm(d) < 1e-6  # the bound; measured: exactly 0
    assert hil.final_r_eci_m == in_process.final_r_eci_m
    assert hil.final_v_eci_mps == in_process.final_v_eci_mps
    assert hil.miss_distance_m == in_process.miss_distance_m
    assert hil.fsw_counters == in_process.fsw_counters
    assert hil.series["est_pos_err_m"] == in_process.series["est_pos_err_m"]
    assert hil.arcs_flown == in_process.arcs_flown > 0
    assert fault_free.fsw_exit_code == 0
    c = fault_free.housekeeping
    assert c["rx_crc_errors"] == c["seq_out_of_order"] == c["tc_rejected"] == 0
    assert c["thruster_reports"] == hil.arcs_flown and c["mode"] == Mode.MANEUVER


def _finite(res) -> bool:
    return all(math.isfinite(x) for x in res.final_r_eci_m + res.final_v_eci_mps) and \
        math.isfinite(res.miss_distance_m)


def test_link_faults_are_caught_and_do_not_change_the_flight(scenario, fault_free):
    """10 % loss, 1 % corruption, duplicates and reordering together. Lockstep retries deliver
    every packet once, so the flight is the fault-free one exactly."""
    spec = parse_faults("loss=0.1,corrupt=0.01,duplicate=0.01,reorder=0.01")
    res = run_hil(scenario, CONTROLLER, seed=SEED, alpha_deg=ALPHA, faults=spec, settings=FAST)
    assert _finite(res.simulation)
    assert res.simulation.final_r_eci_m == fault_free.simulation.final_r_eci_m
    hk, inj, base = res.housekeeping, res.injected, fault_free.housekeeping
    n = base["rx_accepted"]
    assert inj.lost_out > 0.07 * n and inj.lost_in > 0.05 * n  # ~10 % each way
    assert inj.corrupted > 0 and inj.duplicated > 0 and inj.reordered > 0
    # Every corrupted datagram is caught by the CRC (a CRC-16 detects every single-bit error) or
    # the header checks; a corrupted one may also have been duplicated or held back.
    caught = hk["rx_crc_errors"] + hk["rx_malformed"]
    assert hk["rx_crc_errors"] > 0
    assert inj.corrupted <= caught <= inj.corrupted + inj.duplicated + inj.reordered
    # Reordered copies arrive behind newer packets: dropped by the sequence check.
    assert hk["seq_out_of_order"] > 0
    # Retransmissions and duplicates were answered from the cache, never ticked twice: the
    # FSW accepted exactly the fault-free number of packets (+1 telemetry request each).
    assert hk["seq_duplicates"] >= inj.duplicated
    assert hk["rx_accepted"] == n
    assert res.link.retransmissions > inj.lost_out


def test_gnss_outage_is_survived(scenario, fault_free):
    spec = parse_faults("gnss-outage")
    res = run_hil(scenario, CONTROLLER, seed=SEED, alpha_deg=ALPHA, faults=spec, settings=FAST)
    assert _finite(res.simulation)
    assert res.fixes_withheld == 180  # 30 min of 10 s fixes
    fixes = res.simulation.fsw_counters["fixes_offered"]
    assert fixes == fault_free.simulation.fsw_counters["fixes_offered"] - 180
    assert res.simulation.miss_distance_m < 2.0 * fault_free.simulation.miss_distance_m


def test_thruster_failure_is_survived_and_reported(scenario, fault_free):
    spec = parse_faults("thruster-fail=0")
    res = run_hil(scenario, CONTROLLER, seed=SEED, alpha_deg=ALPHA, faults=spec, settings=FAST)
    assert _finite(res.simulation)
    assert res.thruster_failures_injected == 1
    assert res.housekeeping["thruster_failures"] == 1
    # The FSW commanded one arc more than the truth flew (the failed one).
    assert res.simulation.fsw_counters["commands"] == res.simulation.arcs_flown + 1
    assert fault_free.simulation.fsw_counters["commands"] == fault_free.simulation.arcs_flown
    assert res.simulation.miss_distance_m != fault_free.simulation.miss_distance_m


def _started_proxy(scenario, link):
    s = SimulationSettings()
    cfg = fsw_config(scenario, s, CONTROLLER)
    proxy = HilFlightSoftware(link, cfg, make_corrector(CONTROLLER, s))
    osc = _core.mean_to_osculating(scenario.initial.elements)
    c = _core.qns_to_cartesian(osc)
    x0 = np.r_[np.asarray(c.r_eci), np.asarray(c.v_eci), 0.0, 0.0, 1.0]
    p0 = np.diag([25.0] * 3 + [2.5e-3] * 3 + [3e-4] * 2 + [0.25])
    req = _core.PlanRequest(scenario.initial.elements, scenario.target.elements,
                            scenario.window_s)
    return proxy, req, x0, p0


def test_hostile_telecommands_over_the_socket(scenario):
    with FswProcess() as proc, Link(proc.address) as link:
        proxy, req, x0, p0 = _started_proxy(scenario, link)
        # Before any load: MANEUVER and STANDBY are refused, the FSW stays in SAFE.
        with pytest.raises(FswRejectedError, match="tc_mode_refused"):
            proxy.set_mode(Mode.STANDBY)
        proxy.start(req, x0, p0, 0)
        assert proxy.mode == Mode.MANEUVER
        bad = target_fields(req, x0, p0, 0)
        for label, patch in (("nan", {"tgt_a_m": math.nan}), ("window", {"window_s": -1.0})):
            with pytest.raises(FswRejectedError, match="tc_mode_refused"):
                proxy.telecommand(Apid.TC_LOAD_TARGET, {**bad, **patch}, label)
        unknown = link.exchange(0x2AB, b"\x01", Apid.HOUSEKEEPING)
        assert _core.Status(unknown["status"]) == _core.Status.pkt_unknown_apid
        short = link.exchange(Apid.TC_SET_MODE, b"", Apid.HOUSEKEEPING)
        assert _core.Status(short["status"]) == _core.Status.pkt_bad_payload_length
        with pytest.raises(FswRejectedError, match="tc_bad_value"):
            proxy.telecommand(Apid.TC_SET_MODE, {"mode": 9})
        assert proxy.mode == Mode.MANEUVER
        # In SAFE the NaN and negative-window targets reach the value checks: still refused,
        # the plan kept, so STANDBY is allowed again afterwards.
        proxy.set_mode(Mode.SAFE)
        for patch in ({"tgt_a_m": math.nan}, {"window_s": -86400.0}, {"init_i_rad": math.inf}):
            with pytest.raises(FswRejectedError, match="tc_bad_value"):
                proxy.telecommand(Apid.TC_LOAD_TARGET, {**bad, **patch})
        hk = proxy.housekeeping()
        assert hk["mode"] == Mode.SAFE and hk["plan_valid"] == 1
        assert hk["rx_unknown_apid"] == 1 and hk["rx_bad_payload"] == 1
        assert hk["tc_rejected"] == 9
        assert _core.Status(hk["last_reject_status"]) == _core.Status.tc_bad_value
        proxy.set_mode(Mode.STANDBY)
        # Raw garbage and a corrupted packet get no answer and are counted.
        link.send_raw(b"\xff" * 5)
        good = packets.encode_packet(Apid.TC_REQUEST_TELEMETRY, b"", 999)
        link.send_raw(good[:-1] + bytes([good[-1] ^ 0xFF]))
        proxy.invalidate()
        hk = proxy.housekeeping()
        assert hk["rx_malformed"] == 1 and hk["rx_crc_errors"] == 1
        assert hk["mode"] == Mode.STANDBY
        assert shutdown(proxy, proc, 5.0) == 0


def test_model_blob_uploads_in_segments(scenario):
    rng = np.random.default_rng(5)
    blob = write_float_blob(random_weights(rng, "lstm", N_FEATURES, 16, 4, 2, head_relu=True))
    assert len(blob) > 2 * packets.BLOB_SEGMENT_MAX
    with FswProcess() as proc, Link(proc.address) as link:
        proxy, *_ = _started_proxy(scenario, link)
        hk = proxy.upload_blob(blob)
        assert hk["blob_loaded"] == 1 and hk["blob_size"] == len(blob)
        assert hk["blob_crc32"] == zlib.crc32(blob)
        broken = bytearray(blob)
        broken[100] ^= 0x01
        with pytest.raises(FswRejectedError, match="nn_blob_bad_crc"):
            proxy.upload_blob(bytes(broken))
        assert proxy.housekeeping()["blob_loaded"] == 0
        assert shutdown(proxy, proc, 5.0) == 0


def _same_flight(hil, mine) -> None:
    """The HIL mission equals the in-process one bit for bit."""
    assert hil.final_r_eci_m == mine.final_r_eci_m
    assert hil.final_v_eci_mps == mine.final_v_eci_mps
    assert hil.miss_distance_m == mine.miss_distance_m
    assert hil.fsw_counters == mine.fsw_counters


def test_oblique_plans_fly_over_hil_bit_for_bit(scenario, in_process):
    """planner.arcs = "oblique" travels in the load-config packet (pl_oblique_arcs): the FSW
    process plans and re-plans the same oblique arcs as the in-process flight software."""
    obl = dataclasses.replace(scenario, arcs="oblique")
    mine = simulate(obl, CONTROLLER, seed=SEED, alpha_deg=ALPHA)
    res = run_hil(obl, CONTROLLER, seed=SEED, alpha_deg=ALPHA, settings=FAST)
    hil = res.simulation
    _same_flight(hil, mine)
    assert hil.dv_planned_mps == mine.dv_planned_mps != in_process.dv_planned_mps
    assert res.fsw_exit_code == 0


def test_bad_oblique_configurations_are_refused(scenario):
    """pl_oblique_arcs other than 0 or 1 is a bad value; oblique arcs with impulsive burns are
    a configuration the planner refuses, as is an arc half-width (pl_arc_half_angle_rad) above
    the 15 deg maximum or infinite (NaN is a bad value). Either leaves the FSW unconfigured; a
    good one loads."""
    with FswProcess() as proc, Link(proc.address) as link:
        proxy, _req, _x0, _p0 = _started_proxy(scenario, link)
        fields = config_fields(proxy.config, proxy.corrector)
        assert fields["pl_oblique_arcs"] == 0
        for patch, words in (({"pl_oblique_arcs": 2}, "tc_bad_value"),
                             ({"pl_oblique_arcs": 1, "pl_mode": 1}, "plan_bad_config"),
                             ({"pl_arc_half_angle_rad": math.nan}, "tc_bad_value"),
                             ({"pl_arc_half_angle_rad": math.inf}, "plan_bad_config"),
                             ({"pl_arc_half_angle_rad": 0.3}, "plan_bad_config")):
            with pytest.raises(FswRejectedError, match=words):
                proxy.telecommand(Apid.TC_LOAD_CONFIG, {**fields, **patch})
            assert proxy.housekeeping()["configured"] == 0
        proxy.telecommand(Apid.TC_LOAD_CONFIG, {**fields, "pl_oblique_arcs": 1})
        assert proxy.housekeeping()["configured"] == 1
        assert shutdown(proxy, proc, 5.0) == 0


def test_external_drift_flies_over_hil_bit_for_bit(scenario, in_process):
    """With the Sun, the Moon and SRP in the truth the ground's fitted rates travel in the
    load-config packet (have_external_drift, ext_*): the FSW process flies the same mission as
    the in-process flight software, and not the one without them."""
    env = dataclasses.replace(scenario.environment, third_body=True, srp=True)
    lunisolar = dataclasses.replace(scenario, environment=env)
    cfg = fsw_config(lunisolar, SimulationSettings(), CONTROLLER)
    assert cfg.have_external_drift and cfg.external_rates.i_dot_rad_s != 0.0
    mine = simulate(lunisolar, CONTROLLER, seed=SEED, alpha_deg=ALPHA)
    res = run_hil(lunisolar, CONTROLLER, seed=SEED, alpha_deg=ALPHA, settings=FAST)
    _same_flight(res.simulation, mine)
    assert res.simulation.dv_planned_mps == mine.dv_planned_mps != in_process.dv_planned_mps
    assert res.fsw_exit_code == 0


def test_bad_external_drift_fields_are_refused(scenario):
    """have_external_drift other than 0 or 1, or a rate that is not finite, is a bad value
    before anything changes; a good one loads."""
    with FswProcess() as proc, Link(proc.address) as link:
        proxy, _req, _x0, _p0 = _started_proxy(scenario, link)
        fields = config_fields(proxy.config, proxy.corrector)
        assert fields["have_external_drift"] == 1
        for patch in ({"have_external_drift": 2}, {"ext_i_dot_rad_s": math.inf},
                      {"ext_u_dot_rad_s": -math.inf}, {"ext_a_dot_mps": math.nan}):
            with pytest.raises(FswRejectedError, match="tc_bad_value"):
                proxy.telecommand(Apid.TC_LOAD_CONFIG, {**fields, **patch})
        proxy.telecommand(Apid.TC_LOAD_CONFIG, fields)
        assert proxy.housekeeping()["configured"] == 1
        assert shutdown(proxy, proc, 5.0) == 0


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_learned_corrector_flies_the_uploaded_blob_bit_for_bit(scenario, in_process, cell):
    """The shipped network in the FSW process: the ground uploads its flight blob in segments
    and selects it (load configuration, corrector 2, the residual form on feedback); the
    mission equals the in-process one bit for bit and is not feedback's (the network acts)."""
    mine = simulate(scenario, cell, seed=SEED, alpha_deg=ALPHA)
    res = run_hil(scenario, cell, seed=SEED, alpha_deg=ALPHA, settings=FAST)
    hil = res.simulation
    _same_flight(hil, mine)
    assert hil.final_r_eci_m != in_process.final_r_eci_m  # feedback's mission, same seed
    hk = res.housekeeping
    blob = (SHIPPED_MODELS / cell / "flight.blob").read_bytes()
    assert hk["blob_loaded"] == 1 and hk["blob_crc32"] == zlib.crc32(blob)
    assert res.fsw_exit_code == 0


def test_learned_corrector_refusals(scenario):
    """Corrector 2 without a validated blob, with a float blob, or with out-of-range fields:
    each refused with its status, the FSW stays in SAFE and unconfigured."""
    s = SimulationSettings()
    lstm = make_corrector("lstm", s)
    with FswProcess() as proc, Link(proc.address) as link:
        proxy, req, x0, p0 = _started_proxy(scenario, link)
        proxy.corrector = lstm
        fields = config_fields(proxy.config, lstm)
        assert fields["corrector"] == 2 and fields["nn_residual"] == 1
        with pytest.raises(FswRejectedError, match="nn_not_loaded"):
            proxy.telecommand(Apid.TC_LOAD_CONFIG, fields)
        with pytest.raises(InputError, match=r"HilFlightSoftware\.blob is empty"):
            proxy.start(req, x0, p0, 0)
        rng = np.random.default_rng(5)
        proxy.upload_blob(write_float_blob(random_weights(rng, "lstm", N_FEATURES, 8, 4, 1)))
        with pytest.raises(FswRejectedError, match="nn_blob_bad_kind"):
            proxy.telecommand(Apid.TC_LOAD_CONFIG, fields)
        proxy.upload_blob((SHIPPED_MODELS / "lstm" / "flight.blob").read_bytes())
        for patch, words in (({"corrector": 3}, "tc_bad_value"),
                             ({"nn_residual": 2}, "tc_bad_value"),
                             ({"nn_cap_fraction": math.nan}, "tc_bad_value"),
                             ({"nn_cap_abs_mps": -1.0}, "fsw_bad_config")):
            with pytest.raises(FswRejectedError, match=words):
                proxy.telecommand(Apid.TC_LOAD_CONFIG, {**fields, **patch})
        hk = proxy.housekeeping()
        assert hk["configured"] == 0 and hk["mode"] == Mode.SAFE
        proxy.telecommand(Apid.TC_LOAD_CONFIG, fields)
        assert proxy.housekeeping()["configured"] == 1
        # A configuration the corrector refuses clears the one before (whose corrector object
        # it re-initialised): not left configured with a network that no longer loads.
        with pytest.raises(FswRejectedError, match="fsw_bad_config"):
            proxy.telecommand(Apid.TC_LOAD_CONFIG, {**fields, "nn_cap_fraction": -0.5})
        assert proxy.housekeeping()["configured"] == 0
        # A value refused before anything changes keeps the configuration.
        proxy.telecommand(Apid.TC_LOAD_CONFIG, fields)
        with pytest.raises(FswRejectedError, match="tc_bad_value"):
            proxy.telecommand(Apid.TC_LOAD_CONFIG, {**fields, "nn_residual": 7})
        assert proxy.housekeeping()["configured"] == 1
        with pytest.raises(InputError, match=r"lstm-float.*do not run in the flight software"):
            config_fields(proxy.config, make_corrector("lstm-float", s))
        assert shutdown(proxy, proc, 5.0) == 0


def test_cli_hil_json_and_bad_faults(capsys, tmp_path, in_process):
    path = tmp_path / "short.toml"
    path.write_text(SHORT_J2J6_MISSION)
    code = cli.main(["hil", str(path), "--controller", CONTROLLER, "--seed", str(SEED),
                     "--alpha", str(ALPHA), "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    doc = json.loads(out.out)
    assert doc["miss_distance_m"] == in_process.miss_distance_m
    assert doc["hil"]["fsw_exit_code"] == 0 and doc["hil"]["real_time_factor"] > 1.0
    code = cli.main(["hil", str(path), "--faults", "loss=1.5"])
    err = capsys.readouterr().err
    assert code == 2 and "loss must be a probability" in err and err.count("\n") == 1
    for ctrl in ("oracle", "lstm-float", "pid"):
        code = cli.main(["hil", str(path), "--controller", ctrl])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert "--controller must be one of open-loop, feedback, lstm, gru" in err
    assert cli.main(["hil", str(path), "--controller", "oracle"]) == 2
    assert "ground-only" in capsys.readouterr().err
