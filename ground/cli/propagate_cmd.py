"""``cubecorr propagate``: propagate osculating classical elements with the truth gravity model."""

from __future__ import annotations

import argparse
import math

from flight import constants
from flight.elements import ClassicalElements
from flight.errors import InputError
from ground import propagation
from ground.force_model import DRAG_MODELS, GRAVITY_MODELS
from ground.scenario import Spacecraft
from ground.serialize import classical_dict, qns_dict
from ground.timescales import parse_utc
from ground.units import KM, deg_to_rad, rad_to_deg

#: The default orbit: 750 km, near sun-synchronous, as in the paper's setting.
DEFAULT_A_KM = (constants.R_EARTH + 750e3) / KM


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "propagate",
        help="propagate an orbit (point mass + zonal J2..J6, DOP853)",
        description="Propagate initial osculating classical elements and print the final state, "
        "its osculating and mean elements, and the integrator statistics.",
    )
    p.add_argument("--a-km", type=float, default=DEFAULT_A_KM, help="semi-major axis [km]")
    p.add_argument("--e", type=float, default=0.001, help="eccentricity [-], 0 <= e < 1")
    p.add_argument("--i-deg", type=float, default=98.4, help="inclination [deg], 0..180")
    p.add_argument("--raan-deg", type=float, default=30.0, help="RAAN [deg]")
    p.add_argument("--argp-deg", type=float, default=90.0, help="argument of perigee [deg]")
    p.add_argument("--nu-deg", type=float, default=0.0, help="true anomaly [deg]")
    p.add_argument("--duration-s", type=float, default=86400.0, help="duration [s], >= 0")
    p.add_argument("--gravity", choices=list(GRAVITY_MODELS), default="j2-j6",
                   help="gravity model (default j2-j6)")
    p.add_argument("--drag", choices=list(DRAG_MODELS), default="none",
                   help="atmospheric drag model (default none)")
    p.add_argument("--srp", action="store_true", help="solar radiation pressure, conical shadow")
    p.add_argument("--third-body", action="store_true", help="Sun and Moon point masses")
    sc = Spacecraft.default()
    p.add_argument("--mass-kg", type=float, default=sc.mass_kg, help="mass [kg], > 0")
    p.add_argument("--area-m2", type=float, default=sc.area_m2, help="cross-section [m^2], >= 0")
    p.add_argument("--cd", type=float, default=sc.cd, help="drag coefficient, >= 0")
    p.add_argument("--cr", type=float, default=sc.cr, help="radiation-pressure coefficient, >= 0")
    p.add_argument("--epoch", default="2027-03-01T00:00:00Z",
                   help="epoch, ISO 8601 UTC (for the Sun, Moon and the diurnal bulge)")
    p.add_argument("--rtol", type=float, default=propagation.DEFAULT_RTOL,
                   help="integrator relative tolerance (default %(default)g)")
    p.add_argument("--atol", type=float, default=propagation.DEFAULT_ATOL,
                   help="integrator absolute tolerance, m and m/s (default %(default)g)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def request_from_args(args: argparse.Namespace) -> propagation.PropagationRequest:
    initial = ClassicalElements(
        a=args.a_km * KM,
        e=args.e,
        i=deg_to_rad(args.i_deg),
        raan=deg_to_rad(args.raan_deg),
        argp=deg_to_rad(args.argp_deg),
        nu=deg_to_rad(args.nu_deg),
    )
    try:
        epoch = parse_utc(args.epoch)
    except ValueError as err:
        raise InputError(f"--epoch {err}") from err
    return propagation.PropagationRequest(
        initial=initial,
        duration_s=args.duration_s,
        gravity=args.gravity,
        drag=args.drag,
        srp=args.srp,
        third_body=args.third_body,
        spacecraft=Spacecraft(args.mass_kg, args.area_m2, args.cd, args.cr),
        epoch=epoch,
        rtol=args.rtol,
        atol=args.atol,
    )


def run(args: argparse.Namespace) -> dict:
    result = propagation.propagate(request_from_args(args))
    return {
        "duration_s": result.request.duration_s,
        "gravity": result.request.gravity,
        "drag": result.request.drag,
        "srp": result.request.srp,
        "third_body": result.request.third_body,
        "epoch": result.request.epoch.isoformat().replace("+00:00", "Z"),
        "initial_osculating": classical_dict(result.request.initial),
        "r_eci_m": [float(x) for x in result.final.r_eci],
        "v_eci_mps": [float(x) for x in result.final.v_eci],
        "osculating": classical_dict(result.osculating),
        "mean": qns_dict(result.mean),
        "steps": result.steps_accepted,
        "steps_rejected": result.steps_rejected,
        "rhs_evaluations": result.rhs_evaluations,
        "rtol": result.request.rtol,
        "atol": result.request.atol,
        "constants": constants.as_dict(),
    }


def render(out: dict) -> str:
    osc, mean = out["osculating"], out["mean"]
    r, v = out["r_eci_m"], out["v_eci_mps"]
    e_mean = math.hypot(mean["ex"], mean["ey"])
    lines = [
        f"propagated {out['duration_s']:.1f} s with gravity {out['gravity']}, drag "
        f"{out['drag']}, SRP {'on' if out['srp'] else 'off'}, Sun/Moon "
        f"{'on' if out['third_body'] else 'off'} "
        f"({out['steps']} steps, {out['steps_rejected']} rejected, "
        f"{out['rhs_evaluations']} force evaluations)",
        f"  r_eci   [km]   {r[0] / KM:14.6f} {r[1] / KM:14.6f} {r[2] / KM:14.6f}",
        f"  v_eci   [km/s] {v[0] / KM:14.9f} {v[1] / KM:14.9f} {v[2] / KM:14.9f}",
        "                     a [km]          e      i [deg]   RAAN [deg]   argp [deg]",
        f"  osculating {osc['a_m'] / KM:14.6f} {osc['e']:10.7f} {rad_to_deg(osc['i_rad']):12.6f} "
        f"{rad_to_deg(osc['raan_rad']):12.6f} {rad_to_deg(osc['argp_rad']):12.6f}"
        f"   nu {rad_to_deg(osc['nu_rad']):.6f} deg",
        f"  mean       {mean['a_m'] / KM:14.6f} {e_mean:10.7f} {rad_to_deg(mean['i_rad']):12.6f} "
        f"{rad_to_deg(mean['raan_rad']):12.6f} "
        f"{rad_to_deg(math.atan2(mean['ey'], mean['ex'])) % 360.0:12.6f}"
        f"   u (mean) {rad_to_deg(mean['u_rad']):.6f} deg",
    ]
    return "\n".join(lines)
