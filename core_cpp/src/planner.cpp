// J2-optimised manoeuvre planner and direct baseline (see planner.hpp and docs/planner.md).
//
// Structure of a solve:
//  1. Drift-consistent initial and target states (exact zonal energy -> mean a).
//  2. For each revolution candidate j (the phase to gain is du_j = u_f - u_0 + 2 pi j): the
//     closed-form transfer orbit of the paper's eqs. 5-7 (corrected), its feasibility and an
//     eq. 8 dv estimate, for the node sequence and for the hybrid one (the RAAN split of a
//     linearised, convex dv model; planner.hpp); keep the cheapest feasible candidate.
//  3. Anchor the thrust arcs in (unwrapped) mean argument of latitude: M1 pairs at u = pi/2 +
//     m pi right after the start, M2 at the nodes (hybrid: +-psi) after M1, M4 at the last
//     nodes (hybrid: -+psi) before tau, M3 pairs before M4. Oblique arcs
//     (PlannerConfig::oblique_arcs): no M1 or M3 arcs; M2 from the start on and M4 carry them
//     as tangential components, in pairs half an orbit apart.
//  4. Newton on (a_t, i_t) for the RAAN and u residuals at tau in an inner model whose arc jumps
//     are linear in dv with frozen per-arc coefficients, corrected by the defect of the full
//     model (GL quadrature of the GVE over each arc); refresh the coefficients and repeat until
//     the full model's residual is below kPlanClosureTol.
#include "cubecorr/planner.hpp"

#include <cmath>
#include <initializer_list>
#include <limits>

#include "cubecorr/gravity_zonal.hpp"
#include "cubecorr/gve.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/mean_osc.hpp"

namespace cubecorr {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kHalfPi = 0.5 * kPi;
// Gauss-Legendre 2-point abscissa 1/sqrt(3) on [-1, 1] (Abramowitz & Stegun 25.4.29).
constexpr double kGl2 = 0.57735026918962576451;
// Margins of the arc schedule: arc counts are chosen for 90 % of the largest arc, and the
// angular gaps between arcs are computed with durations inflated by 20 %, so that the few-%
// changes of the durations during Newton keep the anchors valid.
constexpr double kArcFill = 0.9;
constexpr double kGapInflate = 1.2;
// Newton step limits (a safeguard, never active on a converging solve): 50 km and 0.1 rad.
constexpr double kMaxStepA = 50.0e3;
constexpr double kMaxStepI = 0.1;
// Forward-difference steps of the Newton Jacobian: 1 m and 1e-7 rad. The residuals are
// linear in (a_t, i_t) to ~1e-4 relative over such steps, so the Jacobian is accurate to 1e-4
// and Newton converges linearly at that rate (3-4 steps to 1e-12 rad).
constexpr double kFdStepA = 1.0;
constexpr double kFdStepI = 1.0e-7;
// Bisection of the shortest window stops at this relative width.
constexpr double kWindowRelTol = 1e-9;

// The model state: drift-consistent mean elements with unwrapped RAAN and u, exact energy,
// mass and time.
struct State {
  double t{0.0};       // [s]
  double a{0.0};       // drift-consistent mean a [m]
  double ex{0.0};
  double ey{0.0};
  double i{0.0};       // [rad]
  double raan{0.0};    // unwrapped [rad]
  double u{0.0};       // unwrapped mean argument of latitude [rad]
  double energy{0.0};  // exact specific energy [J/kg]
  double mass{0.0};    // [kg]
};

double ecc(const State& s) { return std::sqrt(s.ex * s.ex + s.ey * s.ey); }

MeanElements to_mean(const State& s) {
  MeanElements m;
  m.a = s.a;
  m.ex = s.ex;
  m.ey = s.ey;
  m.i = s.i;
  m.raan = wrap_two_pi(s.raan);
  m.u = wrap_two_pi(s.u);
  return m;
}

bool finite_mean(const MeanElements& m) {
  return std::isfinite(m.a) && std::isfinite(m.ex) && std::isfinite(m.ey) &&
         std::isfinite(m.i) && std::isfinite(m.raan) && std::isfinite(m.u);
}

Status rates_of(const State& s, J2Rates* r) { return j2_secular_rates(s.a, ecc(s), s.i, r); }

// Kozai secular motion (j2_secular.hpp) from s.t to t: RAAN and u advance linearly, the
// e-vector turns rigidly at argp_dot.
void coast_with(State* s, const double t, const J2Rates& r) {
  const double dt = t - s->t;
  const double dw = r.argp_dot * dt;
  const double c = std::cos(dw), sn = std::sin(dw);
  const double ex = c * s->ex - sn * s->ey;
  const double ey = sn * s->ex + c * s->ey;
  s->ex = ex;
  s->ey = ey;
  s->raan += r.raan_dot * dt;
  s->u += r.u_dot * dt;
  s->t = t;
}

Status coast(State* s, const double t) {
  J2Rates r{};
  const Status st = rates_of(*s, &r);
  if (!ok(st)) return st;
  coast_with(s, t, r);
  return Status::kOk;
}

// sin(x)/x, with its Taylor series near 0.
double sinc(const double x) {
  const double x2 = x * x;
  if (x2 < 1e-8) return 1.0 - x2 / 6.0;
  return std::sin(x) / x;
}

double sign_of(const double x) { return x < 0.0 ? -1.0 : 1.0; }

// Energy gained by a tangential arc of constant acceleration f and duration D beyond
// f * integral(v_t) along the unperturbed orbit: the thrust's own velocity change. In Hill's
// frame (Clohessy-Wiltshire, Vallado 4th ed. §6.8) a constant along-track f from rest gives an
// inertial transverse velocity change f t - f n^2 t^3 / 3 + O(t^5), so the extra energy is
// integral f dv_t = (f D)^2 / 2 (1 - (n D)^2 / 6) = kappa dv^2 / 2. Without it a 443 s arc at
// 50 mN / 12 kg is 0.063 J/kg (1.6 cm of a) off, 0.1 m of transfer a over six arcs.
double tangential_kappa(const double rate, const double duration) {
  const double x = rate * duration;
  return 1.0 - x * x / 6.0;
}

// Anchors: the smallest value >= u_min (largest <= u_max) congruent to phase modulo pi.
double next_anchor(const double u_min, const double phase) {
  return phase + kPi * std::ceil((u_min - phase) / kPi);
}
double prev_anchor(const double u_max, const double phase) {
  return phase + kPi * std::floor((u_max - phase) / kPi);
}

// GVE columns (gve.hpp) of T and N at one point of the coasting trajectory, per unit dv, on
// the osculating orbit of the mean state (mean_to_osculating), and the transverse speed h/r.
// The u row is turned into a mean-u rate with the equation of the centre: mean u = true u -
// 2 (ex sin u - ey cos u) + O(e^2) (Vallado 4th ed. eq. 2-28 to first order), so an e-vector
// change at fixed true u shifts the mean u.
// Considered and measured: mapping the osculating rates through the first-order mean map
// (mean rate = g - d(sp)/dx . g, one more mean_to_osculating per node) changed the J2-J6 truth
// miss of the default scenario by 7 m (339 -> 332 m) at twice the cost; it is not used.
struct NodeTerms {
  double vt{0.0};
  double vt_e{0.0};  // the e-vector part n a (ex cos u + ey sin u) of v_t (mean elements)
  Vec6 col_t{Vec6::Zero()};
  Vec6 col_n{Vec6::Zero()};
};

Status node_terms(const State& s, NodeTerms* out) {
  const MeanElements m = to_mean(s);
  QnsElements osc;
  Status st = mean_to_osculating(m, &osc);
  if (!ok(st)) return st;
  Mat63 B;
  st = gve_control_matrix(osc, &B);
  if (!ok(st)) return st;
  const double e2 = osc.ex * osc.ex + osc.ey * osc.ey;
  const double p = osc.a * (1.0 - e2);
  const double h = std::sqrt(kMuEarth * p);
  const double su = std::sin(osc.u), cu = std::cos(osc.u);
  const double r = p / (1.0 + osc.ex * cu + osc.ey * su);
  out->vt = h / r;
  // The e-vector term from the MEAN elements: the osculating e-vector carries J2 short-period
  // terms as large as e itself, which are not antisymmetric half an orbit later.
  out->vt_e = std::sqrt(kMuEarth / m.a) * (m.ex * std::cos(m.u) + m.ey * std::sin(m.u));
  for (int row = 0; row < 6; ++row) {
    out->col_t(row) = B(row, 1);
    out->col_n(row) = B(row, 2);
  }
  out->col_t(5) -= 2.0 * (out->col_t(1) * su - out->col_t(2) * cu);
  out->col_n(5) -= 2.0 * (out->col_n(1) * su - out->col_n(2) * cu);
  return Status::kOk;
}

Status drift_a_newton(double energy_jpkg, double e, double i, double a0, double* a_m);

// Apply a jump of the mean elements and the energy; a follows from the energy.
Status apply_jump(State* s, const Vec6& dx, const double d_energy) {
  s->ex += dx(1);
  s->ey += dx(2);
  s->i += dx(3);
  s->raan += dx(4);
  s->u += dx(5);
  s->energy += d_energy;
  if (!(s->i > 0.0 && s->i < kPi)) return Status::kBadInclination;
  return drift_a_newton(s->energy, ecc(*s), s->i, s->a, &s->a);
}

// Everything the arc simulation needs about one solve.
struct Targets {
  double energy_t{0.0};  // M1 target energy (transfer orbit)
  double i_t{0.0};       // M2 target inclination
  double energy_f{0.0};  // M3 target energy (target slot)
  double i_f{0.0};       // M4 target inclination
};

struct Goal {
  double raan_end{0.0};  // unwrapped RAAN the spacecraft must have at tau
  double u_end{0.0};     // unwrapped u the spacecraft must have at tau
  double raan_rate_f{0.0};
  double u_rate_f{0.0};
};

// Closed-form candidate (eqs. 5-7 corrected) for one revolution choice.
struct Candidate {
  Status status{Status::kOk};
  int j{0};
  double a_t{0.0};
  double i_t{0.0};
  double dv_estimate{0.0};
  double u_end{0.0};
  int k{0};
  double split{0.0};     // RAAN given to M2/M4 directly (0: the pure sequence) [rad]
  double phase2{0.0};    // mean u of the M2 arc centres modulo pi [rad] (0: the nodes)
  double phase4{0.0};    // and of M4
};

}  // namespace

// --- Energy and the drift-consistent semi-major axis -------------------------------------------

double energy_from_drift_a(const double a_m, const double e, const double i) {
  // Brouwer's first-order mean Hamiltonian: the Keplerian energy plus the orbit average of the
  // J2 term of U, <(a/r)^3 P2(sin(lat))> = -(1 - 3/2 sin^2 i) / (2 eta^3)
  // (Vallado 4th ed. §9.6 averaging; Brouwer 1959, AJ 64, eq. 9).
  const double eta2 = (1.0 - e) * (1.0 + e);
  const double eta3 = eta2 * std::sqrt(eta2);
  const double s2 = std::sin(i) * std::sin(i);
  const double c = kMuEarth * kJ2 * kREarth * kREarth * (1.0 - 1.5 * s2) / (2.0 * eta3);
  return -kMuEarth / (2.0 * a_m) - c / (a_m * a_m * a_m);
}

namespace {

// Newton on E(a) = energy for the drift-consistent a, from the guess a0 (the Keplerian
// -mu / (2E) is within 1e-3; the a before a burn arc within 1e-3 as well); quadratic, so 2-3
// of the kPlanEnergyIter steps reach 1e-10 relative.
Status drift_a_newton(const double energy_jpkg, const double e, const double i, const double a0,
                      double* const a_m) {
  if (!std::isfinite(energy_jpkg) || !std::isfinite(e) || !std::isfinite(i)) {
    return Status::kNonFinite;
  }
  if (!(energy_jpkg < 0.0)) return Status::kBadSemiMajorAxis;  // unbound
  if (!(e >= 0.0 && e < 1.0)) return Status::kBadEccentricity;
  const double eta2 = (1.0 - e) * (1.0 + e);
  const double eta3 = eta2 * std::sqrt(eta2);
  const double si = std::sin(i);
  const double c = kMuEarth * kJ2 * kREarth * kREarth * (1.0 - 1.5 * si * si) / (2.0 * eta3);
  double a = a0 > 0.0 ? a0 : -kMuEarth / (2.0 * energy_jpkg);
  for (int it = 0; it < kPlanEnergyIter; ++it) {
    const double inv = 1.0 / a;
    const double inv3 = inv * inv * inv;
    const double f = -0.5 * kMuEarth * inv - c * inv3 - energy_jpkg;
    const double df = 0.5 * kMuEarth * inv * inv + 3.0 * c * inv3 * inv;
    const double da = f / df;
    a -= da;
    if (std::fabs(da) < 1e-10 * a) break;
  }
  if (!std::isfinite(a) || !(a > 0.0)) return Status::kBadSemiMajorAxis;
  *a_m = a;
  return Status::kOk;
}

}  // namespace

Status drift_a_from_energy(const double energy_jpkg, const double e, const double i,
                           double* const a_m) {
  return drift_a_newton(energy_jpkg, e, i, 0.0, a_m);
}

Status plan_energy(const MeanElements& mean, const int degree, double* const energy_jpkg) {
  QnsElements osc;
  Status st = mean_to_osculating(mean, &osc);
  if (!ok(st)) return st;
  CartesianState cs;
  st = qns_to_cartesian(osc, kMuEarth, &cs);
  if (!ok(st)) return st;
  // Specific energy v^2/2 - U, U with a = +grad U (gravity_zonal.hpp).
  *energy_jpkg = 0.5 * cs.v_eci.squaredNorm() - zonal_potential(cs.r_eci, degree);
  return Status::kOk;
}

Status plan_drift_elements(const MeanElements& mean, const int degree, MeanElements* const drift,
                           double* const energy_jpkg) {
  if (!finite_mean(mean)) return Status::kNonFinite;
  if (degree < 2 || degree > kMaxZonalDegree) return Status::kPlanBadConfig;
  ClassicalElements ce;
  ce.a = mean.a;
  ce.e = std::hypot(mean.ex, mean.ey);
  ce.i = mean.i;
  Status st = check_classical(ce);
  if (!ok(st)) return st;
  if (std::fabs(std::sin(mean.i)) < kMinSinInclination) return Status::kEquatorial;
  double energy = 0.0;
  st = plan_energy(mean, degree, &energy);
  if (!ok(st)) return st;
  MeanElements d = mean;
  st = drift_a_from_energy(energy, ce.e, mean.i, &d.a);
  if (!ok(st)) return st;
  *drift = d;
  if (energy_jpkg != nullptr) *energy_jpkg = energy;
  return Status::kOk;
}

// --- The arc model shared by the planner and propagate_plan ------------------------------------

namespace {

// Coefficients of one arc centred at state c (the state the secular model has at the arc
// centre): the mean-element rates per unit dv averaged over the arc.
//  - Tangential finite arc: 2-point Gauss-Legendre nodes at t_c -+ quad_half_s / sqrt(3)
//    (quad_half_s: the arc's half-duration of the previous planner pass, so that the nodes do
//    not move while the arc is sized). The integrand (v_t and the e-vector rows) carries
//    J2 short-period terms in 2u that no closed form removes.
//  - Normal finite arc: every row is (r/h) x {sin u, cos u} x slowly varying factors, whose mean
//    over the arc is the centre value times sinc(u_dot D / 2): one node at the centre.
//  - Impulse: the centre value.
//  - Oblique finite arc: its tangential component as a tangential arc's (the two nodes), its
//    normal component as a normal arc's (the centre).
// r: the Kozai rates of c (of its a, e, i, which the coast to the arc centre does not change;
// the caller evaluated them once after the previous arc).
Status eval_coeffs(const State& c, const J2Rates& r, const BurnArc& arc, const bool impulsive,
                   Planner::ArcCoeffs* co) {
  Status st = Status::kOk;
  NodeTerms nt[2];
  int n_nodes = 1;
  const bool oblique = arc.axis == ArcAxis::kOblique;
  if (!impulsive && arc.axis != ArcAxis::kNormal && arc.quad_half_s > 0.0) {
    for (int k = 0; k < 2; ++k) {
      State x = c;
      coast_with(&x, c.t + (k == 0 ? -1.0 : 1.0) * kGl2 * arc.quad_half_s, r);
      st = node_terms(x, &nt[k]);
      if (!ok(st)) return st;
    }
    n_nodes = 2;
  } else {
    st = node_terms(c, &nt[0]);
    if (!ok(st)) return st;
  }
  double vt = 0.0, vt_e = 0.0;
  Vec6 col = Vec6::Zero(), other = Vec6::Zero();
  for (int k = 0; k < n_nodes; ++k) {
    vt += nt[k].vt / n_nodes;
    vt_e += nt[k].vt_e / n_nodes;
    col += (arc.axis == ArcAxis::kTransverse ? nt[k].col_t : nt[k].col_n) / n_nodes;
    other += nt[k].col_t / n_nodes;
  }
  if (oblique && n_nodes == 2) {
    NodeTerms centre;
    st = node_terms(c, &centre);
    if (!ok(st)) return st;
    col = centre.col_n;
  }
  co->rate = r.u_dot;
  co->vt = vt;
  co->vt_e = vt_e;
  co->a_ref = c.a;
  co->i_ref = c.i;
  co->dex = col(1);
  co->dey = col(2);
  co->du = col(5);
  if (arc.axis == ArcAxis::kTransverse) {
    co->primary = vt;
    co->draan = 0.0;
    co->t_dex = 0.0;
    co->t_dey = 0.0;
    co->t_du = 0.0;
  } else {
    co->primary = col(3);
    co->draan = col(4);
    // The tangential part: v_t (cos delta - 1) of an exact impulsive plane rotation, or an
    // oblique arc's tangential component.
    co->t_dex = other(1);
    co->t_dey = other(2);
    co->t_du = other(5);
  }
  return Status::kOk;
}

// Jump of the mean elements and energy for an arc of dv (RTN) and duration D with coefficients
// co; the same function sizes the arcs (planner) and replays them (propagate_plan).
void jump_of(const Planner::ArcCoeffs& co, const ArcAxis axis, const bool impulsive,
             const Vec3& dv, const double duration, Vec6* dx, double* de) {
  dx->setZero();
  if (axis == ArcAxis::kTransverse) {
    (*dx)(1) = co.dex * dv(1);
    (*dx)(2) = co.dey * dv(1);
    (*dx)(5) = co.du * dv(1);
    // T thrust: dE/dt = v_t f; the velocity the arc itself adds gives kappa (f D)^2 / 2.
    *de = co.primary * dv(1) + 0.5 * tangential_kappa(co.rate, duration) * dv(1) * dv(1);
    return;
  }
  const double shape = impulsive ? 1.0 : sinc(0.5 * co.rate * duration);
  const double q = shape * dv(2);
  (*dx)(1) = co.dex * q + co.t_dex * dv(1);
  (*dx)(2) = co.dey * q + co.t_dey * dv(1);
  (*dx)(3) = co.primary * q;
  (*dx)(4) = co.draan * q;
  (*dx)(5) = co.du * q + co.t_du * dv(1);
  // Normal thrust does no work; an impulse's v.dv + |dv|^2/2 vanishes for an exact rotation.
  // An oblique arc's tangential component works as a tangential arc's (kappa of the whole
  // arc's duration: the component is constant over it).
  if (impulsive) {
    *de = co.vt * dv(1) + 0.5 * (dv(1) * dv(1) + dv(2) * dv(2));
  } else if (axis == ArcAxis::kOblique) {
    *de = co.vt * dv(1) + 0.5 * tangential_kappa(co.rate, duration) * dv(1) * dv(1);
  } else {
    *de = 0.0;
  }
}

}  // namespace

Status propagate_plan(const Plan& plan, const double t_s, MeanElements* const out) {
  if (!std::isfinite(t_s)) return Status::kNonFinite;
  if (t_s < 0.0 || t_s > plan.window_s) return Status::kBadDuration;
  if (plan.n_arcs < 0 || plan.n_arcs > kPlanMaxArcs) return Status::kPlanBadConfig;
  State s;
  s.t = 0.0;
  s.a = plan.initial_drift.a;
  s.ex = plan.initial_drift.ex;
  s.ey = plan.initial_drift.ey;
  s.i = plan.initial_drift.i;
  s.raan = plan.initial_drift.raan;
  s.u = plan.initial_drift.u;
  s.energy = plan.initial_energy_jpkg;
  const bool impulsive = plan.mode == ThrustMode::kImpulsive;
  // The rates are evaluated once per jump, as in the planner's simulate().
  J2Rates r{};
  Status st = rates_of(s, &r);
  if (!ok(st)) return st;
  for (int k = 0; k < plan.n_arcs; ++k) {
    const BurnArc& arc = plan.arcs[static_cast<std::size_t>(k)];
    if (arc.t_center_s > t_s) break;
    coast_with(&s, arc.t_center_s, r);
    Planner::ArcCoeffs co;
    st = eval_coeffs(s, r, arc, impulsive, &co);
    if (!ok(st)) return st;
    Vec6 dx;
    double de = 0.0;
    jump_of(co, arc.axis, impulsive, arc.dv_rtn_mps, arc.duration_s, &dx, &de);
    st = apply_jump(&s, dx, de);
    if (!ok(st)) return st;
    st = rates_of(s, &r);
    if (!ok(st)) return st;
  }
  coast_with(&s, t_s, r);
  *out = to_mean(s);
  return Status::kOk;
}

Status plan_control_matrix(const Plan& plan, const double t_s, QnsElements* const osc,
                           Mat63* const b) {
  MeanElements m{};
  Status s = propagate_plan(plan, t_s, &m);
  if (!ok(s)) return s;
  s = mean_to_osculating(m, osc);
  if (!ok(s)) return s;
  return gve_control_matrix(*osc, b);
}

// --- Planner ---------------------------------------------------------------------------------------

Status Planner::init(const PlannerConfig& cfg) {
  initialised_ = false;
  const bool finite = std::isfinite(cfg.mass_kg) && std::isfinite(cfg.thrust_n) &&
                      std::isfinite(cfg.isp_s) && std::isfinite(cfg.min_perigee_altitude_m) &&
                      std::isfinite(cfg.max_arc_half_angle_rad) &&
                      std::isfinite(cfg.arc_half_angle_rad) &&
                      std::isfinite(cfg.start_delay_s) && std::isfinite(cfg.end_margin_s) &&
                      std::isfinite(cfg.min_arc_gap_s);
  if (!finite || !(cfg.mass_kg > 0.0) || !(cfg.thrust_n > 0.0) || !(cfg.isp_s > 0.0) ||
      !(cfg.max_arc_half_angle_rad > 0.0) || !(cfg.max_arc_half_angle_rad < kHalfPi) ||
      !(cfg.arc_half_angle_rad > 0.0) || !(cfg.arc_half_angle_rad <= cfg.max_arc_half_angle_rad) ||
      cfg.min_perigee_altitude_m < 0.0 || cfg.start_delay_s < 0.0 || cfg.end_margin_s < 0.0 ||
      cfg.min_arc_gap_s < 0.0 || cfg.energy_degree < 2 || cfg.energy_degree > kMaxZonalDegree ||
      (cfg.mode != ThrustMode::kFinite && cfg.mode != ThrustMode::kImpulsive) ||
      (cfg.plane_change != PlaneChange::kCheapest && cfg.plane_change != PlaneChange::kNodes) ||
      (cfg.oblique_arcs && cfg.mode != ThrustMode::kFinite)) {
    return Status::kPlanBadConfig;
  }
  cfg_ = cfg;
  initialised_ = true;
  return Status::kOk;
}

namespace {

// Working context of one solve (lives on the stack of Planner::plan: ~200 bytes).
struct Context {
  const PlannerConfig* cfg{nullptr};
  State s0{};         // spacecraft at the epoch
  State f0{};         // target slot at the epoch
  double tau{0.0};
  double d_raan{0.0}; // RAAN gap wrap_pi(raan_f - raan_0)
  J2Rates rates_f{};
  bool impulsive{false};
  bool oblique{false};  // PlannerConfig::oblique_arcs (finite mode only: Planner::init)
  // First-order partials of the Kozai rates at the target (j2_secular.hpp's rates: n (R/p)^2
  // ~ a^-7/2, Keplerian n ~ a^-3/2): RAAN and mean-u rates per m of a and per rad of i.
  double raan_da{0.0};
  double raan_di{0.0};
  double u_da{0.0};
  double u_da_j2{0.0};  // the J2 part of u_da (eq. 7; the Keplerian -3/2 n / a is eq. 6)
  double u_di{0.0};
  // Constants of linear_cost: sin and cos of i_f, the circular speed v_f [m/s], and the
  // determinant of the partials' matrix [rad^2 / (s^2 m)] (tau-independent).
  double sin_f{0.0};
  double cos_f{0.0};
  double v_f{0.0};
  double lin_det{0.0};
  // PlanRequest::hybrid_phase_hint_rad (NaN: none).
  double phase_hint{kNaN};
  // Narrowest arc width this solve may split to: step `width_step` of width_of
  // (0: PlannerConfig::arc_half_angle_rad). Planner::plan raises it when a solve fails.
  int width_step{0};
};

double accel_of(const Context& cx, const double mass) { return cx.cfg->thrust_n / mass; }

// Arc duration [s] of half-width `half` [rad] at mean-u rate `rate`.
double arc_s_of(const double half, const double rate) { return 2.0 * half / rate; }

// Arcs [-] a normal manoeuvre of dv [m/s] needs at acceleration f [m/s^2] and mean-u rate
// `rate` with arcs of half-width at most `half`: each changes i by sinc(half) of its dv.
double normal_arcs(const double dv, const double f, const double rate, const double half) {
  const double n = std::ceil(dv / (f * arc_s_of(half, rate) * sinc(half) * kArcFill));
  return n < 1.0 ? 1.0 : n;
}

// Tangential pairs [-] a manoeuvre of dv needs with arcs of half-width at most `half`.
double tangential_pairs(const double dv, const double f, const double rate, const double half) {
  const double n = std::ceil(dv / (2.0 * f * arc_s_of(half, rate) * kArcFill));
  return n < 1.0 ? 1.0 : n;
}

// Width step k of kPlanWidenSteps [rad]: arc_half_angle_rad at 0, max_arc_half_angle_rad
// (exactly) at kPlanWidenSteps, evenly between.
double width_of(const PlannerConfig& cfg, const int k) {
  if (k >= kPlanWidenSteps) return cfg.max_arc_half_angle_rad;
  const double span = cfg.max_arc_half_angle_rad - cfg.arc_half_angle_rad;
  return cfg.arc_half_angle_rad + span * static_cast<double>(k) / kPlanWidenSteps;
}

// The half-width a manoeuvre's arcs are split to: width step cx.width_step
// (PlannerConfig::arc_half_angle_rad unless Planner::plan widened the solve), or
// max_arc_half_angle_rad where that step needs more than kPlanMaxArcsPerManeuver arcs
// (`arcs_of(half)` counts them). Not the narrowest step that fits: at 5 days that made
// the closed form pick a branch 4.7 % dearer (test_planner_oblique.cpp's sweep).
template <typename ArcsOf>
double split_half_angle(const Context& cx, const ArcsOf& arcs_of) {
  const double half = width_of(*cx.cfg, cx.width_step);
  return arcs_of(half) > static_cast<double>(kPlanMaxArcsPerManeuver)
             ? cx.cfg->max_arc_half_angle_rad
             : half;
}

// Arc phases of the inclination burns for a direct RAAN share `split`: both burns get the same
// |psi|, with tan psi = sin i |split| / (|di2| + |di4|), so that their plane rotations
// (di, sin i dRAAN) are parallel and each takes the share |di_m| / (|di2| + |di4|) of split.
// A burn at u = psi + m pi turns the plane about the radius there: di ~ cos psi, dRAAN ~ sin psi
// / sin i per unit rotation (Vallado 4th ed. §6.5, the combined plane change). psi is clamped
// at kPlanMaxSplitPhase; the drift (Newton) then closes what the clamp removes.
void split_phases(const double split, const double sin_i, const double di2, const double di4,
                  double* phase2, double* phase4, double* psi_out) {
  const double sum = std::fabs(di2) + std::fabs(di4);
  double psi = 0.0;
  if (split != 0.0) {
    psi = sum > 0.0 ? std::atan(sin_i * std::fabs(split) / sum) : kPlanMaxSplitPhase;
    psi = std::fmin(psi, kPlanMaxSplitPhase) * sign_of(split);
  }
  *phase2 = (di2 == 0.0 || psi == 0.0) ? 0.0 : sign_of(di2) * psi;
  *phase4 = (di4 == 0.0 || psi == 0.0) ? 0.0 : sign_of(di4) * psi;
  *psi_out = psi;
}

// The closed-form transfer orbit of one revolution candidate: eq. 5 (corrected) for i_t with
// the exact Kozai node rate, eq. 6-7 (corrected) for a_t, swept up to kPlanGuessIter times
// (until a_t moves by less than kPlanGuessTolA) because they are coupled (n_t, p_t in eq. 5;
// i_t in eq. 7). `split`: the RAAN the inclination burns change directly (hybrid sequence; 0
// for the paper's), so drift must close d_raan - split, and the phase gap grows by
// cos(i) split (u is counted from the node: du = -cos i dRAAN, the u row of gve.hpp).
Candidate closed_form(const Context& cx, const int j, const double split) {
  Candidate c;
  c.j = j;
  c.split = split;
  const State& f = cx.f0;
  const double e0 = ecc(cx.s0);
  const double tau = cx.tau;
  // Phase the spacecraft must gain on the target slot over tau.
  const double du = (f.u - cx.s0.u) + kTwoPi * j;
  c.u_end = cx.s0.u + du + cx.rates_f.u_dot * tau;
  c.k = static_cast<int>(std::floor((du + cx.rates_f.u_dot * tau) / kTwoPi));
  const double sf = std::sin(f.i), cf = std::cos(f.i);
  const double du_drift = du + cf * split;
  // Eq. 4: the transfer node rate equals the target's plus the drift's share of the gap over
  // tau.
  const double raan_rate_t = cx.rates_f.raan_dot + (cx.d_raan - split) / tau;
  const double n_f = std::sqrt(kMuEarth / (f.a * f.a * f.a));
  const double revs_f = n_f * tau / kTwoPi;  // the paper's k: target revolutions in tau
  const double dudot_da = cx.u_da_j2;
  const double dudot_di = cx.u_di;
  double a_t = f.a, i_t = f.i;
  for (int it = 0; it < kPlanGuessIter; ++it) {
    J2Rates rt{};
    const Status st = j2_secular_rates(a_t, e0, i_t, &rt);
    if (!ok(st)) {
      c.status = st;
      return c;
    }
    // Eq. 5 corrected: cos i_t = -2 p_t^2 (raan_dot_f + dRAAN/tau) / (3 J2 R^2 nbar_t).
    const double p_t = a_t * (1.0 - e0 * e0);
    const double cos_it =
        -2.0 * p_t * p_t * raan_rate_t / (3.0 * kJ2 * kREarth * kREarth * rt.mean_motion);
    if (!(std::fabs(cos_it) <= 1.0)) {
      c.status = Status::kPlanNoTransferInclination;
      return c;
    }
    i_t = std::acos(cos_it);
    // Eq. 7 corrected: the J2 phase the transfer gains on the target, to first order.
    const double du_j2 = (dudot_da * (a_t - f.a) + dudot_di * (i_t - f.i)) * tau;
    // Eq. 6 corrected: (a_t / a_f)^(-3/2) = 1 + (du - du_J2) / (2 pi k).
    const double ratio = 1.0 + (du_drift - du_j2) / (kTwoPi * revs_f);
    if (!(ratio > 0.0)) {
      c.status = Status::kPlanPerigeeTooLow;
      return c;
    }
    const double a_prev = a_t;
    a_t = f.a * std::pow(ratio, -2.0 / 3.0);
    // The sweeps contract ~1e-3-fold (i_t's pull on eq. 7 is O(J2) of a's): 3 or 4 reach it.
    if (std::fabs(a_t - a_prev) < kPlanGuessTolA) break;
  }
  c.a_t = a_t;
  c.i_t = i_t;
  if (std::fabs(std::sin(i_t)) < kMinSinInclination) {
    c.status = Status::kEquatorial;
    return c;
  }
  if (a_t * (1.0 - e0) - kREarth < cx.cfg->min_perigee_altitude_m) {
    c.status = Status::kPlanPerigeeTooLow;
    return c;
  }
  const double di2 = i_t - cx.s0.i, di4 = f.i - i_t;
  double psi = 0.0;
  split_phases(split, sf, di2, di4, &c.phase2, &c.phase4, &psi);
  // Eq. 8 estimate: tangential dv ~ |dE| / v, normal dv ~ v |di| / cos(psi); oblique arcs
  // carry both in one, hypot(tangential, normal) per manoeuvre pair (M1 in M2, M3 in M4).
  const double e_t = energy_from_drift_a(a_t, e0, i_t);
  const double v0 = std::sqrt(kMuEarth / cx.s0.a), vt = std::sqrt(kMuEarth / a_t);
  const double t1 = std::fabs(e_t - cx.s0.energy) / v0, t3 = std::fabs(f.energy - e_t) / vt;
  const double n2 = vt * std::fabs(di2) / std::cos(psi), n4 = vt * std::fabs(di4) / std::cos(psi);
  c.dv_estimate = cx.oblique ? std::hypot(t1, n2) + std::hypot(t3, n4) : t1 + t3 + n2 + n4;
  return c;
}

// Eq. 8 dv [m/s] of the linearised problem for the phase gap du and the direct RAAN share
// `split`: (a_t, i_t) from the Kozai partials at the target,
//   [raan_da raan_di; u_da u_di] tau (a_t - a_f, i_t - i_f) = (d_raan - split, du + cos i split),
// and dv / v = (|a_t - a0| + |a_f - a_t|) / (2 a) + hypot(|i_t - i0| + |i_f - i_t|, sin i split)
// (tangential dv = v da / (2a), vis-viva; parallel plane rotations, split_phases). Convex in
// split: a sum of |affine| terms and the norm of an affine-convex pair. Oblique arcs: the plane
// rotation is shared between M2 and M4 as |di2| : |di4| (split_phases), and each carries its
// phasing change, dv / v = hypot(|a_t - a0| / (2a), w2) + hypot(|da| / (2a), w4); not proven
// convex, and the golden section then finds a local minimum (the closed form and Newton that
// follow do not depend on its being the global one).
double linear_cost(const Context& cx, const double du, const double split) {
  const State& f = cx.f0;
  const double r0 = cx.d_raan - split;
  const double r1 = du + cx.cos_f * split;
  const double det_tau = cx.lin_det * cx.tau;  // cx.tau changes in the shortest-window search
  const double da = (cx.u_di * r0 - cx.raan_di * r1) / det_tau;
  const double di = (cx.raan_da * r1 - cx.u_da * r0) / det_tau;
  const double a_t = f.a + da, i_t = f.i + di;
  // Plane rotations of ~1e-2 rad: the plain root neither overflows nor underflows.
  const double rot_i = std::fabs(i_t - cx.s0.i) + std::fabs(di);
  const double rot_raan = cx.sin_f * split;
  const double rot = std::sqrt(rot_i * rot_i + rot_raan * rot_raan);
  const double t1 = std::fabs(a_t - cx.s0.a) / (2.0 * f.a), t3 = std::fabs(da) / (2.0 * f.a);
  if (!cx.oblique) return cx.v_f * (t1 + t3 + rot);
  const double w2 = rot_i > 0.0 ? rot * std::fabs(i_t - cx.s0.i) / rot_i : 0.5 * rot;
  return cx.v_f * (std::hypot(t1, w2) + std::hypot(t3, rot - w2));
}

// The direct RAAN share that minimises linear_cost for phase gap du: golden section
// (kPlanSplitIter steps, bracket shrinks to 0.618^30 = 5e-7) on [-B, B], B = 2 |d_raan| + the
// RAAN the phasing altitude alone drifts (the optimum lies between 0 and about d_raan; the
// bracket is wider so that it is never active).
double best_split(const Context& cx, const double du) {
  const double da_phase = du / (cx.u_da * cx.tau);
  const double bound = 2.0 * std::fabs(cx.d_raan) + std::fabs(cx.raan_da * da_phase * cx.tau);
  if (!(bound > 0.0)) return 0.0;
  constexpr double kG = 0.61803398874989484820;  // (sqrt(5) - 1) / 2
  double lo = -bound, hi = bound;
  double x1 = hi - kG * (hi - lo), x2 = lo + kG * (hi - lo);
  double f1 = linear_cost(cx, du, x1), f2 = linear_cost(cx, du, x2);
  for (int it = 0; it < kPlanSplitIter; ++it) {
    if (f1 < f2) {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - kG * (hi - lo);
      f1 = linear_cost(cx, du, x1);
    } else {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + kG * (hi - lo);
      f2 = linear_cost(cx, du, x2);
    }
  }
  return 0.5 * (lo + hi);
}

// Estimated dv [m/s] and arc counts of the four manoeuvres of a transfer (a_t, i_t).
struct Layout {
  double dv[kPlanManeuvers]{};
  int n_arcs[kPlanManeuvers]{};
  double arc_s[kPlanManeuvers]{};  // estimated duration of one arc [s]
};

Status layout_for(const Context& cx, const Candidate& cand, Layout* lay) {
  const double a_t = cand.a_t, i_t = cand.i_t;
  const double e0 = ecc(cx.s0);
  const double e_t = energy_from_drift_a(a_t, e0, i_t);
  const double v0 = std::sqrt(kMuEarth / cx.s0.a), vt = std::sqrt(kMuEarth / a_t);
  lay->dv[0] = std::fabs(e_t - cx.s0.energy) / v0;
  lay->dv[1] = vt * std::fabs(i_t - cx.s0.i) / std::cos(cand.phase2);
  lay->dv[2] = std::fabs(cx.f0.energy - e_t) / vt;
  lay->dv[3] = vt * std::fabs(cx.f0.i - i_t) / std::cos(cand.phase4);
  if (cx.oblique) {
    // M1 flies inside M2 and M3 inside M4: each arc carries its share of both changes.
    for (int m = 1; m < kPlanManeuvers; m += 2) {
      lay->dv[m] = std::hypot(lay->dv[m - 1], lay->dv[m]);
      lay->dv[m - 1] = 0.0;
    }
  }
  J2Rates rt{};
  const Status st = j2_secular_rates(a_t, e0, i_t, &rt);
  if (!ok(st)) return st;
  const double f = accel_of(cx, cx.cfg->mass_kg);  // initial mass: the longest durations
  const double rate = rt.u_dot;
  for (int m = 0; m < kPlanManeuvers; ++m) {
    const bool tangential = (m % 2) == 0;
    if (cx.oblique && tangential) {
      lay->n_arcs[m] = 0;
      lay->arc_s[m] = 0.0;
      continue;
    }
    if (cx.impulsive) {
      // One exact plane rotation by delta, sin(delta) = dv / v_t (size_arc): it must exist.
      if (!tangential && !(lay->dv[m] < vt)) return Status::kPlanTooManyArcs;
      lay->n_arcs[m] = tangential ? 2 : 1;
      lay->arc_s[m] = 0.0;
      continue;
    }
    if (tangential) {
      // Pairs of equal arcs half an orbit apart (their e-vector changes cancel).
      const double dv = lay->dv[m];
      const double half = split_half_angle(
          cx, [&](const double h) { return 2.0 * tangential_pairs(dv, f, rate, h); });
      const double np = tangential_pairs(dv, f, rate, half);
      // Written so that a NaN count (0/0 dv) is refused too, before any cast to int.
      if (!(2.0 * np <= kPlanMaxArcsPerManeuver)) return Status::kPlanTooManyArcs;
      lay->n_arcs[m] = 2 * static_cast<int>(np);
      lay->arc_s[m] = lay->dv[m] / (2.0 * np * f);
    } else {
      // A normal arc of half-width phi changes i by (2 f / (v u_dot)) sin(phi). Oblique arcs
      // come in pairs half an orbit apart, like tangential arcs, so that their tangential
      // components' e-vector changes cancel.
      const double dv = lay->dv[m];
      const bool pairs = cx.oblique;
      const auto count = [&](const double h) {
        const double n = normal_arcs(dv, f, rate, h);
        return pairs ? 2.0 * std::ceil(0.5 * n) : n;
      };
      const double na = count(split_half_angle(cx, count));
      if (!(na <= kPlanMaxArcsPerManeuver)) return Status::kPlanTooManyArcs;
      lay->n_arcs[m] = static_cast<int>(na);
      const double s = lay->dv[m] / na * rt.u_dot / (2.0 * f);
      lay->arc_s[m] = 2.0 * std::asin(s < 1.0 ? s : 1.0) / rt.u_dot;
    }
  }
  return Status::kOk;
}

// Anchor the arcs in mean argument of latitude (see the file comment). Writes maneuver, axis
// and u_anchor_rad of plan->arcs[0 .. n) and the manoeuvre index ranges.
Status build_schedule(const Context& cx, const Candidate& cand, Plan* plan) {
  Layout lay;
  Status st = layout_for(cx, cand, &lay);
  if (!ok(st)) return st;
  J2Rates r0{}, rt{};
  st = rates_of(cx.s0, &r0);
  if (!ok(st)) return st;
  st = j2_secular_rates(cand.a_t, ecc(cx.s0), cand.i_t, &rt);
  if (!ok(st)) return st;
  const double gap_s = cx.cfg->min_arc_gap_s;
  const double ud0 = r0.u_dot, udt = rt.u_dot, udf = cx.rates_f.u_dot;
  const double inflate = kGapInflate;
  double anchors[kPlanManeuvers][kPlanMaxArcsPerManeuver];
  // M1: tangential pairs at u = pi/2 + m pi from the earliest start on.
  if (lay.n_arcs[0] > 0) {
    const double u_min =
        cx.s0.u + (cx.cfg->start_delay_s + 0.5 * lay.arc_s[0] * inflate) * ud0;
    const double first = next_anchor(u_min, kHalfPi);
    for (int k = 0; k < lay.n_arcs[0]; ++k) anchors[0][k] = first + kPi * k;
  }
  // M2: normal arcs at the nodes (hybrid: at u = phase2 mod pi) after M1 (oblique: from the
  // earliest start on).
  {
    const double u_min = lay.n_arcs[0] > 0
        ? anchors[0][lay.n_arcs[0] - 1] +
              (0.5 * (lay.arc_s[0] + lay.arc_s[1]) * inflate + gap_s) * udt
        : cx.s0.u + (cx.cfg->start_delay_s + 0.5 * lay.arc_s[1] * inflate) * ud0;
    const double first = next_anchor(u_min, cand.phase2);
    for (int k = 0; k < lay.n_arcs[1]; ++k) anchors[1][k] = first + kPi * k;
  }
  // M4: the last nodes (hybrid: u = phase4 mod pi) whose arcs end end_margin_s before tau.
  {
    const double u_max =
        cand.u_end - (0.5 * lay.arc_s[3] * inflate + cx.cfg->end_margin_s) * udf;
    const double last = prev_anchor(u_max, cand.phase4);
    for (int k = 0; k < lay.n_arcs[3]; ++k) {
      anchors[3][k] = last - kPi * (lay.n_arcs[3] - 1 - k);
    }
  }
  // M3: tangential pairs before M4.
  if (lay.n_arcs[2] > 0) {
    const double u_max =
        anchors[3][0] - (0.5 * (lay.arc_s[2] + lay.arc_s[3]) * inflate + gap_s) * udf;
    const double last = prev_anchor(u_max, kHalfPi);
    for (int k = 0; k < lay.n_arcs[2]; ++k) {
      anchors[2][k] = last - kPi * (lay.n_arcs[2] - 1 - k);
    }
  }
  // The coast between M2 and M3 (oblique: M4) must not be negative.
  const double end2 = anchors[1][lay.n_arcs[1] - 1] + 0.5 * lay.arc_s[1] * inflate * udt;
  const int m3 = lay.n_arcs[2] > 0 ? 2 : 3;
  const double start3 = anchors[m3][0] - (0.5 * lay.arc_s[m3] * inflate + gap_s) * udt;
  if (!(start3 > end2)) return Status::kPlanWindowTooShort;
  int n = 0;
  const double phases[kPlanManeuvers] = {kHalfPi, cand.phase2, kHalfPi, cand.phase4};
  for (int m = 0; m < kPlanManeuvers; ++m) {
    plan->maneuvers[static_cast<std::size_t>(m)].first_arc = n;
    plan->maneuvers[static_cast<std::size_t>(m)].n_arcs = lay.n_arcs[m];
    plan->maneuvers[static_cast<std::size_t>(m)].phase_rad = phases[m];
    for (int k = 0; k < lay.n_arcs[m]; ++k) {
      BurnArc& arc = plan->arcs[static_cast<std::size_t>(n)];
      arc = BurnArc{};
      arc.maneuver = m;
      arc.axis = (m % 2) == 0 ? ArcAxis::kTransverse
                 : cx.oblique   ? ArcAxis::kOblique
                                : ArcAxis::kNormal;
      arc.u_anchor_rad = anchors[m][k];
      arc.quad_half_s = 0.5 * lay.arc_s[m];
      ++n;
    }
  }
  plan->n_arcs = n;
  return Status::kOk;
}

// dv and duration of one arc for the change `want` (energy [J/kg] for a tangential arc,
// inclination [rad] for a normal arc) with the arc's coefficients.
Status size_arc(const Planner::ArcCoeffs& c, const double want, const bool tangential,
                const bool impulsive, const double f, Vec3* dv, double* duration) {
  dv->setZero();
  *duration = 0.0;
  if (tangential) {
    // Root of vbar dv + kappa dv^2 / 2 = want, in the form without cancellation; kappa depends
    // on the duration (tangential_kappa), so three sweeps (the third changes dv by < 1e-12).
    const double vbar = c.primary;
    double kappa = 1.0;
    for (int sweep = 0; sweep < 3; ++sweep) {
      const double disc = vbar * vbar + 2.0 * kappa * want;
      if (!(disc > 0.0)) return Status::kPlanNoConvergence;
      (*dv)(1) = 2.0 * want / (vbar + std::sqrt(disc));
      *duration = impulsive ? 0.0 : std::fabs((*dv)(1)) / f;
      kappa = tangential_kappa(c.rate, *duration);
    }
    return Status::kOk;
  }
  if (impulsive) {
    // Exact plane rotation by delta about r: dv = v_t ((cos delta - 1) T + sin delta N), which
    // keeps the speed (and the energy) unchanged; di = (r cos u / h) v_t sin delta.
    const double sd = want / (c.primary * c.vt);
    if (!(std::fabs(sd) < 1.0)) return Status::kPlanTooManyArcs;
    const double cd = std::sqrt(1.0 - sd * sd);
    (*dv)(1) = c.vt * (cd - 1.0);
    (*dv)(2) = c.vt * sd;
    return Status::kOk;
  }
  // di = c0 sinc(u_dot D / 2) f D = (2 c0 f / u_dot) sin(u_dot D / 2).
  const double sarg = std::fabs(want) * c.rate / (2.0 * f * std::fabs(c.primary));
  if (!(sarg < 1.0)) return Status::kPlanTooManyArcs;
  *duration = 2.0 * std::asin(sarg) / c.rate;
  (*dv)(2) = sign_of(want / c.primary) * f * *duration;
  return Status::kOk;
}

// dv of both arcs of a tangential pair for the pair's energy change `want`. The second arc
// flies half an orbit later (mean u + pi), where v_t = n a (1 + e cos nu) + J2 terms in 2u has
//  - the opposite sign of the e-vector term v1_e of the first arc,
//  - minus n a (de . (cos u1, sin u1)) for the e-vector de = (dex, dey) dv the first arc added
//    (-2 dv for an impulse: the far side of the new ellipse is slower),
//  - minus v da / (2a), da = 2 a^2 v1 dv / mu, for the a it added (vis-viva; -dv),
// so v2 = w0 - g dv with w0 = v1 - 2 v1_e, g = n a (dex cos u1 + dey sin u1) + w0 a v1 / mu,
// and the pair gains dv (v1 + w0) + ((kappa1 + kappa2) / 2 - g) dv^2 = want. The prediction
// comes from the first arc alone, so the sizing does not depend on an earlier pass; what it
// misses (e J2 terms, ~1e-6 of v_t) stays in the model as a small energy error of the pair.
Status size_pair(const Planner::ArcCoeffs& c1, const double want, const double a,
                 const double u1, const bool impulsive, const double f, Vec3* dv,
                 double* duration) {
  dv->setZero();
  *duration = 0.0;
  const double v1 = c1.primary;
  const double w0 = v1 - 2.0 * c1.vt_e;
  const double na = std::sqrt(kMuEarth / a);
  const double g = na * (c1.dex * std::cos(u1) + c1.dey * std::sin(u1)) + w0 * a * v1 / kMuEarth;
  const double lin = v1 + w0;
  double ksum = 2.0;
  for (int sweep = 0; sweep < 3; ++sweep) {
    const double quad = 0.5 * ksum - g;  // coefficient of dv^2
    const double disc = lin * lin + 4.0 * quad * want;
    if (!(disc > 0.0)) return Status::kPlanNoConvergence;
    (*dv)(1) = 2.0 * want / (lin + std::sqrt(disc));
    *duration = impulsive ? 0.0 : std::fabs((*dv)(1)) / f;
    ksum = 2.0 * tangential_kappa(c1.rate, *duration);
  }
  return Status::kOk;
}

// dv and duration of one oblique arc (ArcAxis::kOblique): the tangential component t for the
// energy change `want_energy` [J/kg] and the normal one n for the inclination change `want_i`
// [rad], both at the duration D = hypot(t, n) / f of the whole arc, which sets the normal
// component's sinc(u_dot D / 2) and the tangential one's kappa (size_arc). first_of_pair: the
// arc opens a pair and `want_energy` is the pair's; t then follows size_pair's prediction of
// the second arc (whose v_t also loses n a (de . (cos u1, sin u1)) to the e-vector the normal
// component adds, dex q, dey q), so that both arcs carry the same t and their tangential
// e-vector changes cancel. The fixed point contracts by ~(u_dot D)^2 / 12 a sweep (2.3e-2 at
// the 15 deg half-arc): kObliqueSweeps reach 1e-13.
constexpr int kObliqueSweeps = 8;

Status size_oblique(const Planner::ArcCoeffs& c, const double want_energy, const double want_i,
                    const double a, const double u1, const bool first_of_pair, const double f,
                    Vec3* dv, double* duration) {
  dv->setZero();
  *duration = 0.0;
  const double v1 = c.vt;
  const double w0 = v1 - 2.0 * c.vt_e;
  const double na = std::sqrt(kMuEarth / a);
  const double g =
      na * (c.t_dex * std::cos(u1) + c.t_dey * std::sin(u1)) + w0 * a * v1 / kMuEarth;
  const double h_per_q = na * (c.dex * std::cos(u1) + c.dey * std::sin(u1));
  if (!(std::fabs(c.primary) > 0.0)) return Status::kPlanNoConvergence;
  double t = 0.0, n = 0.0, d = 0.0;
  for (int sweep = 0; sweep < kObliqueSweeps; ++sweep) {
    const double kappa = tangential_kappa(c.rate, d);
    const double shape = sinc(0.5 * c.rate * d);
    n = want_i / (c.primary * shape);
    if (first_of_pair) {
      const double lin = v1 + w0 - h_per_q * shape * n;
      const double quad = kappa - g;
      const double disc = lin * lin + 4.0 * quad * want_energy;
      if (!(disc > 0.0)) return Status::kPlanNoConvergence;
      t = 2.0 * want_energy / (lin + std::sqrt(disc));
    } else {
      const double disc = v1 * v1 + 2.0 * kappa * want_energy;
      if (!(disc > 0.0)) return Status::kPlanNoConvergence;
      t = 2.0 * want_energy / (v1 + std::sqrt(disc));
    }
    d = std::hypot(t, n) / f;
    // The normal component's change saturates at (2 c0 f / u_dot) when u_dot D = pi.
    if (!(c.rate * d < kPi)) return Status::kPlanTooManyArcs;
  }
  (*dv)(1) = t;
  (*dv)(2) = n;
  *duration = d;
  return Status::kOk;
}

// Inner model: carry the coefficients to the mean a the trajectory now has at the arc (Newton
// moves a by metres to kilometres): speeds scale as a^-1/2, the per-dv rates (r/h ~ 1/v) as
// a^1/2, the mean motion as a^-3/2 (vis-viva, Kepler's third law). Normal arcs also to its
// inclination i: the RAAN row of the N column is r sin u / (h sin i), the e-vector and u rows
// are proportional to r sin u cot i / h (gve.cpp). Off the nodes (hybrid) the u jump is
// -cos i dRAAN, and without this scaling a 1e-5 rad change of i_t left a 1e-7 rad defect
// between the inner and the full model (a second pass) for 1 deg of RAAN in 30 days.
Planner::ArcCoeffs scaled(const Planner::ArcCoeffs& c, const double a, const double i,
                          const ArcAxis axis) {
  if (!(c.a_ref > 0.0)) return c;
  const double q = std::sqrt(a / c.a_ref);
  Planner::ArcCoeffs o = c;
  if (axis != ArcAxis::kTransverse && c.i_ref > 0.0 && i != c.i_ref) {
    const double s_ref = std::sin(c.i_ref), s_now = std::sin(i);
    const double c_ref = std::cos(c.i_ref);
    o.draan = c.draan * (s_ref / s_now);
    // At i = 90 deg exactly the cot i rows vanish and carry no ratio; the full model's next
    // pass then absorbs their (tiny) change.
    if (std::fabs(c_ref) > 1e-9) {
      const double q_cot = (std::cos(i) * s_ref) / (s_now * c_ref);
      o.dex = c.dex * q_cot;
      o.dey = c.dey * q_cot;
      o.du = c.du * q_cot;
    }
  }
  o.dex *= q;
  o.dey *= q;
  o.du *= q;
  o.draan *= q;
  o.i_ref = i;
  o.vt = c.vt / q;
  o.vt_e = c.vt_e / q;
  o.rate = c.rate / (q * q * q);
  o.t_dex = c.t_dex * q;
  o.t_dey = c.t_dey * q;
  o.t_du = c.t_du * q;
  o.primary = c.primary * q;
  o.a_ref = a;
  return o;
}

// Fly the schedule through the model for the transfer (a_t, i_t). full: quadrature jumps (and
// refreshed coefficients); else: jumps linear in dv with the stored coefficients. Fills the
// arcs (times, durations, dv, mass, waypoints) and returns the residuals at tau.
// check: enforce the timing rules (arcs apart by min_arc_gap_s, the last one ending
// end_margin_s before tau). Off while Newton explores (a guess ends the burns at the wrong
// time); on for the evaluation that is accepted.
Status simulate(const Context& cx, const double a_t, const double i_t, const Goal& goal,
                const bool full, Plan* plan, Planner::ArcCoeffs* co, double res[2],
                State* final_state, const bool check = false) {
  Targets tg;
  tg.energy_t = energy_from_drift_a(a_t, ecc(cx.s0), i_t);
  tg.i_t = i_t;
  tg.energy_f = cx.f0.energy;
  tg.i_f = cx.f0.i;
  State s = cx.s0;
  s.mass = cx.cfg->mass_kg;
  const double gap_s = cx.cfg->min_arc_gap_s;
  double prev_end = cx.cfg->start_delay_s - gap_s;
  double pair_energy = 0.0;  // energy the current pair must reach [J/kg]
  const double ve = cx.cfg->isp_s * kG0;  // effective exhaust speed [m/s]
  if (full) {
    for (ManeuverSummary& man : plan->maneuvers) man.raan_jump_rad = 0.0;
  }
  // Kozai rates of the current a, e, i: evaluated once after each jump, and used for the coast
  // to the next arc, its quadrature nodes and the waypoint.
  J2Rates r{};
  Status st = rates_of(s, &r);
  if (!ok(st)) return st;
  for (int k = 0; k < plan->n_arcs; ++k) {
    BurnArc& arc = plan->arcs[static_cast<std::size_t>(k)];
    Planner::ArcCoeffs& c = co[k];
    const ManeuverSummary& man = plan->maneuvers[static_cast<std::size_t>(arc.maneuver)];
    const int remaining = man.first_arc + man.n_arcs - k;
    // Time of the arc centre: where the secular motion reaches the anchor.
    if (!(arc.u_anchor_rad > s.u)) return Status::kPlanWindowTooShort;
    coast_with(&s, s.t + (arc.u_anchor_rad - s.u) / r.u_dot, r);
    const double f = accel_of(cx, s.mass);
    // Size the arc for its share of the manoeuvre's remaining change (the share absorbs what
    // earlier arcs of the manoeuvre missed). The full model first evaluates the arc's
    // coefficients on the current trajectory, so the share is met exactly.
    const bool tangential = arc.axis == ArcAxis::kTransverse;
    const bool oblique = arc.axis == ArcAxis::kOblique;
    const double want = tangential
        ? ((arc.maneuver == 0 ? tg.energy_t : tg.energy_f) - s.energy) / remaining
        : ((arc.maneuver == 1 ? tg.i_t : tg.i_f) - s.i) / remaining;
    Planner::ArcCoeffs cc;
    if (full) {
      st = eval_coeffs(s, r, arc, cx.impulsive, &c);
      if (!ok(st)) return st;
      cc = c;
    } else {
      cc = scaled(c, s.a, s.i, arc.axis);
      if (tangential) cc.primary = cc.vt;  // a speed for T arcs, not a per-dv rate
    }
    Vec3 dv = Vec3::Zero();
    double duration = 0.0;
    const bool first_of_pair = (tangential || oblique) && ((k - man.first_arc) % 2) == 0;
    if (oblique) {
      // The energy share of the phasing change this manoeuvre carries (M1's in M2, M3's in M4).
      const double energy_goal = arc.maneuver == 1 ? tg.energy_t : tg.energy_f;
      const double want_e = first_of_pair ? 2.0 * (energy_goal - s.energy) / remaining
                                          : pair_energy - s.energy;
      st = size_oblique(cc, want_e, want, s.a, arc.u_anchor_rad, first_of_pair, f, &dv,
                        &duration);
      if (!ok(st)) return st;
      if (first_of_pair) pair_energy = s.energy + want_e;
    } else if (tangential && !first_of_pair) {
      // Second arc of a pair: it closes the pair's energy share with its own coefficients.
      // The first arc was sized so that both need the same dv; the prediction error (O(dv^2/v)
      // and e J2 terms, < 1e-5 of dv) is all the asymmetry left, so the pair's e-vector
      // changes cancel and its energy does not depend on the model's e-vector, which by the
      // end of a window differs from a J3 frozen orbit's by ~e (v_t = n a (1 + e cos nu) takes
      // opposite e-terms half an orbit apart; equal-energy arcs would leave ~1e-6 of e per
      // pair at the end of the default scenario).
      st = size_arc(cc, pair_energy - s.energy, true, cx.impulsive, f, &dv, &duration);
      if (!ok(st)) return st;
    } else if (first_of_pair) {
      st = size_pair(cc, 2.0 * want, s.a, arc.u_anchor_rad, cx.impulsive, f, &dv, &duration);
      if (!ok(st)) return st;
      pair_energy = s.energy + 2.0 * want;
    } else {
      st = size_arc(cc, want, tangential, cx.impulsive, f, &dv, &duration);
      if (!ok(st)) return st;
    }
    Vec6 dx = Vec6::Zero();
    double de = 0.0;
    jump_of(cc, arc.axis, cx.impulsive, dv, duration, &dx, &de);
    const double t_start = s.t - 0.5 * duration;
    if (check && t_start < prev_end + gap_s) return Status::kPlanWindowTooShort;
    prev_end = t_start + duration;
    if (full) {
      arc.t_center_s = s.t;
      arc.t_start_s = t_start;
      arc.duration_s = duration;
      arc.dv_rtn_mps = dv;
      arc.accel_mps2 = cx.impulsive ? 0.0 : f;
      arc.mass_kg = s.mass;
      plan->maneuvers[static_cast<std::size_t>(arc.maneuver)].raan_jump_rad += dx(4);
    }
    st = apply_jump(&s, dx, de);
    if (!ok(st)) return st;
    st = rates_of(s, &r);
    if (!ok(st)) return st;
    s.mass *= std::exp(-dv.norm() / ve);  // rocket equation (Tsiolkovsky)
    if (full) {
      State w = s;
      coast_with(&w, t_start + duration, r);
      arc.waypoint = to_mean(w);
    }
  }
  if (check && prev_end > cx.tau - cx.cfg->end_margin_s) return Status::kPlanWindowTooShort;
  coast_with(&s, cx.tau, r);
  res[0] = s.raan - goal.raan_end;
  res[1] = s.u - goal.u_end;
  if (final_state != nullptr) *final_state = s;
  return Status::kOk;
}

double res_norm(const double r[2]) { return std::fmax(std::fabs(r[0]), std::fabs(r[1])); }

// Newton on the inner model, as a chord method: the forward-difference Jacobian is kept while
// each step contracts the residual at least 4-fold, and refreshed otherwise.
struct Jacobian {
  double j00{0.0}, j01{0.0}, j10{0.0}, j11{0.0};
  bool valid{false};
};

Status newton(const Context& cx, const Goal& goal, Plan* plan, Planner::ArcCoeffs* co,
              double* a_t, double* i_t, Jacobian* jac, int* iterations) {
  double x0 = *a_t, x1 = *i_t;
  double prev = 0.0;
  // The unwrapped u reaches ~8000 rad after 90 days, where one ulp is 1.8e-12 rad: the
  // tolerance is kPlanNewtonTol or 8 ulp of the goal, whichever is larger.
  const double tol = std::fmax(kPlanNewtonTol,
                               8.0 * std::numeric_limits<double>::epsilon() *
                                   std::fmax(std::fabs(goal.u_end), std::fabs(goal.raan_end)));
  for (int it = 0; it < kPlanMaxNewtonIter; ++it) {
    double r[2];
    Status st = simulate(cx, x0, x1, goal, false, plan, co, r, nullptr);
    if (!ok(st)) return st;
    const double norm = res_norm(r);
    if (norm < tol) {
      *a_t = x0;
      *i_t = x1;
      return Status::kOk;
    }
    if (it > 0 && norm > 0.25 * prev) jac->valid = false;
    prev = norm;
    ++*iterations;
    if (!jac->valid) {
      double ra[2], ri[2];
      st = simulate(cx, x0 + kFdStepA, x1, goal, false, plan, co, ra, nullptr);
      if (!ok(st)) return st;
      st = simulate(cx, x0, x1 + kFdStepI, goal, false, plan, co, ri, nullptr);
      if (!ok(st)) return st;
      jac->j00 = (ra[0] - r[0]) / kFdStepA;
      jac->j10 = (ra[1] - r[1]) / kFdStepA;
      jac->j01 = (ri[0] - r[0]) / kFdStepI;
      jac->j11 = (ri[1] - r[1]) / kFdStepI;
      jac->valid = true;
    }
    const double det = jac->j00 * jac->j11 - jac->j01 * jac->j10;
    if (!(std::fabs(det) > 0.0) || !std::isfinite(det)) return Status::kPlanNoConvergence;
    double da = -(jac->j11 * r[0] - jac->j01 * r[1]) / det;
    double di = -(-jac->j10 * r[0] + jac->j00 * r[1]) / det;
    da = std::fmax(-kMaxStepA, std::fmin(kMaxStepA, da));
    di = std::fmax(-kMaxStepI, std::fmin(kMaxStepI, di));
    x0 += da;
    x1 += di;
    if (!(x1 > 0.0 && x1 < kPi)) return Status::kPlanNoConvergence;
  }
  return Status::kPlanNoConvergence;
}

// The closed-form stage's result: the cheapest feasible candidate of each sequence over the
// revolution choices j.
struct Choice {
  Candidate pure{};
  Candidate hybrid{};
  bool has_pure{false};
  bool has_hybrid{false};
  Status pure_status{Status::kOk};  // why no pure candidate is feasible (when !has_pure)
  // The hybrid is flown only when its eq. 8 estimate is strictly lower.
  bool hybrid_first() const {
    return has_hybrid && (!has_pure || hybrid.dv_estimate < pure.dv_estimate);
  }
};

constexpr int kRevCandidates = 2 * kPlanRevSearch + 1;

// The cheapest feasible closed-form candidate of one sequence (the splits: 0 for the pure one).
// The candidates are evaluated in increasing linear_cost `lin` (NaN: skip), and the screening
// stops at the first one whose linear cost exceeds the best closed-form estimate found by
// kPlanScreenMargin: the linear model is within 5 % of the closed form (measured on the default
// scenario, 7-60 days, all j), so no skipped candidate could have been cheaper. Without a
// feasible candidate all are evaluated; status[] holds each evaluated one's status.
void screen(const Context& cx, const int j0, const double lin[kRevCandidates],
            const double split[kRevCandidates], Candidate* best, bool* found,
            Status status[kRevCandidates]) {
  bool done[kRevCandidates] = {};
  for (int n = 0; n < kRevCandidates; ++n) {
    int pick = -1;
    for (int k = 0; k < kRevCandidates; ++k) {
      if (!done[k] && std::isfinite(lin[k]) && (pick < 0 || lin[k] < lin[pick])) pick = k;
    }
    if (pick < 0) break;
    if (*found && lin[pick] > best->dv_estimate * (1.0 + kPlanScreenMargin)) break;
    done[pick] = true;
    Candidate c = closed_form(cx, j0 + pick - kPlanRevSearch, split[pick]);
    Layout lay;
    if (ok(c.status)) c.status = layout_for(cx, c, &lay);
    status[pick] = c.status;
    if (ok(c.status) && (!*found || c.dv_estimate < best->dv_estimate)) {
      *best = c;
      *found = true;
    }
  }
}

// Closed-form stage over the revolution choices j: the pure sequence (split 0) and, with
// PlaneChange::kCheapest, the hybrid with best_split's share for the same j. A candidate is
// feasible when its closed form and layout are. pure_status is the status of the pure
// candidate of the smallest phase gap (j0) when no pure candidate is feasible: the paper's
// sequence names the cause of an infeasible request.
Status best_candidates(const Context& cx, Choice* ch) {
  *ch = Choice{};
  // j0: the candidate whose phase gap u_f - u_0 + 2 pi j lies in (-pi, pi].
  const double gap = cx.f0.u - cx.s0.u;
  const int j0 = -static_cast<int>(std::round(gap / kTwoPi));
  const bool try_hybrid = cx.cfg->plane_change == PlaneChange::kCheapest;
  double lin_pure[kRevCandidates], lin_hybrid[kRevCandidates];
  double zero[kRevCandidates], split[kRevCandidates];
  for (int k = 0; k < kRevCandidates; ++k) {
    const double du = gap + kTwoPi * (j0 + k - kPlanRevSearch);
    zero[k] = 0.0;
    lin_pure[k] = linear_cost(cx, du, 0.0);
    split[k] = try_hybrid ? best_split(cx, du) : 0.0;
    lin_hybrid[k] = split[k] != 0.0 ? linear_cost(cx, du, split[k]) : kNaN;
  }
  Status status[kRevCandidates];
  for (Status& st : status) st = Status::kOk;
  screen(cx, j0, lin_pure, zero, &ch->pure, &ch->has_pure, status);
  ch->pure_status = ch->has_pure ? Status::kOk : status[kPlanRevSearch];
  if (try_hybrid) {
    Status hybrid_status[kRevCandidates];
    screen(cx, j0, lin_hybrid, split, &ch->hybrid, &ch->has_hybrid, hybrid_status);
  }
  return ch->has_pure || ch->has_hybrid ? Status::kOk : ch->pure_status;
}

// The candidate the closed-form stage would fly.
Status best_candidate(const Context& cx, Candidate* best) {
  Choice ch;
  const Status st = best_candidates(cx, &ch);
  if (!ok(st)) return st;
  *best = ch.hybrid_first() ? ch.hybrid : ch.pure;
  return Status::kOk;
}

// Is a window feasible in the closed-form stage (candidate + schedule)?
Status closed_form_feasible(Context cx, const double tau, Plan* scratch) {
  cx.tau = tau;
  Candidate c;
  const Status st = best_candidate(cx, &c);
  if (!ok(st)) return st;
  return build_schedule(cx, c, scratch);
}

bool window_status(const Status s) {
  return s == Status::kPlanNoTransferInclination || s == Status::kPlanPerigeeTooLow ||
         s == Status::kPlanWindowTooShort || s == Status::kPlanTooManyArcs;
}

State state_from(const MeanElements& d, const double energy) {
  State s;
  s.a = d.a;
  s.ex = d.ex;
  s.ey = d.ey;
  s.i = d.i;
  s.raan = d.raan;
  s.u = d.u;
  s.energy = energy;
  return s;
}

// Validated drift-consistent states of a request.
struct Prepared {
  MeanElements d0{};
  MeanElements df{};
  double e0{0.0};
  double ef{0.0};
};

Status prepare(const PlanRequest& req, const PlannerConfig& cfg, Context* cx, Prepared* pp) {
  if (!std::isfinite(req.window_s)) return Status::kPlanBadWindow;
  if (!(req.window_s > 0.0 && req.window_s <= kPlanMaxWindowS)) return Status::kPlanBadWindow;
  // The phasing search counts revolutions of the u gap in an int; a larger angle would overflow
  // it (undefined behaviour, found by the HIL packet fuzzer, docs/hil.md). NaN/Inf are left to
  // plan_drift_elements (kNonFinite).
  for (const double angle : {req.initial.u, req.initial.raan, req.target.u, req.target.raan}) {
    if (std::isfinite(angle) && std::fabs(angle) > kPlanMaxAngleRad) return Status::kPlanBadAngle;
  }
  Status st = plan_drift_elements(req.initial, cfg.energy_degree, &pp->d0, &pp->e0);
  if (!ok(st)) return st;
  st = plan_drift_elements(req.target, cfg.energy_degree, &pp->df, &pp->ef);
  if (!ok(st)) return st;
  cx->cfg = &cfg;
  cx->s0 = state_from(pp->d0, pp->e0);
  cx->f0 = state_from(pp->df, pp->ef);
  cx->tau = req.window_s;
  cx->d_raan = wrap_pi(pp->df.raan - pp->d0.raan);
  // NaN: no hint; anything else must be an admissible arc phase.
  if (!std::isnan(req.hybrid_phase_hint_rad) &&
      !(std::fabs(req.hybrid_phase_hint_rad) <= kPlanMaxSplitPhase)) {
    return Status::kPlanBadAngle;
  }
  cx->phase_hint = req.hybrid_phase_hint_rad;
  cx->impulsive = cfg.mode == ThrustMode::kImpulsive;
  cx->oblique = cfg.oblique_arcs;
  st = rates_of(cx->f0, &cx->rates_f);
  if (!ok(st)) return st;
  // Kozai partials at the target (derived from j2_secular.hpp's rates; the i-dependence of
  // nbar is O(J2^2) and left out): d/da of n (R/p)^2 is -7/2 of it per a, of n is -3/2;
  // d(raan_dot)/di = 3/2 nbar J2 (R/p)^2 sin i; the u-rate's i-partial is eq. 7's coefficient.
  const State& f = cx->f0;
  const double e_f = ecc(f);
  const double n_f = std::sqrt(kMuEarth / (f.a * f.a * f.a));
  const double p_f = f.a * (1.0 - e_f * e_f);
  const double eta_f = std::sqrt(1.0 - e_f * e_f);
  const double kf = kJ2 * (kREarth / p_f) * (kREarth / p_f);
  const double sf = std::sin(f.i), cf = std::cos(f.i);
  cx->u_da_j2 = -3.5 * (cx->rates_f.u_dot - n_f) / f.a;
  cx->u_da = cx->u_da_j2 - 1.5 * n_f / f.a;
  cx->u_di = 0.75 * n_f * kf * (-6.0 * eta_f - 10.0) * sf * cf;
  cx->raan_da = -3.5 * cx->rates_f.raan_dot / f.a;
  cx->raan_di = 1.5 * cx->rates_f.mean_motion * kf * sf;
  cx->sin_f = sf;
  cx->cos_f = cf;
  cx->v_f = std::sqrt(kMuEarth / f.a);
  cx->lin_det = cx->raan_da * cx->u_di - cx->raan_di * cx->u_da;
  return Status::kOk;
}

// Direct baseline on a prepared context.
Status baseline(const Context& cx, BaselinePlan* out) {
  const State& s0 = cx.s0;
  const State& f = cx.f0;
  // Unit orbit normals h = R3(-raan) R1(-i) z = (sin i sin raan, -sin i cos raan, cos i)
  // (the rotation of Vallado 4th ed. Algorithm 10, applied to the perifocal z axis).
  const Vec3 h0(std::sin(s0.i) * std::sin(s0.raan), -std::sin(s0.i) * std::cos(s0.raan),
                std::cos(s0.i));
  const Vec3 hf(std::sin(f.i) * std::sin(f.raan), -std::sin(f.i) * std::cos(f.raan),
                std::cos(f.i));
  const double c = std::fmax(-1.0, std::fmin(1.0, h0.dot(hf)));
  const double theta = std::acos(c);
  out->plane_angle_rad = theta;
  // Line of intersection; its argument of latitude on the initial orbit.
  const Vec3 node0(std::cos(s0.raan), std::sin(s0.raan), 0.0);
  const Vec3 l = h0.cross(hf);
  out->u_burn_rad = l.norm() > 0.0 ? wrap_two_pi(std::atan2(l.dot(h0.cross(node0)),
                                                            l.dot(node0)))
                                   : 0.0;
  const double v0 = std::sqrt(kMuEarth / s0.a);
  // Impulsive plane change of a circular orbit by theta: dv = 2 v sin(theta / 2)
  // (Vallado 4th ed. §6.5, the inclination-only change with zero flight-path angle).
  double dv_plane = 2.0 * v0 * std::sin(0.5 * theta);
  J2Rates r0{};
  Status st = rates_of(s0, &r0);
  if (!ok(st)) return st;
  if (!cx.impulsive && dv_plane > 0.0) {
    // Same arc split as the J2 plan's normal arcs: n arcs of half-width phi cost phi/sin(phi).
    const double accel = accel_of(cx, cx.cfg->mass_kg);
    const double rate = r0.u_dot;
    const auto count = [&](const double h) { return normal_arcs(dv_plane, accel, rate, h); };
    const double na = count(split_half_angle(cx, count));
    const double s = std::fmin(1.0, dv_plane / na * r0.u_dot / (2.0 * accel));
    dv_plane /= sinc(std::asin(s));
  }
  out->plane_change_dv_mps = dv_plane;
  // Phasing: after the plane change the spacecraft flies at i_f; find a_ph with
  // (u_dot(a_ph, i_f) - u_dot_f) tau = phase gap (1-D Newton on the Kozai rate), best j.
  const double e0 = ecc(s0);
  const double gap = f.u - s0.u;
  const int j0 = -static_cast<int>(std::round(gap / kTwoPi));
  bool found = false;
  for (int dj = -kPlanRevSearch; dj <= kPlanRevSearch; ++dj) {
    const int j = j0 + dj;
    const double du = gap + kTwoPi * j;
    const double udot_req = cx.rates_f.u_dot + du / cx.tau;
    double a = f.a;
    bool good = true;
    for (int it = 0; it < kPlanEnergyIter && good; ++it) {
      J2Rates r{};
      if (!ok(j2_secular_rates(a, e0, f.i, &r))) {
        good = false;
        break;
      }
      // d(u_dot)/da ~ -3/2 u_dot / a (Keplerian part dominates; the J2 part's 7/2 makes the
      // iteration contract ~1e-3-fold, so 3-4 steps reach the micrometre).
      const double step = (r.u_dot - udot_req) / (-1.5 * r.u_dot / a);
      a -= step;
      if (!(a > kREarth)) good = false;
      if (std::fabs(step) < kPlanGuessTolA * 1e-3) break;
    }
    if (!good || a * (1.0 - e0) - kREarth < cx.cfg->min_perigee_altitude_m) continue;
    const double e_ph = energy_from_drift_a(a, e0, f.i);
    const double v_ph = std::sqrt(kMuEarth / a);
    const double dv = std::fabs(e_ph - s0.energy) / v0 + std::fabs(f.energy - e_ph) / v_ph;
    if (!found || dv < out->phasing_dv_mps) {
      found = true;
      out->phasing_dv_mps = dv;
      out->phasing_a_m = a;
      out->k = static_cast<int>(std::floor((du + cx.rates_f.u_dot * cx.tau) / kTwoPi));
    }
  }
  if (!found) return Status::kPlanPerigeeTooLow;
  out->total_dv_mps = out->plane_change_dv_mps + out->phasing_dv_mps;
  return Status::kOk;
}

// Summaries, totals and residuals of a solved plan from its final full-model state.
void finish(const Context& cx, const Goal& goal, const State& fin, Plan* plan) {
  double total = 0.0;
  for (int m = 0; m < kPlanManeuvers; ++m) {
    ManeuverSummary& man = plan->maneuvers[static_cast<std::size_t>(m)];
    man.burn_time_s = 0.0;
    man.dv_mps = 0.0;
    for (int k = man.first_arc; k < man.first_arc + man.n_arcs; ++k) {
      const BurnArc& arc = plan->arcs[static_cast<std::size_t>(k)];
      man.burn_time_s += arc.duration_s;
      man.dv_mps += arc.dv_rtn_mps.norm();
    }
    // Oblique plans: M1 and M3 have no arcs of their own; their span, waypoint and phase are
    // those of the manoeuvre that flies them (M2, M4). build_schedule gives every M2 and M4 at
    // least one arc, so a host always has one.
    const ManeuverSummary& host =
        man.n_arcs > 0 || m + 1 >= kPlanManeuvers ? man
                                                  : plan->maneuvers[static_cast<std::size_t>(m + 1)];
    if (host.n_arcs == 0) {
      man.t_start_s = man.t_end_s = 0.0;
      man.waypoint = MeanElements{};
      continue;
    }
    if (man.n_arcs == 0) man.phase_rad = host.phase_rad;
    const BurnArc& first = plan->arcs[static_cast<std::size_t>(host.first_arc)];
    const BurnArc& last =
        plan->arcs[static_cast<std::size_t>(host.first_arc + host.n_arcs - 1)];
    man.t_start_s = first.t_start_s;
    man.t_end_s = last.t_start_s + last.duration_s;
    man.waypoint = last.waypoint;
    total += man.dv_mps;
  }
  plan->total_dv_mps = total;
  plan->final_mass_kg = fin.mass;
  plan->residuals.raan_rad = fin.raan - goal.raan_end;
  plan->residuals.u_rad = fin.u - goal.u_end;
  State tgt = cx.f0;
  (void)coast(&tgt, cx.tau);
  plan->residuals.a_m = fin.a - tgt.a;
  plan->residuals.i_rad = fin.i - tgt.i;
  plan->residuals.ex = fin.ex - tgt.ex;
  plan->residuals.ey = fin.ey - tgt.ey;
}

}  // namespace

Status plan_direct_baseline(const PlanRequest& req, const PlannerConfig& cfg,
                            BaselinePlan* const out) {
  Planner p;
  Status st = p.init(cfg);
  if (!ok(st)) return st;
  Context cx;
  Prepared pp;
  st = prepare(req, p.config(), &cx, &pp);
  if (!ok(st)) return st;
  return baseline(cx, out);
}

namespace {

// The J2 solve of one closed-form candidate: schedule, Newton passes, and the plan summary.
// On failure out->n_arcs is 0 and out's other fields are scratch.
Status solve_candidate(const Context& cx, const Candidate& cand, Planner::ArcCoeffs* coeffs,
                       Plan* out) {
  out->n_arcs = 0;
  out->residuals = PlanResiduals{};
  Status st = build_schedule(cx, cand, out);
  if (!ok(st)) {
    out->n_arcs = 0;
    return st;
  }
  Goal goal;
  goal.raan_end = cx.s0.raan + cx.d_raan + cx.rates_f.raan_dot * cx.tau;
  goal.u_end = cand.u_end;
  goal.raan_rate_f = cx.rates_f.raan_dot;
  goal.u_rate_f = cx.rates_f.u_dot;
  out->transfer.guess_a_m = cand.a_t;
  out->transfer.guess_i_rad = cand.i_t;
  out->transfer.k = cand.k;
  out->transfer.hybrid = cand.split != 0.0;
  out->transfer.split_raan_rad = cand.split;

  double a_t = cand.a_t, i_t = cand.i_t;
  int iterations = 0, passes = 0;
  State fin{};
  bool converged = false;
  for (int attempt = 0; attempt < kPlanMaxScheduleTries && !converged; ++attempt) {
    // Seed the inner model's coefficients with one full evaluation at the current transfer
    // orbit (its residual is not used; it evaluates every arc's coefficients before use).
    double r_seed[2];
    st = simulate(cx, a_t, i_t, goal, true, out, coeffs, r_seed, nullptr);
    if (!ok(st)) break;
    // The tangential arcs' quadrature nodes stay at these half-durations for the rest of the
    // solve (within ~1e-3 of the final ones), so the full model depends on (a_t, i_t) alone
    // and the passes converge at the inner model's accuracy.
    for (int k = 0; k < out->n_arcs; ++k) {
      BurnArc& arc = out->arcs[static_cast<std::size_t>(k)];
      arc.quad_half_s = 0.5 * arc.duration_s;
    }
    Jacobian jac;
    for (int pass = 0; pass < kPlanMaxPasses; ++pass) {
      ++passes;
      // Inner Newton with the coefficients of the last full evaluation.
      st = newton(cx, goal, out, coeffs, &a_t, &i_t, &jac, &iterations);
      if (!ok(st)) break;
      // Full model at the solution: coefficients re-evaluated on its own trajectory, and the
      // timing rules enforced.
      double r_full[2];
      st = simulate(cx, a_t, i_t, goal, true, out, coeffs, r_full, &fin, true);
      if (!ok(st)) break;
      if (res_norm(r_full) < kPlanClosureTol) {
        converged = true;
        break;
      }
    }
    if (converged) break;
    if (st == Status::kPlanWindowTooShort || st == Status::kPlanTooManyArcs) {
      // Re-anchor around the current transfer orbit (its durations) and try again.
      Candidate c2 = cand;
      c2.a_t = a_t;
      c2.i_t = i_t;
      const Status sb = build_schedule(cx, c2, out);
      if (!ok(sb)) {
        st = sb;
        break;
      }
      continue;
    }
    if (ok(st)) st = Status::kPlanNoConvergence;
    break;
  }
  out->residuals.newton_iterations = iterations;
  out->residuals.passes = passes;
  if (!converged) {
    out->n_arcs = 0;
    return ok(st) ? Status::kPlanNoConvergence : st;
  }
  if (a_t * (1.0 - ecc(cx.s0)) - kREarth < cx.cfg->min_perigee_altitude_m) {
    out->n_arcs = 0;
    return Status::kPlanPerigeeTooLow;
  }
  J2Rates rt{};
  st = j2_secular_rates(a_t, ecc(cx.s0), i_t, &rt);
  if (!ok(st)) {
    out->n_arcs = 0;
    return st;
  }
  out->transfer.a_m = a_t;
  out->transfer.i_rad = i_t;
  out->transfer.raan_rate_radps = rt.raan_dot;
  out->transfer.u_rate_radps = rt.u_dot;
  finish(cx, goal, fin, out);
  return Status::kOk;
}

// The J2 solve on a prepared context: the closed-form stage, then the cheaper sequence; if its
// solve fails, the other one. When both fail the pure sequence's status is returned.
Status solve(const Context& cx, Planner::ArcCoeffs* coeffs, Plan* out) {
  out->n_arcs = 0;
  out->residuals = PlanResiduals{};
  Choice ch;
  Status st = best_candidates(cx, &ch);
  if (!ok(st)) return st;
  bool hybrid_first = ch.hybrid_first();
  if (std::isfinite(cx.phase_hint) && ch.has_hybrid && cx.phase_hint != 0.0) {
    // A re-plan continues the old plan's plane change (PlanRequest::hybrid_phase_hint_rad):
    // M4 at the old phase, M2 at the same |psi| with split_phases' sign convention
    // (phase_m = sign(di_m) psi). The closed form's a_t, i_t stay as Newton's first guess.
    Candidate& h = ch.hybrid;
    const double di2 = h.i_t - cx.s0.i, di4 = cx.f0.i - h.i_t;
    const double psi = di4 == 0.0 ? cx.phase_hint : sign_of(di4) * cx.phase_hint;
    h.phase4 = di4 == 0.0 ? 0.0 : sign_of(di4) * psi;
    h.phase2 = di2 == 0.0 ? 0.0 : sign_of(di2) * psi;
    hybrid_first = true;
  }
  st = solve_candidate(cx, hybrid_first ? ch.hybrid : ch.pure, coeffs, out);
  if (!ok(st) && hybrid_first && ch.has_pure) {
    st = solve_candidate(cx, ch.pure, coeffs, out);
  } else if (!ok(st) && !hybrid_first && ch.has_hybrid) {
    const Status sh = solve_candidate(cx, ch.hybrid, coeffs, out);
    if (ok(sh)) st = sh;
  } else if (!ok(st) && !ch.has_pure) {
    st = ch.pure_status;  // the paper's sequence names the cause
  }
  out->transfer.pure_estimate_mps = ch.has_pure ? ch.pure.dv_estimate : kNaN;
  out->transfer.hybrid_estimate_mps = ch.has_hybrid ? ch.hybrid.dv_estimate : kNaN;
  return st;
}

// Does the config leave room above its preferred width? (Impulsive arcs have none.)
bool has_wider_steps(const Context& cx) {
  return !cx.impulsive && cx.cfg->arc_half_angle_rad < cx.cfg->max_arc_half_angle_rad;
}

// solve() at the preferred width, then at each wider step until one plans (at most
// kPlanWidenSteps retries). Wider arcs take fewer orbits per manoeuvre, so they fit windows
// the narrower ones do not, and move the closed form's candidates with the burns' durations.
// cx->width_step is left at the step that planned; when none does, the preferred width's
// status is returned, so a request that no width plans fails as it did without the ladder.
Status solve_widening(Context* cx, Planner::ArcCoeffs* coeffs, Plan* out) {
  const Status first = solve(*cx, coeffs, out);
  if (ok(first) || !has_wider_steps(*cx)) return first;
  for (int k = 1; k <= kPlanWidenSteps; ++k) {
    cx->width_step = k;
    if (ok(solve(*cx, coeffs, out))) return Status::kOk;
  }
  return first;
}

// Is a window feasible? The closed-form stage first (cheap), then the full solve.
bool window_feasible(Context cx, const double tau, Planner::ArcCoeffs* coeffs, Plan* scratch) {
  cx.tau = tau;
  if (!ok(closed_form_feasible(cx, tau, scratch))) return false;
  return ok(solve(cx, coeffs, scratch));
}

// Shortest window > tau for which the planner succeeds: doubling (kPlanWindowDoublings), then
// bisection (kPlanWindowBisections) to kWindowRelTol. NaN when no window up to 4096 tau works.
double shortest_window(const Context& cx, Planner::ArcCoeffs* coeffs, Plan* scratch) {
  double lo = cx.tau, hi = cx.tau;
  bool found = false;
  for (int d = 0; d < kPlanWindowDoublings; ++d) {
    hi *= 2.0;
    if (window_feasible(cx, hi, coeffs, scratch)) {
      found = true;
      break;
    }
    lo = hi;
  }
  if (!found) return kNaN;
  for (int b = 0; b < kPlanWindowBisections && (hi - lo) > kWindowRelTol * hi; ++b) {
    const double mid = 0.5 * (lo + hi);
    if (window_feasible(cx, mid, coeffs, scratch)) {
      hi = mid;
    } else {
      lo = mid;
    }
  }
  return hi;
}

}  // namespace

Status Planner::plan(const PlanRequest& req, Plan* const out) {
  if (!initialised_) return Status::kPlanBadConfig;
  out->mode = cfg_.mode;
  out->window_s = req.window_s;
  out->n_arcs = 0;
  out->shortest_window_s = kNaN;
  out->arc_half_angle_rad = kNaN;
  out->residuals = PlanResiduals{};
  Context cx;
  Prepared pp;
  Status st = prepare(req, cfg_, &cx, &pp);
  if (!ok(st)) return st;
  BaselinePlan base;
  st = baseline(cx, &base);
  if (!ok(st)) {
    if (st != Status::kPlanPerigeeTooLow) return st;
    base.total_dv_mps = kNaN;  // no phasing orbit above the minimum perigee
  }
  st = solve_widening(&cx, coeffs_.data(), out);
  if (!ok(st)) {
    // The search reuses *out as scratch; only the status and the window are meaningful. It runs
    // at the widest step, which fits the shortest windows; a window it finds plans at that step,
    // so Planner::plan (whose ladder ends there) accepts it.
    cx.width_step = has_wider_steps(cx) ? kPlanWidenSteps : 0;
    const double shortest =
        window_status(st) ? shortest_window(cx, coeffs_.data(), out) : kNaN;
    out->n_arcs = 0;
    out->shortest_window_s = shortest;
    out->window_s = req.window_s;
    return st;
  }
  out->arc_half_angle_rad = cx.impulsive ? kNaN : width_of(cfg_, cx.width_step);
  // The baseline stays plan_direct_baseline's (the preferred width's split), whatever width
  // the J2 plan needed: it is the request's reference, not a property of the plan.
  out->baseline = base;
  out->initial_drift = pp.d0;
  out->target_drift = pp.df;
  out->initial_energy_jpkg = pp.e0;
  out->target_energy_jpkg = pp.ef;
  return Status::kOk;
}

}  // namespace cubecorr
