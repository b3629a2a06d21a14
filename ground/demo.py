"""The end-to-end demo (``cubecorr demo``, ``make demo``) on the shipped default scenario.

Five steps, each a function returning a dataclass of what it measured (docs/demo.md):

1. :func:`plan_step` -- the J2-optimised sequence next to the direct baseline's dv;
2. :func:`simulate_step` -- one 30-day closed-loop mission per available controller, with the
   hourly series for the figures;
3. :func:`sweep_step` -- a small Monte Carlo sweep over alpha through the campaign engine
   (local worker processes, SQLite store);
4. :func:`ground.demo_timing.timing_step` -- the flight functions timed with ground/bench.py,
   the Cortex-M7 counts of the PIL where the toolchain is installed, against a CPU budget;
5. :mod:`ground.report` -- report.md and an HTML copy with the figures.

Every number the report shows comes from these results; nothing is typed in.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from flight import constants
from flight.errors import InputError
from ground.campaign import CampaignSpec, mission_meta, run_campaign
from ground.campaign_store import CampaignStore
from ground.planning import plan_scenario
from ground.scenario import Scenario, load_scenario
from ground.simulation import CONTROLLERS, SimulationResult, simulate

DAY_S = 86400.0
#: The demo's controllers in report order; each runs only where ground.simulation flies it.
DEMO_CONTROLLERS: tuple[str, ...] = ("open-loop", "feedback", "lstm", "gru", "oracle")
#: Learned correctors fly only with their shipped model (issue 7, ground/data/models/).
LEARNED: tuple[str, ...] = ("lstm", "gru")
#: The paper's Monte Carlo (section 4): initial altitude uniform in 700-800 km. The same
#: setting as ``cubecorr montecarlo`` (ground/cli/montecarlo_cmd.py ALT_RANGE_KM).
SWEEP_ALT_RANGE_KM = (700.0, 800.0)


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs. ``quick`` is the reduced version the test suite runs."""

    out_dir: Path = Path("out/demo")
    quick: bool = False
    alpha_deg: float = 10.0  #: pointing sigma of the single missions (step 2) [deg]
    seed: int = 1
    sweep_alphas_deg: tuple[float, ...] = (0.0, 5.0, 10.0, 15.0, 20.0)
    sweep_runs: int = 3  #: runs per (controller, alpha) point
    #: Controllers of the sweep; None: every available one except the oracle (see
    #: :func:`sweep_controllers`).
    sweep_controllers: tuple[str, ...] | None = None
    workers: int = 2

    @classmethod
    def quick_settings(cls, out_dir: Path = Path("out/demo")) -> DemoSettings:
        return cls(out_dir=out_dir, quick=True, sweep_alphas_deg=(0.0, 10.0), sweep_runs=1,
                   sweep_controllers=("open-loop", "feedback"))

    def validate(self) -> None:
        if not (math.isfinite(self.alpha_deg) and 0.0 <= self.alpha_deg <= 90.0):
            raise InputError(f"demo --alpha must be in [0, 90] deg (got {self.alpha_deg})")
        if self.seed < 0:
            raise InputError(f"demo --seed must be >= 0 (got {self.seed})")
        if not 1 <= self.workers <= 64:
            raise InputError(f"demo --workers must be in [1, 64] (got {self.workers})")
        if self.sweep_runs < 1:
            raise InputError(f"demo sweep runs must be >= 1 (got {self.sweep_runs})")
        if self.out_dir.exists() and not self.out_dir.is_dir():
            raise InputError(f"demo --out {self.out_dir}: exists and is not a directory")


def _bar(total: float, desc: str, unit: str):
    """A tqdm bar on stderr (tqdm hides itself when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False, disable=None)


# ------------------------------------------------------------------------------------------
# Controllers


def shipped_model_missing(name: str) -> str:
    """"" when the learned corrector's shipped flight blob is there, else why not (the lookup
    is ground.learned's, the Learning issue's, where this checkout has it)."""
    try:
        from ground.learned import model_path
    except ImportError:
        return "no ground.learned in this checkout"
    try:
        model_path(name)
    except InputError:
        return f"no shipped model under ground/data/models/{name}/"
    return ""


def controller_availability() -> dict[str, str]:
    """Controller -> "" when the demo can fly it, else why not (from ground.simulation's list
    and, for the learned ones, the shipped model files)."""
    out = {}
    for name in DEMO_CONTROLLERS:
        if name not in CONTROLLERS:
            out[name] = "not built in ground.simulation yet"
        elif name in LEARNED:
            out[name] = shipped_model_missing(name)
        else:
            out[name] = ""
    return out


def sweep_controllers(settings: DemoSettings, available: list[str]) -> list[str]:
    """The sweep's controllers: the settings' (those available), or every available one but
    the oracle (shooting on the truth model costs many missions per mission)."""
    wanted = settings.sweep_controllers or tuple(c for c in available if c != "oracle")
    return [c for c in wanted if c in available]


# ------------------------------------------------------------------------------------------
# Step 1: plan


def display_path(path: Path) -> str:
    """A path relative to the repository root when it lies inside it (as the README writes
    commands), else as given."""
    root = Path(__file__).resolve().parents[1]
    try:
        return path.resolve().relative_to(root).as_posix()
    except ValueError:
        return str(path)


@dataclass(frozen=True)
class PlanStep:
    scenario: str
    window_days: float
    total_dv_mps: float
    baseline_dv_mps: float | None  #: None when no direct phasing orbit exists
    transfer_altitude_km: float
    transfer_i_deg: float
    transfer_revolutions: int
    maneuvers: list[dict]  #: name, arcs, start/end [day], burn [s], dv [m/s]
    residual_raan_rad: float
    residual_u_rad: float
    wall_s: float


def plan_step(sc: Scenario) -> PlanStep:
    t0 = time.perf_counter()
    p = plan_scenario(sc)
    base = p.baseline.total_dv_mps
    return PlanStep(
        scenario=display_path(Path(sc.source)), window_days=p.window_s / DAY_S,
        total_dv_mps=p.total_dv_mps,
        baseline_dv_mps=base if math.isfinite(base) else None,
        transfer_altitude_km=(p.transfer.a_m - constants.R_EARTH) / 1e3,
        transfer_i_deg=math.degrees(p.transfer.i_rad), transfer_revolutions=p.transfer.k,
        maneuvers=[{"name": m.name, "arcs": m.n_arcs, "start_day": m.t_start_s / DAY_S,
                    "end_day": m.t_end_s / DAY_S, "burn_s": m.burn_time_s, "dv_mps": m.dv_mps}
                   for m in p.maneuvers],
        residual_raan_rad=p.residuals.raan_rad, residual_u_rad=p.residuals.u_rad,
        wall_s=time.perf_counter() - t0)


# ------------------------------------------------------------------------------------------
# Step 2: one mission per controller


@dataclass
class SimulateStep:
    alpha_deg: float
    seed: int
    results: dict[str, SimulationResult]
    skipped: dict[str, str]  #: controller -> reason
    wall_s: float


def simulate_step(sc: Scenario, settings: DemoSettings,
                  availability: dict[str, str]) -> SimulateStep:
    t0 = time.perf_counter()
    results: dict[str, SimulationResult] = {}
    for name in (c for c, why in availability.items() if not why):
        bar = _bar(1000, f"simulate {name}", "‰")
        try:
            results[name] = simulate(sc, name, seed=settings.seed,
                                     alpha_deg=settings.alpha_deg,
                                     on_progress=lambda f, b=bar: b.update(round(f * 1000) - b.n))
        finally:
            bar.close()
    skipped = {c: why for c, why in availability.items() if why}
    return SimulateStep(settings.alpha_deg, settings.seed, results, skipped,
                        time.perf_counter() - t0)


# ------------------------------------------------------------------------------------------
# Step 3: the Monte Carlo sweep


def sweep_spec(alphas: list[float], controllers: list[str], runs: int,
               base_seed: int) -> CampaignSpec:
    """The same campaign as ``cubecorr montecarlo --alpha A --runs N --controllers C --seed S``
    on the default scenario (same runs and meta, so the same campaign id)."""
    run_list = [{"scenario": {}, "controller": c, "alpha_deg": a, "seed": base_seed + k,
                 "alt_min_km": SWEEP_ALT_RANGE_KM[0], "alt_max_km": SWEEP_ALT_RANGE_KM[1]}
                for c in controllers for a in alphas for k in range(runs)]
    return CampaignSpec("mission", run_list, mission_meta(alphas, controllers, runs, base_seed))


def _grid_text(values: list[float]) -> str:
    return ",".join(f"{v:g}" for v in values)


@dataclass
class SweepStep:
    campaign_id: str
    db: Path
    alphas_deg: list[float]
    controllers: list[str]
    runs_per_point: int
    base_seed: int
    runs_completed: int
    workers: int
    points: list = field(default_factory=list)  #: ground.figures.CampaignPoint
    figures: list = field(default_factory=list)  #: ground.figures.FigureFiles
    command: str = ""  #: the montecarlo command that gives the same campaign
    wall_s: float = 0.0


def sweep_step(settings: DemoSettings, controllers: list[str], fig_dir: Path) -> SweepStep:
    """Run the sweep into a fresh store (the demo reports what it computed now) and draw its
    figures from the rows read back."""
    from ground.figures import campaign_figures, campaign_points

    t0 = time.perf_counter()
    alphas = list(settings.sweep_alphas_deg)
    spec = sweep_spec(alphas, controllers, settings.sweep_runs, settings.seed)
    db = settings.out_dir / "campaign.sqlite"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{db}{suffix}").unlink(missing_ok=True)
    bar = _bar(len(spec.runs), "monte carlo", "run")
    with CampaignStore(db) as store:
        try:
            outcome = run_campaign(spec, store, workers=settings.workers,
                                   on_progress=lambda done, _todo: bar.update(done - bar.n))
        finally:
            bar.close()
        points = campaign_points(store.runs(outcome.campaign_id))
        figs = campaign_figures(store, outcome.campaign_id, fig_dir)
    command = (f"cubecorr montecarlo --alpha {_grid_text(alphas)} --runs {settings.sweep_runs} "
               f"--controllers {','.join(controllers)} --seed {settings.seed} "
               f"--workers {settings.workers} --db {db}")
    return SweepStep(outcome.campaign_id, db, alphas, controllers, settings.sweep_runs,
                     settings.seed, outcome.runs_completed, settings.workers, points, figs, command,
                     time.perf_counter() - t0)


# ------------------------------------------------------------------------------------------
# The whole demo


@dataclass
class DemoResult:
    settings: DemoSettings
    plan: PlanStep
    simulate: SimulateStep
    sweep: SweepStep
    timing: object  #: ground.demo_timing.TimingStep
    mission_figures: list  #: ground.figures.FigureFiles
    report_md: Path | None = None
    report_html: Path | None = None
    wall_s: float = 0.0
    started_utc: str = ""
    machine: dict = field(default_factory=dict)


def machine_facts() -> dict:
    """Where the demo ran (the report states it next to every timing)."""
    import platform

    return {"cpus": os.cpu_count() or 0, "machine": platform.machine(),
            "python": platform.python_version(),
            "load_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None}


def run_demo(settings: DemoSettings, step: Callable[[str], None] | None = None) -> DemoResult:
    """Every step in order; ``step(label)`` announces each one."""
    from datetime import UTC, datetime

    from ground import figures, report
    from ground.demo_timing import timing_step

    settings.validate()
    say = step or (lambda _label: None)
    t0 = time.perf_counter()
    started = datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    machine = machine_facts()
    fig_dir = settings.out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(None)

    say("1/5 plan the J2 sequence")
    plan = plan_step(sc)
    say("2/5 simulate 30 days per controller")
    availability = controller_availability()
    if settings.quick:  # the oracle flies many missions per mission
        availability = {c: why or ("not run in --quick" if c == "oracle" else "")
                        for c, why in availability.items()}
    sims = simulate_step(sc, settings, availability)
    series = {c: r.series for c, r in sims.results.items()}
    mission_figs = [figures.distance_to_slot(series, fig_dir),
                    figures.element_histories(series, fig_dir, constants.R_EARTH)]
    say("3/5 Monte Carlo sweep over alpha")
    sweep = sweep_step(settings, sweep_controllers(settings, list(sims.results)), fig_dir)
    say("4/5 time the flight functions")
    timing = timing_step(settings.quick, fig_dir)
    result = DemoResult(settings, plan, sims, sweep, timing, mission_figs,
                        started_utc=started, machine=machine)
    say("5/5 write the report")
    result.wall_s = time.perf_counter() - t0
    result.report_md, result.report_html = report.write_report(result, settings.out_dir)
    return result
