// DOP853: the explicit Runge-Kutta pair of order 8(5,3) of Dormand & Prince with Hairer's step
// size control and order-7 dense output, on fixed-size Eigen states (no heap, no exceptions).
//
// Reference: E. Hairer, S. P. Norsett, G. Wanner, "Solving Ordinary Differential Equations I:
// Nonstiff Problems", 2nd ed., Springer 1993, Sec. II.4 (initial step, step control), II.5
// (the 8(5,3) pair) and II.6 (dense output), and the authors' Fortran code dop853.f, whose
// control law this class reproduces (safety 0.9, 1/3 <= h_new/h <= 6, beta = 0, no step
// increase right after a rejection, last step clipped when within 1.01 h of the end, HINIT
// initial step). The C++ is our own; only the published coefficients are taken over.
//
// Ground-only truth-model code (core_cpp/sim): never linked into the FSW image.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>

#include "cubecorr/status.hpp"

namespace cubecorr::sim {

// Butcher tableau of DOP853 with its dense output. Values as published in Hairer, Norsett &
// Wanner, Solving ODEs I, 2nd ed., Sec. II.5/II.6, and in dop853.f
// (http://www.unige.ch/~hairer/software.html). The names follow that code (aIJ = a_{I,J}, bI,
// bhhI, erI, dIJ) so that each value can be checked against it line by line;
// tests/test_propagator_scipy.py cross-checks every value numerically against SciPy's independent
// transcription (scipy/integrate/_ivp/dop853_coefficients.py).
namespace dop853_tableau {


// Nodes c_i.
inline constexpr double c2 = 0.526001519587677318785587544488e-01;
inline constexpr double c3 = 0.789002279381515978178381316732e-01;
inline constexpr double c4 = 0.118350341907227396726757197510e+00;
inline constexpr double c5 = 0.281649658092772603273242802490e+00;
inline constexpr double c6 = 0.333333333333333333333333333333e+00;
inline constexpr double c7 = 0.25e+00;
inline constexpr double c8 = 0.307692307692307692307692307692e+00;
inline constexpr double c9 = 0.651282051282051282051282051282e+00;
inline constexpr double c10 = 0.6e+00;
inline constexpr double c11 = 0.857142857142857142857142857142e+00;
inline constexpr double c14 = 0.1e+00;
inline constexpr double c15 = 0.2e+00;
inline constexpr double c16 = 0.777777777777777777777777777778e+00;

// Coupling coefficients a_ij of the 12 stages of the step.
inline constexpr double a21 = 5.26001519587677318785587544488e-2;
inline constexpr double a31 = 1.97250569845378994544595329183e-2;
inline constexpr double a32 = 5.91751709536136983633785987549e-2;
inline constexpr double a41 = 2.95875854768068491816892993775e-2;
inline constexpr double a43 = 8.87627564304205475450678981324e-2;
inline constexpr double a51 = 2.41365134159266685502369798665e-1;
inline constexpr double a53 = -8.84549479328286085344864962717e-1;
inline constexpr double a54 = 9.24834003261792003115737966543e-1;
inline constexpr double a61 = 3.7037037037037037037037037037e-2;
inline constexpr double a64 = 1.70828608729473871279604482173e-1;
inline constexpr double a65 = 1.25467687566822425016691814123e-1;
inline constexpr double a71 = 3.7109375e-2;
inline constexpr double a74 = 1.70252211019544039314978060272e-1;
inline constexpr double a75 = 6.02165389804559606850219397283e-2;
inline constexpr double a76 = -1.7578125e-2;
inline constexpr double a81 = 3.70920001185047927108779319836e-2;
inline constexpr double a84 = 1.70383925712239993810214054705e-1;
inline constexpr double a85 = 1.07262030446373284651809199168e-1;
inline constexpr double a86 = -1.53194377486244017527936158236e-2;
inline constexpr double a87 = 8.27378916381402288758473766002e-3;
inline constexpr double a91 = 6.24110958716075717114429577812e-1;
inline constexpr double a94 = -3.36089262944694129406857109825e0;
inline constexpr double a95 = -8.68219346841726006818189891453e-1;
inline constexpr double a96 = 2.75920996994467083049415600797e1;
inline constexpr double a97 = 2.01540675504778934086186788979e1;
inline constexpr double a98 = -4.34898841810699588477366255144e1;
inline constexpr double a101 = 4.77662536438264365890433908527e-1;
inline constexpr double a104 = -2.48811461997166764192642586468e0;
inline constexpr double a105 = -5.90290826836842996371446475743e-1;
inline constexpr double a106 = 2.12300514481811942347288949897e1;
inline constexpr double a107 = 1.52792336328824235832596922938e1;
inline constexpr double a108 = -3.32882109689848629194453265587e1;
inline constexpr double a109 = -2.03312017085086261358222928593e-2;
inline constexpr double a111 = -9.3714243008598732571704021658e-1;
inline constexpr double a114 = 5.18637242884406370830023853209e0;
inline constexpr double a115 = 1.09143734899672957818500254654e0;
inline constexpr double a116 = -8.14978701074692612513997267357e0;
inline constexpr double a117 = -1.85200656599969598641566180701e1;
inline constexpr double a118 = 2.27394870993505042818970056734e1;
inline constexpr double a119 = 2.49360555267965238987089396762e0;
inline constexpr double a1110 = -3.0467644718982195003823669022e0;
inline constexpr double a121 = 2.27331014751653820792359768449e0;
inline constexpr double a124 = -1.05344954667372501984066689879e1;
inline constexpr double a125 = -2.00087205822486249909675718444e0;
inline constexpr double a126 = -1.79589318631187989172765950534e1;
inline constexpr double a127 = 2.79488845294199600508499808837e1;
inline constexpr double a128 = -2.85899827713502369474065508674e0;
inline constexpr double a129 = -8.87285693353062954433549289258e0;
inline constexpr double a1210 = 1.23605671757943030647266201528e1;
inline constexpr double a1211 = 6.43392746015763530355970484046e-1;

// Weights b_i of the order-8 solution (b2..b5 are zero).
inline constexpr double b1 = 5.42937341165687622380535766363e-2;
inline constexpr double b6 = 4.45031289275240888144113950566e0;
inline constexpr double b7 = 1.89151789931450038304281599044e0;
inline constexpr double b8 = -5.8012039600105847814672114227e0;
inline constexpr double b9 = 3.1116436695781989440891606237e-1;
inline constexpr double b10 = -1.52160949662516078556178806805e-1;
inline constexpr double b11 = 2.01365400804030348374776537501e-1;
inline constexpr double b12 = 4.47106157277725905176885569043e-2;

// Weights of the embedded order-3 solution: its difference to the order-8 solution is
// sum(b_i k_i) - bhh1 k1 - bhh2 k9 - bhh3 k12.
inline constexpr double bhh1 = 0.244094488188976377952755905512e+00;
inline constexpr double bhh2 = 0.733846688281611857341361741547e+00;
inline constexpr double bhh3 = 0.220588235294117647058823529412e-01;

// Difference of the order-8 and embedded order-5 weights (the 5th-order error estimator).
inline constexpr double er1 = 0.1312004499419488073250102996e-01;
inline constexpr double er6 = -0.1225156446376204440720569753e+01;
inline constexpr double er7 = -0.4957589496572501915214079952e+00;
inline constexpr double er8 = 0.1664377182454986536961530415e+01;
inline constexpr double er9 = -0.3503288487499736816886487290e+00;
inline constexpr double er10 = 0.3341791187130174790297318841e+00;
inline constexpr double er11 = 0.8192320648511571246570742613e-01;
inline constexpr double er12 = -0.2235530786388629525884427845e-01;

// The three extra stages 14..16 of the dense output (stage 13 is f at the new point).
inline constexpr double a141 = 5.61675022830479523392909219681e-2;
inline constexpr double a147 = 2.53500210216624811088794765333e-1;
inline constexpr double a148 = -2.46239037470802489917441475441e-1;
inline constexpr double a149 = -1.24191423263816360469010140626e-1;
inline constexpr double a1410 = 1.5329179827876569731206322685e-1;
inline constexpr double a1411 = 8.20105229563468988491666602057e-3;
inline constexpr double a1412 = 7.56789766054569976138603589584e-3;
inline constexpr double a1413 = -8.298e-3;
inline constexpr double a151 = 3.18346481635021405060768473261e-2;
inline constexpr double a156 = 2.83009096723667755288322961402e-2;
inline constexpr double a157 = 5.35419883074385676223797384372e-2;
inline constexpr double a158 = -5.49237485713909884646569340306e-2;
inline constexpr double a1511 = -1.08347328697249322858509316994e-4;
inline constexpr double a1512 = 3.82571090835658412954920192323e-4;
inline constexpr double a1513 = -3.40465008687404560802977114492e-4;
inline constexpr double a1514 = 1.41312443674632500278074618366e-1;
inline constexpr double a161 = -4.28896301583791923408573538692e-1;
inline constexpr double a166 = -4.69762141536116384314449447206e0;
inline constexpr double a167 = 7.68342119606259904184240953878e0;
inline constexpr double a168 = 4.06898981839711007970213554331e0;
inline constexpr double a169 = 3.56727187455281109270669543021e-1;
inline constexpr double a1613 = -1.39902416515901462129418009734e-3;
inline constexpr double a1614 = 2.9475147891527723389556272149e0;
inline constexpr double a1615 = -9.15095847217987001081870187138e0;

// Dense-output coefficients d_ij of the polynomial terms 5..8 (Hairer's rcont5..rcont8).
inline constexpr double d41 = -0.84289382761090128651353491142e+01;
inline constexpr double d46 = 0.56671495351937776962531783590e+00;
inline constexpr double d47 = -0.30689499459498916912797304727e+01;
inline constexpr double d48 = 0.23846676565120698287728149680e+01;
inline constexpr double d49 = 0.21170345824450282767155149946e+01;
inline constexpr double d410 = -0.87139158377797299206789907490e+00;
inline constexpr double d411 = 0.22404374302607882758541771650e+01;
inline constexpr double d412 = 0.63157877876946881815570249290e+00;
inline constexpr double d413 = -0.88990336451333310820698117400e-01;
inline constexpr double d414 = 0.18148505520854727256656404962e+02;
inline constexpr double d415 = -0.91946323924783554000451984436e+01;
inline constexpr double d416 = -0.44360363875948939664310572000e+01;
inline constexpr double d51 = 0.10427508642579134603413151009e+02;
inline constexpr double d56 = 0.24228349177525818288430175319e+03;
inline constexpr double d57 = 0.16520045171727028198505394887e+03;
inline constexpr double d58 = -0.37454675472269020279518312152e+03;
inline constexpr double d59 = -0.22113666853125306036270938578e+02;
inline constexpr double d510 = 0.77334326684722638389603898808e+01;
inline constexpr double d511 = -0.30674084731089398182061213626e+02;
inline constexpr double d512 = -0.93321305264302278729567221706e+01;
inline constexpr double d513 = 0.15697238121770843886131091075e+02;
inline constexpr double d514 = -0.31139403219565177677282850411e+02;
inline constexpr double d515 = -0.93529243588444783865713862664e+01;
inline constexpr double d516 = 0.35816841486394083752465898540e+02;
inline constexpr double d61 = 0.19985053242002433820987653617e+02;
inline constexpr double d66 = -0.38703730874935176555105901742e+03;
inline constexpr double d67 = -0.18917813819516756882830838328e+03;
inline constexpr double d68 = 0.52780815920542364900561016686e+03;
inline constexpr double d69 = -0.11573902539959630126141871134e+02;
inline constexpr double d610 = 0.68812326946963000169666922661e+01;
inline constexpr double d611 = -0.10006050966910838403183860980e+01;
inline constexpr double d612 = 0.77771377980534432092869265740e+00;
inline constexpr double d613 = -0.27782057523535084065932004339e+01;
inline constexpr double d614 = -0.60196695231264120758267380846e+02;
inline constexpr double d615 = 0.84320405506677161018159903784e+02;
inline constexpr double d616 = 0.11992291136182789328035130030e+02;
inline constexpr double d71 = -0.25693933462703749003312586129e+02;
inline constexpr double d76 = -0.15418974869023643374053993627e+03;
inline constexpr double d77 = -0.23152937917604549567536039109e+03;
inline constexpr double d78 = 0.35763911791061412378285349910e+03;
inline constexpr double d79 = 0.93405324183624310003907691704e+02;
inline constexpr double d710 = -0.37458323136451633156875139351e+02;
inline constexpr double d711 = 0.10409964950896230045147246184e+03;
inline constexpr double d712 = 0.29840293426660503123344363579e+02;
inline constexpr double d713 = -0.43533456590011143754432175058e+02;
inline constexpr double d714 = 0.96324553959188282948394950600e+02;
inline constexpr double d715 = -0.39177261675615439165231486172e+02;
inline constexpr double d716 = -0.14972683625798562581422125276e+03;

}  // namespace dop853_tableau

// Counters of one integrator since its last reset().
struct Dop853Stats {
  long steps_accepted{0};
  long steps_rejected{0};  // every rejected attempt, including those before the first accept
  long rhs_evals{0};       // calls of the right-hand side, dense-output stages included
};

// Dop853<N> integrates y' = f(t, y) for y in R^N.
//
// The right-hand side is any callable `Vec f(double t, const Vec& y)` that does not throw.
// Usage: configure() once, reset() with an initial value, then integrate_to() any number of
// times in either direction (t_end < t integrates backwards). After each call, interpolate()
// evaluates the order-7 dense output anywhere in the last accepted step.
template <int N>
class Dop853 {
  static_assert(N > 0, "Dop853 needs a fixed, positive state dimension");

 public:
  using Vec = Eigen::Matrix<double, N, 1>;

  // Hairer's default control parameters (dop853.f: WORK(2..5)).
  static constexpr double kSafety = 0.9;
  static constexpr double kFacMin = 0.333;  // h_new/h >= 0.333
  static constexpr double kFacMax = 6.0;    // h_new/h <= 6
  static constexpr double kErrorExponent = 1.0 / 8.0;  // expo1 = 1/8 - 0.2 beta, beta = 0
  static constexpr double kEps = std::numeric_limits<double>::epsilon();  // Hairer's UROUND

  // Error tolerances (per component absolute, common relative) and the attempted-step budget
  // of one integrate_to() call. h_max <= 0: no limit but the integration interval (Hairer's
  // default). h_init <= 0: initial step by HINIT; > 0: that first step (Hairer's H argument).
  Status configure(const double rtol, const Vec& atol, const long max_steps,
                   const double h_max = 0.0, const double h_init = 0.0) noexcept {
    if (!std::isfinite(rtol) || !atol.allFinite() || !std::isfinite(h_max) ||
        !std::isfinite(h_init)) {
      return Status::kNonFinite;
    }
    if (!(rtol > 0.0) || !(atol.minCoeff() > 0.0)) return Status::kBadTolerance;
    if (max_steps <= 0) return Status::kMaxStepsExceeded;
    rtol_ = rtol;
    atol_ = atol;
    max_steps_ = max_steps;
    h_max_ = h_max > 0.0 ? h_max : 0.0;
    h_init_ = h_init > 0.0 ? h_init : 0.0;
    configured_ = true;
    return Status::kOk;
  }
  Status configure(const double rtol, const double atol, const long max_steps,
                   const double h_max = 0.0, const double h_init = 0.0) noexcept {
    return configure(rtol, Vec::Constant(atol), max_steps, h_max, h_init);
  }

  // Start a new solution at (t0, y0): clears statistics, step-size memory and dense output.
  Status reset(const double t0, const Vec& y0) noexcept {
    if (!std::isfinite(t0) || !y0.allFinite()) return Status::kNonFinite;
    t_ = t0;
    y_ = y0;
    h_ = 0.0;
    h_ctrl_ = 0.0;
    have_f_ = false;
    reject_ = false;
    have_step_ = false;
    dense_ready_ = false;
    done_ = true;
    stats_ = Dop853Stats{};
    return Status::kOk;
  }

  // Integrate from time() to t_end, landing exactly on t_end (the last step is clipped). On
  // any non-ok status the solution stays at the last accepted step (time()/state() valid).
  template <typename Rhs>
  Status integrate_to(Rhs& f, const double t_end) noexcept {
    const Status sb = begin(f, t_end);
    if (!ok(sb)) return sb;
    // Each advance() uses at least one attempt of the budget, so this bound is never the
    // binding one; advance() reports kMaxStepsExceeded itself.
    for (long i = 0; i < max_steps_; ++i) {
      if (done_) return Status::kOk;
      const Status sa = advance(f);
      if (!ok(sa)) return sa;
    }
    return done_ ? Status::kOk : Status::kMaxStepsExceeded;
  }

  // Stepwise form of integrate_to() for callers that act after every step (sampling a grid by
  // dense output): begin() fixes the target, each advance() takes exactly one accepted step
  // towards it, done() tells when it is reached. The steps are identical to integrate_to()'s.
  template <typename Rhs>
  Status begin(Rhs& f, const double t_end) noexcept {
    done_ = true;
    if (!configured_) return Status::kBadTolerance;
    if (!std::isfinite(t_end)) return Status::kNonFinite;
    target_ = t_end;
    attempts_ = 0;
    if (t_end == t_) return Status::kOk;
    dir_ = t_end > t_ ? 1.0 : -1.0;
    // Hairer's default HMAX is the length of the integration interval.
    const double span = std::fabs(t_end - t_);
    h_max_run_ = h_max_ > 0.0 ? std::fmin(h_max_, span) : span;
    if (!have_f_) {
      f_ = f(t_, y_);
      ++stats_.rhs_evals;
      if (!f_.allFinite()) return Status::kNonFinite;
      have_f_ = true;
    }
    if (h_ctrl_ == 0.0 || h_ctrl_ * dir_ < 0.0) {
      h_ctrl_ = h_init_ > 0.0 ? dir_ * std::fmin(h_init_, h_max_run_)
                              : initial_step(f, dir_, h_max_run_);
      reject_ = false;
    }
    h_ = dir_ * std::fmin(std::fabs(h_ctrl_), h_max_run_);
    done_ = false;
    return Status::kOk;
  }

  template <typename Rhs>
  Status advance(Rhs& f) noexcept {
    if (done_) return Status::kOk;
    // Attempts (accepted + rejected) count against max_steps, like Hairer's NMAX.
    while (attempts_ < max_steps_) {
      ++attempts_;
      bool accepted = false;
      const Status s = attempt_step(f, &accepted);
      if (!ok(s)) return s;
      if (accepted) return Status::kOk;
    }
    return Status::kMaxStepsExceeded;
  }

  bool done() const noexcept { return done_; }

  // Order-7 dense output at t inside the last accepted step [t_old, t_new] (either order).
  // Evaluates the three extra stages once per step, on first use. At t == time() it returns the
  // state itself, also before any step.
  template <typename Rhs>
  Status interpolate(Rhs& f, const double t, Vec* const y) noexcept {
    if (!std::isfinite(t)) return Status::kNonFinite;
    if (t == t_) {
      *y = y_;
      return Status::kOk;
    }
    if (!have_step_) return Status::kBadDuration;
    const double lo = std::fmin(t_old_, t_);
    const double hi = std::fmax(t_old_, t_);
    if (t < lo || t > hi) return Status::kBadDuration;
    if (!dense_ready_) prepare_dense(f);
    // Hairer's CONTD8: nested form of the order-7 polynomial in s = (t - t_old)/h.
    const double s = (t - t_old_) / h_old_;
    const double s1 = 1.0 - s;
    *y = rc_[0] +
         s * (rc_[1] +
              s1 * (rc_[2] +
                    s * (rc_[3] +
                         s1 * (rc_[4] + s * (rc_[5] + s1 * (rc_[6] + s * rc_[7]))))));
    return Status::kOk;
  }

  double time() const noexcept { return t_; }
  const Vec& state() const noexcept { return y_; }
  const Dop853Stats& stats() const noexcept { return stats_; }
  // Step size the controller proposes for the next step (signed, 0 before the first step).
  double next_step() const noexcept { return h_ctrl_; }
  // Start time of the last accepted step (the dense output covers [last_step_start(), time()]).
  double last_step_start() const noexcept { return have_step_ ? t_old_ : t_; }

 private:
  // Hairer's HINIT (dop853.f; Solving ODEs I, Sec. II.4, "Starting step size"): an explicit
  // Euler step estimates the second derivative, and h is chosen so that
  // h^8 max(|f0|, |f''|) = 0.01. The norms are Hairer's (sums, not RMS). One RHS evaluation.
  template <typename Rhs>
  double initial_step(Rhs& f, const double dir, const double h_max) noexcept {
    const Vec sk = atol_.array() + rtol_ * y_.array().abs();
    const double dnf = (f_.array() / sk.array()).square().sum();
    const double dny = (y_.array() / sk.array()).square().sum();
    double h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : std::sqrt(dny / dnf) * 0.01;
    h = dir * std::fmin(h, h_max);
    const Vec y1 = y_ + h * f_;
    const Vec f1 = f(t_ + h, y1);
    ++stats_.rhs_evals;
    const double der2 = std::sqrt(((f1 - f_).array() / sk.array()).square().sum()) / std::fabs(h);
    const double der12 = std::fmax(der2, std::sqrt(dnf));
    const double h1 = der12 <= 1e-15 ? std::fmax(1e-6, std::fabs(h) * 1e-3)
                                     : std::pow(0.01 / der12, kErrorExponent);
    const double h_abs = std::fmin(std::fmin(100.0 * std::fabs(h), h1), h_max);
    return std::isfinite(h_abs) ? dir * h_abs : dir * h_max;
  }

  // One attempted step of size h_ from (t_, y_). On acceptance the solution advances (exactly to
  // target_ when the step was clipped there, which sets done_); on rejection it stays. Either
  // way h_ becomes the next step size to try.
  template <typename Rhs>
  Status attempt_step(Rhs& f, bool* const accepted) noexcept {
    namespace tb = dop853_tableau;
    const double t_end = target_;
    const double dir = dir_;
    const double h_max = h_max_run_;
    double h = h_;
    // Clip the step that would end within 1.01 h of t_end (dop853.f), so that no sliver of a
    // step is left over. Written on the remaining interval rather than as Hairer's
    // (t + 1.01 h - t_end) dir > 0, which fails when the remainder is below the rounding of t.
    bool last = false;
    if (std::fabs(t_end - t_) <= 1.01 * std::fabs(h)) {
      h = t_end - t_;
      last = true;
    } else if (!(0.1 * std::fabs(h) > std::fabs(t_) * kEps)) {
      // Hairer's test: the step hardly changes t in floating point any more. Not applied to the
      // final, clipped step, whose size is set by the caller's end time, not by the dynamics.
      return Status::kStepSizeUnderflow;
    }
    const double t_new = last ? t_end : t_ + h;
    // Each stage is written (y + h (sum of the older stages)) + (h a_last) k_last: the older part
    // is ready while the previous right-hand side is still being evaluated, so only one multiply
    // and one add per component wait for the newest stage (the stages are a serial chain).
    const Vec& k1 = f_;
    k_[0] = f(t_ + tb::c2 * h, y_ + (h * tb::a21) * k1);
    k_[1] = f(t_ + tb::c3 * h, (y_ + h * (tb::a31 * k1)) + (h * tb::a32) * k_[0]);
    const Vec& k3 = k_[1];
    k_[2] = f(t_ + tb::c4 * h, (y_ + h * (tb::a41 * k1)) + (h * tb::a43) * k3);
    const Vec& k4 = k_[2];
    k_[3] = f(t_ + tb::c5 * h, (y_ + h * (tb::a51 * k1 + tb::a53 * k3)) + (h * tb::a54) * k4);
    const Vec& k5 = k_[3];
    k_[4] = f(t_ + tb::c6 * h, (y_ + h * (tb::a61 * k1 + tb::a64 * k4)) + (h * tb::a65) * k5);
    const Vec& k6 = k_[4];
    k_[5] = f(t_ + tb::c7 * h,
              (y_ + h * (tb::a71 * k1 + tb::a74 * k4 + tb::a75 * k5)) + (h * tb::a76) * k6);
    const Vec& k7 = k_[5];
    k_[6] = f(t_ + tb::c8 * h,
              (y_ + h * (tb::a81 * k1 + tb::a84 * k4 + tb::a85 * k5 + tb::a86 * k6)) +
                  (h * tb::a87) * k7);
    const Vec& k8 = k_[6];
    k_[7] = f(t_ + tb::c9 * h, (y_ + h * (tb::a91 * k1 + tb::a94 * k4 + tb::a95 * k5 +
                                          tb::a96 * k6 + tb::a97 * k7)) +
                                   (h * tb::a98) * k8);
    const Vec& k9 = k_[7];
    k_[8] = f(t_ + tb::c10 * h, (y_ + h * (tb::a101 * k1 + tb::a104 * k4 + tb::a105 * k5 +
                                           tb::a106 * k6 + tb::a107 * k7 + tb::a108 * k8)) +
                                    (h * tb::a109) * k9);
    const Vec& k10 = k_[8];
    k_[9] = f(t_ + tb::c11 * h, (y_ + h * (tb::a111 * k1 + tb::a114 * k4 + tb::a115 * k5 +
                                           tb::a116 * k6 + tb::a117 * k7 + tb::a118 * k8 +
                                           tb::a119 * k9)) +
                                    (h * tb::a1110) * k10);
    const Vec& k11 = k_[9];
    k_[10] = f(t_new, (y_ + h * (tb::a121 * k1 + tb::a124 * k4 + tb::a125 * k5 + tb::a126 * k6 +
                                 tb::a127 * k7 + tb::a128 * k8 + tb::a129 * k9 +
                                 tb::a1210 * k10)) +
                          (h * tb::a1211) * k11);
    const Vec& k12 = k_[10];
    stats_.rhs_evals += 11;

    const Vec slope = tb::b1 * k1 + tb::b6 * k6 + tb::b7 * k7 + tb::b8 * k8 + tb::b9 * k9 +
                      tb::b10 * k10 + tb::b11 * k11 + tb::b12 * k12;
    const Vec y_new = y_ + h * slope;
    if (!y_new.allFinite()) return Status::kNonFinite;

    // Combined 5th/3rd-order error estimate exactly as in dop853.f:
    //   err = |h| err5^2 / sqrt(n (err5^2 + 0.01 err3^2)), each err scaled component-wise by
    //   sk = atol + rtol max(|y0|, |y1|). It behaves like O(h^8) and is robust when the
    //   5th-order estimate happens to vanish.
    const Vec sk = atol_.array() + rtol_ * y_.array().abs().max(y_new.array().abs());
    const Vec e3 = slope - tb::bhh1 * k1 - tb::bhh2 * k9 - tb::bhh3 * k12;
    const Vec e5 = tb::er1 * k1 + tb::er6 * k6 + tb::er7 * k7 + tb::er8 * k8 + tb::er9 * k9 +
                   tb::er10 * k10 + tb::er11 * k11 + tb::er12 * k12;
    const double err3_sq = (e3.array() / sk.array()).square().sum();
    const double err5_sq = (e5.array() / sk.array()).square().sum();
    double deno = err5_sq + 0.01 * err3_sq;
    if (deno <= 0.0) deno = 1.0;
    const double err = std::fabs(h) * err5_sq * std::sqrt(1.0 / (static_cast<double>(N) * deno));
    if (!std::isfinite(err)) return Status::kNonFinite;

    // h_new = h / fac with fac = err^(1/8)/safety bounded to [1/6, 1/0.333].
    const double fac11 = std::pow(err, kErrorExponent);
    const double fac = std::fmax(1.0 / kFacMax, std::fmin(1.0 / kFacMin, fac11 / kSafety));
    double h_new = h / fac;

    if (err <= 1.0) {
      const Vec f_new = f(t_new, y_new);
      ++stats_.rhs_evals;
      if (!f_new.allFinite()) return Status::kNonFinite;
      // Keep what the dense output needs: y_old, h and stages 1, 6..13.
      y_old_ = y_;
      t_old_ = t_;
      h_old_ = h;
      ks_[0] = k1;
      for (int i = 0; i < 7; ++i) ks_[1 + i] = k_[4 + i];  // stages 6..12
      ks_[8] = f_new;                                       // stage 13
      have_step_ = true;
      dense_ready_ = false;

      t_ = t_new;
      y_ = y_new;
      f_ = f_new;  // FSAL: the next step's first stage
      ++stats_.steps_accepted;

      if (std::fabs(h_new) > h_max) h_new = dir * h_max;
      if (reject_) h_new = dir * std::fmin(std::fabs(h_new), std::fabs(h));
      reject_ = false;
      // A step clipped to the end time (possibly a sliver) says little about the step the
      // dynamics allow: a later call starts from the larger of its proposal and the one before.
      h_ctrl_ = (last && std::fabs(h_ctrl_) > std::fabs(h_new)) ? dir * std::fabs(h_ctrl_)
                                                                 : h_new;
      done_ = last;
      *accepted = true;
    } else {
      h_new = h / std::fmin(1.0 / kFacMin, fac11 / kSafety);
      reject_ = true;
      ++stats_.steps_rejected;
      *accepted = false;
      h_ctrl_ = h_new;
    }
    h_ = h_new;
    return Status::kOk;
  }

  // Coefficients of the dense output polynomial (dop853.f, "final preparation for dense
  // output"): three more stages 14..16 at c = 0.1, 0.2, 7/9 of the last step.
  template <typename Rhs>
  void prepare_dense(Rhs& f) noexcept {
    namespace tb = dop853_tableau;
    const double h = h_old_;
    const Vec& k1 = ks_[0];
    const Vec& k6 = ks_[1];
    const Vec& k7 = ks_[2];
    const Vec& k8 = ks_[3];
    const Vec& k9 = ks_[4];
    const Vec& k10 = ks_[5];
    const Vec& k11 = ks_[6];
    const Vec& k12 = ks_[7];
    const Vec& k13 = ks_[8];
    const Vec y_new = y_;  // solution at the end of the last step
    const Vec k14 = f(t_old_ + tb::c14 * h,
                      y_old_ + h * (tb::a141 * k1 + tb::a147 * k7 + tb::a148 * k8 +
                                    tb::a149 * k9 + tb::a1410 * k10 + tb::a1411 * k11 +
                                    tb::a1412 * k12 + tb::a1413 * k13));
    const Vec k15 = f(t_old_ + tb::c15 * h,
                      y_old_ + h * (tb::a151 * k1 + tb::a156 * k6 + tb::a157 * k7 +
                                    tb::a158 * k8 + tb::a1511 * k11 + tb::a1512 * k12 +
                                    tb::a1513 * k13 + tb::a1514 * k14));
    const Vec k16 = f(t_old_ + tb::c16 * h,
                      y_old_ + h * (tb::a161 * k1 + tb::a166 * k6 + tb::a167 * k7 +
                                    tb::a168 * k8 + tb::a169 * k9 + tb::a1613 * k13 +
                                    tb::a1614 * k14 + tb::a1615 * k15));
    stats_.rhs_evals += 3;
    const Vec dy = y_new - y_old_;
    const Vec bspl = h * k1 - dy;
    rc_[0] = y_old_;
    rc_[1] = dy;
    rc_[2] = bspl;
    rc_[3] = dy - h * k13 - bspl;
    rc_[4] = h * (tb::d41 * k1 + tb::d46 * k6 + tb::d47 * k7 + tb::d48 * k8 + tb::d49 * k9 +
                  tb::d410 * k10 + tb::d411 * k11 + tb::d412 * k12 + tb::d413 * k13 +
                  tb::d414 * k14 + tb::d415 * k15 + tb::d416 * k16);
    rc_[5] = h * (tb::d51 * k1 + tb::d56 * k6 + tb::d57 * k7 + tb::d58 * k8 + tb::d59 * k9 +
                  tb::d510 * k10 + tb::d511 * k11 + tb::d512 * k12 + tb::d513 * k13 +
                  tb::d514 * k14 + tb::d515 * k15 + tb::d516 * k16);
    rc_[6] = h * (tb::d61 * k1 + tb::d66 * k6 + tb::d67 * k7 + tb::d68 * k8 + tb::d69 * k9 +
                  tb::d610 * k10 + tb::d611 * k11 + tb::d612 * k12 + tb::d613 * k13 +
                  tb::d614 * k14 + tb::d615 * k15 + tb::d616 * k16);
    rc_[7] = h * (tb::d71 * k1 + tb::d76 * k6 + tb::d77 * k7 + tb::d78 * k8 + tb::d79 * k9 +
                  tb::d710 * k10 + tb::d711 * k11 + tb::d712 * k12 + tb::d713 * k13 +
                  tb::d714 * k14 + tb::d715 * k15 + tb::d716 * k16);
    dense_ready_ = true;
  }

  // Configuration.
  double rtol_{0.0};
  Vec atol_{Vec::Zero()};
  long max_steps_{0};
  double h_max_{0.0};
  double h_init_{0.0};
  bool configured_{false};

  // Solution and controller state.
  double t_{0.0};
  Vec y_{Vec::Zero()};
  Vec f_{Vec::Zero()};  // f(t_, y_), valid when have_f_
  double h_{0.0};       // next step to try in the integration in progress (signed)
  double h_ctrl_{0.0};  // controller's step proposal kept across calls; 0 = choose by HINIT
  bool have_f_{false};
  bool reject_{false};  // the last attempt was rejected (no step increase on the next accept)

  // The integration in progress (begin() .. done()).
  double target_{0.0};
  double dir_{1.0};
  double h_max_run_{0.0};
  long attempts_{0};
  bool done_{true};

  // Work stages 2..12 of the attempt in progress.
  Vec k_[11];

  // Last accepted step, for the dense output.
  bool have_step_{false};
  bool dense_ready_{false};
  double t_old_{0.0};
  double h_old_{0.0};
  Vec y_old_{Vec::Zero()};
  Vec ks_[9];  // stages 1, 6, 7, 8, 9, 10, 11, 12, 13
  Vec rc_[8];  // dense-output polynomial coefficients (Hairer's rcont1..rcont8)

  Dop853Stats stats_{};
};

}  // namespace cubecorr::sim
