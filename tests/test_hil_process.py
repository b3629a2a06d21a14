"""The cubecorr-fsw process (ground/hil/process.py, core_cpp/apps/cubecorr_fsw.cpp): --help,
loopback-only binding, clean exit on the shutdown telecommand and on SIGTERM, no orphan when
the Python side fails, and a bounded LinkError (no hang) when the FSW dies mid-exchange."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from flight.errors import InputError
from ground.hil import packets
from ground.hil.link import Link, LinkError, LinkSettings
from ground.hil.packets import Apid, Mode
from ground.hil.process import FswProcess, find_fsw_binary


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_help_documents_the_options():
    out = subprocess.run([str(find_fsw_binary()), "--help"], capture_output=True, text=True,
                         check=True).stdout
    for word in ("--bind", "--allow-non-loopback", "--idle-timeout", "--die-with-parent",
                 "SAFE", "MANEUVER", "SIGTERM", "0x305"):
        assert word in out, word


def test_non_loopback_needs_the_flag_and_warns():
    exe = str(find_fsw_binary())
    r = subprocess.run([exe, "--bind", "0.0.0.0:0"], capture_output=True, text=True,
                       timeout=10)
    assert r.returncode == 2 and "--allow-non-loopback" in r.stderr
    p = subprocess.Popen([exe, "--bind", "0.0.0.0:0", "--allow-non-loopback", "--quiet"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().startswith("cubecorr-fsw listening on 0.0.0.0:")
    finally:
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=10)
    assert "WARNING" in err and p.returncode == 0
    bad = subprocess.run([exe, "--bind", "localhost"], capture_output=True, text=True,
                         timeout=10)
    assert bad.returncode == 2 and "IPV4:PORT" in bad.stderr


def test_shutdown_telecommand_exits_cleanly():
    with FswProcess() as proc, Link(proc.address) as link:
        hk = link.exchange(Apid.TC_REQUEST_TELEMETRY, b"", Apid.HOUSEKEEPING, timeout_s=1.0)
        assert hk["mode"] == Mode.SAFE and hk["plan_valid"] == 0
        wrong = packets.encode_payload(Apid.TC_SHUTDOWN, {"key": 1})
        assert link.exchange(Apid.TC_SHUTDOWN, wrong, Apid.HOUSEKEEPING)["status"] != 0
        assert proc.running()
        key = packets.encode_payload(Apid.TC_SHUTDOWN, {"key": packets.SHUTDOWN_KEY})
        assert link.exchange(Apid.TC_SHUTDOWN, key, Apid.HOUSEKEEPING)["status"] == 0
        assert proc.wait(5.0) == 0
    assert "shutdown telecommand" in proc.stderr_text
    assert gone(proc.pid)


def test_sigterm_exits_cleanly():
    with FswProcess() as proc:
        pid = proc.pid
        os.kill(pid, signal.SIGTERM)
        assert proc.wait(5.0) == 0
    assert "signal" in proc.stderr_text
    assert gone(pid)


def test_no_orphan_when_the_python_side_fails():
    pid = None
    with pytest.raises(ZeroDivisionError), FswProcess() as proc:
        pid = proc.pid
        assert proc.running()
        _ = 1 / 0
    assert pid is not None and gone(pid)


def test_dead_fsw_gives_a_bounded_link_error_not_a_hang():
    settings = LinkSettings(timeout_s=0.002, max_timeout_s=0.02, max_retries=5)
    with FswProcess() as proc, Link(proc.address, settings) as link:
        proc.stop()
        t0 = time.monotonic()
        with pytest.raises(LinkError, match="after 5 retries"):
            link.exchange(Apid.TC_REQUEST_TELEMETRY, b"", Apid.HOUSEKEEPING)
        assert time.monotonic() - t0 < 2.0


def test_missing_binary_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("CUBECORR_FSW", str(tmp_path / "nope"))
    assert find_fsw_binary().name == "cubecorr-fsw"  # falls through to the built one
    with pytest.raises(InputError, match="cubecorr-fsw"):
        FswProcess(binary=tmp_path / "nope").start()
