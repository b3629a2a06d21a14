"""One HIL mission: ``cubecorr-fsw`` as its own process, the truth simulation here, the packet
link in between (docs/hil.md). The loop is ``ground.simulation.simulate`` itself, driving a
:class:`~ground.hil.proxy.HilFlightSoftware` instead of the in-process tick, so the figures are
the same figures as ``cubecorr simulate`` and, without faults, the same numbers.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from flight import _core
from ground.hil.faults import FaultInjector, FaultSpec, InjectorStats
from ground.hil.link import Link, LinkError, LinkSettings, LinkStats
from ground.hil.process import FswProcess
from ground.hil.proxy import HilFlightSoftware
from ground.scenario import Scenario
from ground.simulation import SimulationResult, SimulationSettings, simulate


@dataclass(frozen=True)
class HilSettings:
    binary: Path | None = None  #: cubecorr-fsw (default: ground.hil.process.find_fsw_binary)
    bind: str = "127.0.0.1:0"
    allow_non_loopback: bool = False
    link: LinkSettings = field(default_factory=LinkSettings)
    shutdown_timeout_s: float = 5.0


@dataclass
class HilResult:
    simulation: SimulationResult
    faults: FaultSpec
    link: LinkStats
    injected: InjectorStats
    fixes_withheld: int
    thruster_failures_injected: int
    housekeeping: dict  #: the FSW's last housekeeping (link and telecommand counters)
    fsw_exit_code: int | None
    wall_s: float
    sim_s: float

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_s / self.wall_s if self.wall_s > 0.0 else float("inf")

    def as_dict(self) -> dict:
        out = self.simulation.as_dict()
        out["hil"] = {
            "faults": self.faults.describe(),
            "link": vars(self.link).copy(),
            "injected": vars(self.injected).copy(),
            "fixes_withheld": self.fixes_withheld,
            "thruster_failures_injected": self.thruster_failures_injected,
            "fsw_link_counters": {k: self.housekeeping[k] for k in LINK_COUNTERS},
            "fsw_mode": int(self.housekeeping["mode"]),
            "fsw_exit_code": self.fsw_exit_code,
            "wall_s": self.wall_s,
            "real_time_factor": self.real_time_factor,
        }
        return out


#: Housekeeping counters of the link and the telecommands (hil_packets.hpp).
LINK_COUNTERS = ("rx_datagrams", "rx_accepted", "rx_malformed", "rx_crc_errors",
                 "rx_unknown_apid", "rx_bad_payload", "seq_duplicates", "seq_out_of_order",
                 "seq_gaps", "retransmits_answered", "tc_accepted", "tc_rejected",
                 "ticks_refused_mode", "commands_inhibited", "thruster_reports",
                 "thruster_failures", "mode_transitions", "mode_refusals")


def shutdown(proxy: HilFlightSoftware, proc: FswProcess, timeout_s: float) -> int:
    """Shutdown telecommand, then wait for the exit. The FSW exits right after its reply, so a
    lost reply cannot be retried: the process exit is the acknowledgement then."""
    try:
        proxy.shutdown()
    except LinkError:
        if proc.running():
            raise
    return proc.wait(timeout_s)


def learned_blob(controller: str, sim_settings: SimulationSettings | None) -> bytes | None:
    """The flight blob the FSW must fly for a learned corrector (the file simulate's own
    ``lstm`` / ``gru`` corrector loads), None for the others."""
    if controller not in ("lstm", "gru"):
        return None
    from ground.learned import model_path

    return model_path(controller, (sim_settings or SimulationSettings()).model_dir).read_bytes()


def run_hil(scenario: Scenario, controller: str, seed: int | None = None,
            alpha_deg: float | None = None, faults: FaultSpec | None = None,
            settings: HilSettings | None = None,
            sim_settings: SimulationSettings | None = None,
            on_progress: Callable[[float], None] | None = None) -> HilResult:
    """Fly one mission with the flight software in its own process."""
    faults = faults or FaultSpec()
    settings = settings or HilSettings()
    run_seed = scenario.seed if seed is None else int(seed)
    injector = FaultInjector(faults, seed=run_seed) if faults.any_link_fault else None
    blob = learned_blob(controller, sim_settings)
    wall0 = time.perf_counter()
    proxies: list[HilFlightSoftware] = []
    with FswProcess(binary=settings.binary, bind=settings.bind,
                    allow_non_loopback=settings.allow_non_loopback) as proc, \
            Link(proc.address, settings.link, injector) as link:

        def factory(cfg: _core.FswConfig, corrector: _core.Corrector) -> HilFlightSoftware:
            proxies.append(HilFlightSoftware(link, cfg, corrector, faults, blob=blob))
            return proxies[-1]

        sim = simulate(scenario, controller, seed=seed, alpha_deg=alpha_deg,
                       settings=sim_settings, on_progress=on_progress, fsw_factory=factory)
        proxy = proxies[0]
        proxy.invalidate()
        hk = proxy.housekeeping()
        exit_code = shutdown(proxy, proc, settings.shutdown_timeout_s)
    wall = time.perf_counter() - wall0
    return HilResult(simulation=sim, faults=faults, link=link.stats,
                     injected=injector.stats if injector else InjectorStats(),
                     fixes_withheld=proxy.fixes_withheld,
                     thruster_failures_injected=proxy.thruster_failures_injected,
                     housekeeping=hk, fsw_exit_code=exit_code, wall_s=wall,
                     sim_s=scenario.window_s)
