"""Campaign execution: many independent runs, local worker processes or a Dask cluster.

A campaign is a run kind (a function registered in :mod:`ground.run_kinds`) and a list of run
parameter dicts. Its id is the SHA-256 of the canonical JSON of both, so the same command gives
the same id and resumes. Runs are pure functions of their parameters (every seed is in them), so
the results do not depend on the executor, the worker count or the order of completion.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

from flight.errors import InputError
from ground.campaign_store import CampaignStore
from ground.run_kinds import RUN_KINDS

#: Local worker processes allowed (a guard against typos like 100000, which would fork-bomb).
MAX_WORKERS = 256
#: The flown behaviour a campaign's results belong to, part of every campaign id. Bump it with
#: any change that alters what a run returns for the same parameters, so that a store written
#: by older code is not resumed as if it held this code's runs (it would skip them). 12: the
#: session that turned the bias compensation off and changed the EKF's thruster frame
#: (docs/closed-loop.md "Session 12"); ids before it had no such field. 13: feedback models the
#: spacecraft's external secular drift (the Sun, the Moon, SRP; docs/closed-loop.md "External
#: drift"). 14: its re-plans match the drift-removed drift a (FlightSoftware::match_drift_a;
#: the same session, last bits and millimetres). 15: the planner splits arcs to 7.5 deg
#: half-widths (PlannerConfig::arc_half_angle_rad; docs/closed-loop.md "Session 14").
FLOWN_BEHAVIOUR = 15


@dataclass(frozen=True)
class CampaignSpec:
    kind: str
    runs: list[dict]
    meta: dict = field(default_factory=dict)  #: descriptive, part of the id

    def __post_init__(self) -> None:
        if self.kind not in RUN_KINDS:
            raise InputError(f"campaign kind must be one of {', '.join(RUN_KINDS)} "
                             f"(got {self.kind!r})")

    def config(self) -> dict:
        return {"kind": self.kind, "meta": self.meta, "runs": self.runs,
                "behaviour": FLOWN_BEHAVIOUR}

    @property
    def campaign_id(self) -> str:
        blob = json.dumps(self.config(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def mission_meta(alphas: list[float], controllers: list[str], runs_per_point: int,
                 base_seed: int) -> dict:
    """The descriptive part of a ``cubecorr montecarlo`` campaign's id (``make demo``'s sweep
    is the same campaign). With a learned controller it carries the fingerprints of the models
    flown (ground/learned.py ``model_fingerprints``): a run's result depends on the model file,
    which is not among its parameters."""
    from ground.learned import model_fingerprints

    models = model_fingerprints(controllers)
    return {"command": "montecarlo", "alphas_deg": alphas, "controllers": controllers,
            "runs_per_point": runs_per_point, "base_seed": base_seed,
            **({"models": models} if models else {})}


@dataclass(frozen=True)
class CampaignOutcome:
    campaign_id: str
    runs_completed: int
    runs_skipped: int


def execute_run(kind: str, params: dict) -> tuple[dict, float]:
    """Run one campaign member; returns its result and wall time. Top level for pickling."""
    t0 = time.perf_counter()
    result = RUN_KINDS[kind](params)
    return result, time.perf_counter() - t0


def _local(spec: CampaignSpec, todo: list[int], workers: int) -> Iterator[tuple[int, dict, float]]:
    if workers == 1:
        for i in todo:
            result, wall = execute_run(spec.kind, spec.runs[i])
            yield i, result, wall
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(execute_run, spec.kind, spec.runs[i]): i for i in todo}
        for fut in as_completed(futures):
            result, wall = fut.result()
            yield futures[fut], result, wall


def _dask(spec: CampaignSpec, todo: list[int], scheduler: str) -> Iterator[tuple[int, dict, float]]:
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as err:
        raise InputError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({err})") \
            from err
    try:
        futures = {client.submit(execute_run, spec.kind, spec.runs[i], pure=False): i
                   for i in todo}
        for fut in dask_completed(list(futures)):
            result, wall = fut.result()
            yield futures[fut], result, wall
    finally:
        client.close()


def run_campaign(spec: CampaignSpec, store: CampaignStore, *, workers: int = 1,
                 scheduler: str | None = None,
                 on_progress: Callable[[int, int], None] | None = None) -> CampaignOutcome:
    """Run every unfinished member of ``spec``; each result is committed as it arrives."""
    if not 1 <= workers <= MAX_WORKERS:
        raise InputError(f"--workers must be in [1, {MAX_WORKERS}] (got {workers})")
    cid = spec.campaign_id
    store.ensure_campaign(cid, spec.config())
    done = store.finished_indices(cid)
    todo = [i for i in range(len(spec.runs)) if i not in done]
    workers = min(workers, max(len(todo), 1))  # no idle processes
    source = _dask(spec, todo, scheduler) if scheduler else _local(spec, todo, workers)
    completed = 0
    for index, result, wall in source:
        if store.record(cid, index, spec.runs[index], result, wall):
            completed += 1
        if on_progress is not None:
            on_progress(completed, len(todo))
    return CampaignOutcome(cid, completed, len(spec.runs) - len(todo))
