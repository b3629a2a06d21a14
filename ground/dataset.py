"""The oracle-labelled learning dataset (``cubecorr dataset``; format in docs/learning.md).

Each episode is one closed-loop mission flown by the ``oracle`` corrector (ground/oracle.py)
with its conditions drawn from the episode's seed; every decision before an arc gives one row:
the feature vector the tick offered (nn_features.hpp, what the onboard network will see) and
the oracle's correction as the label. Episodes run as ``oracle_episode`` members of a campaign
(ground/campaign.py: parallel, resumable, Dask-capable) and are then written to one Parquet
file, sequences kept per episode (``episode``, ``step`` columns), with the normalisation
statistics and a manifest beside it.

Sampling per episode (generator seeded by ``(seed, k)``): initial mean altitude U(700, 800) km
(the target keeps its offsets); pointing sigma alpha U(0, 20) deg; the drag coefficient and the
SRP coefficient scaled by U(0.7, 1.3) (truth and the EKF's ballistic coefficient alike: the
planner ignores both, the EKF estimates a drag scale); a fixed thruster misalignment U(0, 0.5)
deg and a magnitude sigma U(0, 2) %; GNSS noise sigma U(2, 10) m and U(0.02, 0.1) m/s.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from flight import _core
from flight.errors import InputError

FORMAT_VERSION = 1
DATA_FILE = "dataset.parquet"
NORM_FILE = "normalization.json"
MANIFEST_FILE = "dataset.json"
LABELS: tuple[str, ...] = ("dv_r_mps", "dv_t_mps", "dv_n_mps", "shift_s")
LABEL_KINDS: tuple[str, ...] = ("residual", "oracle")
FEATURES: tuple[str, ...] = tuple(_core.NN_FEATURE_NAMES)
EPISODE_COLUMNS: tuple[str, ...] = ("alpha_deg", "alt_km", "cd", "cr", "misalignment_deg",
                                    "magnitude_sigma", "gnss_pos_sigma_m", "gnss_vel_sigma_mps",
                                    "miss_m", "dv_used_mps")


@dataclass(frozen=True)
class DatasetConfig:
    """What ``cubecorr dataset`` samples (defaults: the issue's ranges; SI unless named)."""

    episodes: int = 24
    seed: int = 0
    alpha_deg: tuple[float, float] = (0.0, 20.0)
    alt_km: tuple[float, float] = (700.0, 800.0)
    coeff_scale: tuple[float, float] = (0.7, 1.3)  #: cd and cr multipliers
    misalignment_deg: tuple[float, float] = (0.0, 0.5)
    magnitude_sigma: tuple[float, float] = (0.0, 0.02)
    gnss_pos_sigma_m: tuple[float, float] = (2.0, 10.0)
    gnss_vel_sigma_mps: tuple[float, float] = (0.02, 0.1)
    #: "residual": feedback-flown episodes (or a residual model's: policy_model_dir) labelled
    #: with the expected residual on feedback (ground/residual_labels.py), for the residual
    #: lstm / gru; "oracle": oracle-flown episodes with the clairvoyant oracle's corrections
    #: (the direct form, format of the first shipped models).
    labels: str = "residual"
    draws: int = 4  #: residual: fresh execution-error draws per label (K)
    policy_model_dir: str = ""  #: residual: fly this residual model instead of feedback
    #: residual: what each arc's label aims at (ground/residual_labels.py LabelConfig.target):
    #: "waypoint" (the session-4 models' labels) or "nominal" (feedback's error-free outcome; the
    #: shipped models' since session 11).
    label_target: str = "waypoint"
    #: residual: the base feedback's FeedbackConfig::retarget_e (the closing manoeuvres'
    #: e-vector rows, on by default since session 9). The campaigns made before the setting
    #: existed have no key in their members and flew without the rows (episode_run).
    feedback_retarget_e: bool = True

    def validate(self) -> None:
        if not (isinstance(self.episodes, int) and 1 <= self.episodes <= 100_000):
            raise InputError(f"--episodes must be an integer in [1, 100000] "
                             f"(got {self.episodes!r})")
        if self.seed < 0:
            raise InputError(f"--seed must be >= 0 (got {self.seed})")
        for name in ("alpha_deg", "alt_km", "coeff_scale", "misalignment_deg",
                     "magnitude_sigma", "gnss_pos_sigma_m", "gnss_vel_sigma_mps"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise InputError(f"dataset.{name} must be a finite range 0 <= lo <= hi "
                                 f"(got {lo!r}, {hi!r})")
        if self.labels not in LABEL_KINDS:
            raise InputError(f"--labels must be one of {', '.join(LABEL_KINDS)} "
                             f"(got {self.labels!r})")
        if not (isinstance(self.draws, int) and 1 <= self.draws <= 64):
            raise InputError(f"--draws must be an integer in [1, 64] (got {self.draws!r})")
        if self.policy_model_dir and self.labels != "residual":
            raise InputError("--policy-model-dir needs --labels residual")
        from ground.residual_labels import LABEL_TARGETS

        if self.label_target not in LABEL_TARGETS:
            raise InputError(f"--label-target must be one of {', '.join(LABEL_TARGETS)} "
                             f"(got {self.label_target!r})")
        if self.label_target != "waypoint" and self.labels != "residual":
            raise InputError("--label-target needs --labels residual")
        if self.alpha_deg[1] > 90.0:
            raise InputError(f"dataset.alpha_deg must lie in [0, 90] (got {self.alpha_deg})")


def episode_params(cfg: DatasetConfig, k: int, scenario_doc: dict) -> dict:
    """Campaign member k: every drawn condition, so that the run is a pure function of it."""
    rng = np.random.default_rng([cfg.seed, k])

    def draw(rng_: tuple[float, float]) -> float:
        return float(rng.uniform(*rng_))

    return {"scenario": scenario_doc, "seed": cfg.seed * 100_003 + k, "episode": k,
            "alpha_deg": draw(cfg.alpha_deg), "alt_km": draw(cfg.alt_km),
            "cd_scale": draw(cfg.coeff_scale), "cr_scale": draw(cfg.coeff_scale),
            "misalignment_deg": draw(cfg.misalignment_deg),
            "magnitude_sigma": draw(cfg.magnitude_sigma),
            "gnss_pos_sigma_m": draw(cfg.gnss_pos_sigma_m),
            "gnss_vel_sigma_mps": draw(cfg.gnss_vel_sigma_mps),
            "labels": cfg.labels, "draws": cfg.draws, "policy_model_dir": cfg.policy_model_dir,
            # Only when on, so that a legacy-base dataset keeps its campaign id.
            **({"feedback_retarget_e": True} if cfg.feedback_retarget_e else {}),
            # Only when not the default, so that the datasets made before it keep their hash.
            **({"label_target": cfg.label_target} if cfg.label_target != "waypoint" else {})}


def episode_scenario(params: dict):
    """The scenario of one dataset episode: the base scenario shifted to ``alt_km`` with the
    drag/SRP scales, misalignment, magnitude error and GNSS noise that ``params`` drew."""
    from ground.run_kinds import _shift_altitude as shift_altitude
    from ground.scenario import scenario_from_dict

    sc = scenario_from_dict(params.get("scenario", {}), "<dataset scenario>")
    sc = shift_altitude(sc, float(params["alt_km"]))
    sp = sc.spacecraft
    return replace(sc, spacecraft=replace(sp, cd=sp.cd * params["cd_scale"],
                                          cr=sp.cr * params["cr_scale"]),
                   errors=replace(sc.errors,
                                  misalignment_rad=math.radians(params["misalignment_deg"]),
                                  magnitude_sigma=params["magnitude_sigma"]),
                   gnss=replace(sc.gnss, pos_sigma_m=params["gnss_pos_sigma_m"],
                                vel_sigma_mps=params["gnss_vel_sigma_mps"]))


def episode_run(params: dict) -> dict:
    """One episode (run kind ``oracle_episode``): rows of features and labels. ``labels``
    "oracle": flown and labelled by the clairvoyant oracle; "residual" (absent in the first
    datasets' members: "oracle"): flown by feedback or the residual policy model and labelled
    with the expected residual (ground/residual_labels.py)."""
    from ground.simulation import SimulationSettings, feedback_config, simulate

    sc = episode_scenario(params)
    seed, alpha = int(params["seed"]), params["alpha_deg"]
    if params.get("labels", "oracle") == "residual":
        from ground.learned import is_residual_model, make_learned_corrector
        from ground.residual_labels import LabelConfig, ResidualLabeller

        # Members of the campaigns made before the key existed flew without the e rows.
        settings = SimulationSettings(retarget_e=bool(params.get("feedback_retarget_e", False)))
        fb_cfg = feedback_config(settings)
        policy_dir = params.get("policy_model_dir", "")
        policy = None
        if policy_dir:
            if not is_residual_model("lstm", policy_dir):
                raise InputError(f"--policy-model-dir {policy_dir!r}: not a residual model")
            policy = make_learned_corrector("lstm", policy_dir, fb_cfg)

        def labeller(truth, scenario):
            return ResidualLabeller(scenario, truth, fb_cfg, draws=int(params["draws"]),
                                    seed=seed, policy=policy,
                                    config=LabelConfig(target=params.get("label_target",
                                                                         "waypoint")),
                                    decision_lead_s=settings.decision_lead_s)

        res = simulate(sc, "feedback", seed=seed, alpha_deg=alpha, settings=settings,
                       corrector_factory=labeller)
    else:
        res = simulate(sc, "oracle", seed=seed, alpha_deg=alpha)
    return {"features": [d.features.tolist() for d in res.decisions],
            "labels": [d.label.tolist() for d in res.decisions],
            "t_s": [d.t_s for d in res.decisions],
            "arc_index": [d.arc_index for d in res.decisions],
            "miss_m": res.miss_distance_m, "dv_used_mps": res.dv_used_mps,
            "flights": int(sum(d.flights for d in res.decisions))}


# --- the files ---------------------------------------------------------------------------------
@dataclass
class Dataset:
    """Episodes as arrays: ``x[e]`` (T_e, 27) features, ``y[e]`` (T_e, 4) labels."""

    x: list[np.ndarray]
    y: list[np.ndarray]
    episodes: list[dict]  #: per-episode conditions and outcome
    norm: dict  #: {"feature_mean", "feature_std", "label_mean", "label_std"}
    manifest: dict

    @property
    def n_rows(self) -> int:
        return int(sum(len(a) for a in self.x))


def _std(a: np.ndarray) -> np.ndarray:
    """Per-column std; 1 for a (near-)constant column, whose standardised value is then 0
    either way. A tiny floor instead would multiply its weights by 1/floor at export and
    cancel catastrophically in float32 (measured: 7e-5 of ONNX-vs-PyTorch difference with the
    constant time-to-burn feature at a 1e-6 floor)."""
    s = a.std(0)
    return np.where(s > 1e-9 * np.maximum(np.abs(a.mean(0)), 1.0), s, 1.0)


def normalization(xs: list[np.ndarray], ys: list[np.ndarray]) -> dict:
    """Mean and std per feature and label over all rows (std 1 for a constant column)."""
    x, y = np.concatenate(xs), np.concatenate(ys)
    return {"feature_mean": x.mean(0).tolist(), "feature_std": _std(x).tolist(),
            "label_mean": y.mean(0).tolist(), "label_std": _std(y).tolist(),
            "features": list(FEATURES), "labels": list(LABELS)}


def write_dataset(out_dir: Path, members: list[tuple[dict, dict]], manifest: dict) -> Dataset:
    """Write (params, result) pairs, sorted by episode, as Parquet + statistics + manifest."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    members = sorted(members, key=lambda m: m[0]["episode"])
    cols: dict[str, list] = {"episode": [], "step": [], "t_s": [], "arc_index": []}
    for name in (*FEATURES, *LABELS, *EPISODE_COLUMNS):
        cols[name] = []
    xs, ys, eps = [], [], []
    for params, res in members:
        x, y = np.asarray(res["features"], float), np.asarray(res["labels"], float)
        if len(x) == 0:
            continue
        ep = {"episode": params["episode"], "alpha_deg": params["alpha_deg"],
              "alt_km": params["alt_km"], "cd": params["cd_scale"], "cr": params["cr_scale"],
              "misalignment_deg": params["misalignment_deg"],
              "magnitude_sigma": params["magnitude_sigma"],
              "gnss_pos_sigma_m": params["gnss_pos_sigma_m"],
              "gnss_vel_sigma_mps": params["gnss_vel_sigma_mps"],
              "miss_m": res["miss_m"], "dv_used_mps": res["dv_used_mps"]}
        xs.append(x)
        ys.append(y)
        eps.append(ep)
        n = len(x)
        cols["episode"] += [params["episode"]] * n
        cols["step"] += list(range(n))
        cols["t_s"] += list(res["t_s"])
        cols["arc_index"] += list(res["arc_index"])
        for j, name in enumerate(FEATURES):
            cols[name] += x[:, j].tolist()
        for j, name in enumerate(LABELS):
            cols[name] += y[:, j].tolist()
        for name in EPISODE_COLUMNS:
            cols[name] += [float(ep[name])] * n
    if not xs:
        raise InputError("dataset: no episode produced a decision (window too short?)")
    out_dir.mkdir(parents=True, exist_ok=True)
    table = pa.table(cols)
    pq.write_table(table, out_dir / DATA_FILE, compression="zstd")
    norm = normalization(xs, ys)
    (out_dir / NORM_FILE).write_text(json.dumps(norm, indent=1))
    manifest = {**manifest, "format_version": FORMAT_VERSION, "episodes": len(xs),
                "rows": int(sum(len(a) for a in xs)), "features": list(FEATURES),
                "labels": list(LABELS)}
    (out_dir / MANIFEST_FILE).write_text(json.dumps(manifest, indent=1))
    return Dataset(xs, ys, eps, norm, manifest)


def load_dataset(path: str | Path) -> Dataset:
    """Read a dataset directory; a missing, truncated or inconsistent file raises InputError."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    d = Path(path)
    for name in (DATA_FILE, NORM_FILE, MANIFEST_FILE):
        if not (d / name).is_file():
            raise InputError(f"dataset {str(d)!r}: {name} is missing (run cubecorr dataset)")
    try:
        manifest = json.loads((d / MANIFEST_FILE).read_text())
        norm = json.loads((d / NORM_FILE).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"dataset {str(d)!r}: corrupt JSON ({err})") from err
    if manifest.get("format_version") != FORMAT_VERSION:
        raise InputError(f"dataset {str(d)!r}: format_version must be {FORMAT_VERSION} "
                         f"(got {manifest.get('format_version')!r})")
    if list(manifest.get("features", [])) != list(FEATURES):
        raise InputError(f"dataset {str(d)!r}: its feature layout differs from this build's "
                         f"({len(manifest.get('features', []))} vs {len(FEATURES)} features)")
    try:
        table = pq.read_table(d / DATA_FILE)
    except (pa.ArrowInvalid, OSError) as err:
        raise InputError(f"dataset {str(d)!r}: {DATA_FILE} is corrupt or truncated "
                         f"({err})") from err
    need = ("episode", "step", *FEATURES, *LABELS)
    missing = [c for c in need if c not in table.column_names]
    if missing:
        raise InputError(f"dataset {str(d)!r}: {DATA_FILE} lacks columns {missing[:3]}")
    cols = {c: table.column(c).to_numpy() for c in table.column_names}
    x_all = np.stack([cols[c] for c in FEATURES], 1).astype(float)
    y_all = np.stack([cols[c] for c in LABELS], 1).astype(float)
    if not (np.all(np.isfinite(x_all)) and np.all(np.isfinite(y_all))):
        raise InputError(f"dataset {str(d)!r}: non-finite features or labels")
    ep_ids = cols["episode"]
    xs, ys, eps = [], [], []
    for e in np.unique(ep_ids):
        rows = np.flatnonzero(ep_ids == e)
        rows = rows[np.argsort(cols["step"][rows])]
        xs.append(x_all[rows])
        ys.append(y_all[rows])
        eps.append({c: float(cols[c][rows[0]]) for c in EPISODE_COLUMNS if c in cols}
                   | {"episode": int(e)})
    if len(xs) != manifest.get("episodes") or len(x_all) != manifest.get("rows"):
        raise InputError(f"dataset {str(d)!r}: {len(xs)} episodes / {len(x_all)} rows, the "
                         f"manifest says {manifest.get('episodes')} / {manifest.get('rows')}")
    for key in ("feature_mean", "feature_std", "label_mean", "label_std"):
        want = len(FEATURES) if key.startswith("feature") else len(LABELS)
        if len(norm.get(key, [])) != want:
            raise InputError(f"dataset {str(d)!r}: {NORM_FILE} {key} must have {want} values")
    return Dataset(xs, ys, eps, norm, manifest)


def config_dict(cfg: DatasetConfig) -> dict:
    """The configuration as the campaign hash and the manifest record it; label_target only
    when it is not the default and feedback_retarget_e only when on (the datasets made before
    either keep their campaign id)."""
    d = asdict(cfg)
    if d["label_target"] == "waypoint":
        del d["label_target"]
    if not d["feedback_retarget_e"]:  # the base of every dataset made before the setting
        del d["feedback_retarget_e"]
    return d


def feedback_base_of(manifest: dict) -> dict[str, bool]:
    """The feedback a residual dataset's labels were taken against (ground/learned.py
    "feedback_base"): datasets made before the key existed flew without the e rows."""
    return {"retarget_e": bool(manifest.get("config", {}).get("feedback_retarget_e", False))}


def arc_half_angle_of(manifest: dict) -> float:
    """The planner's arc half-width [deg] the dataset's episodes flew (ground/learned.py
    "arc_half_angle_deg"): datasets made before the key existed flew 15 deg arcs."""
    from ground.learned import LEGACY_ARC_HALF_ANGLE_DEG, checked_arc_half_angle_deg

    return checked_arc_half_angle_deg(
        manifest.get("arc_half_angle_deg", LEGACY_ARC_HALF_ANGLE_DEG), "dataset manifest:")


def label_kind(manifest: dict) -> str:
    """The dataset's label definition ("oracle" for datasets made before the residual form)."""
    return str(manifest.get("config", {}).get("labels", "oracle"))


__all__ = ["DATA_FILE", "FEATURES", "LABELS", "MANIFEST_FILE", "NORM_FILE", "Dataset",
           "DatasetConfig", "arc_half_angle_of", "episode_params", "episode_run",
           "feedback_base_of", "label_kind",
           "load_dataset",
           "normalization", "write_dataset"]
