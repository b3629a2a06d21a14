// DOP853 on ODEs with known solutions: accuracy, convergence order of the step and of the dense
// output, exact landing, both directions, counters and failure statuses.
#include <doctest/doctest.h>

#include <cmath>

#include "alloc_counter.hpp"
#include "dop853.hpp"

using cubecorr::Status;
using cubecorr::sim::Dop853;

namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;

// y' = -y, y(0) = 1: y = exp(-t).
struct Decay {
  int calls = 0;
  Eigen::Matrix<double, 1, 1> operator()(double, const Eigen::Matrix<double, 1, 1>& y) {
    ++calls;
    return -y;
  }
};

// Harmonic oscillator x'' = -w^2 x as [x, v], x(0) = 1, v(0) = 0: x = cos wt, v = -w sin wt.
struct Oscillator {
  double w = 1.0;
  Eigen::Vector2d operator()(double, const Eigen::Vector2d& y) const {
    return Eigen::Vector2d(y(1), -w * w * y(0));
  }
};

Eigen::Vector2d oscillator_exact(double w, double t) {
  return Eigen::Vector2d(std::cos(w * t), -w * std::sin(w * t));
}

// Fixed steps: h_init = h_max = h and a loose tolerance, so every step is accepted at size h
// (the controller wants to grow it, h_max caps it) and the last one lands on t_end.
double oscillator_fixed_step_error(int n_steps) {
  Dop853<2> dop;
  Oscillator f;
  const double t_end = kTwoPi;
  const double h = t_end / n_steps;
  REQUIRE(dop.configure(1.0, 1.0, 1000, h, h) == Status::kOk);
  REQUIRE(dop.reset(0.0, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
  REQUIRE(dop.integrate_to(f, t_end) == Status::kOk);
  REQUIRE(dop.stats().steps_accepted == n_steps);
  REQUIRE(dop.stats().steps_rejected == 0);
  return (dop.state() - oscillator_exact(1.0, t_end)).norm();
}

}  // namespace

TEST_CASE("dop853: y' = -y to near machine precision at tight tolerance") {
  Dop853<1> dop;
  Decay f;
  REQUIRE(dop.configure(1e-14, 1e-16, 100000) == Status::kOk);
  Eigen::Matrix<double, 1, 1> y0;
  y0 << 1.0;
  REQUIRE(dop.reset(0.0, y0) == Status::kOk);
  REQUIRE(dop.integrate_to(f, 5.0) == Status::kOk);
  const double rel = std::fabs(dop.state()(0) - std::exp(-5.0)) / std::exp(-5.0);
  MESSAGE("y'=-y, t=5, rtol 1e-14: relative error " << rel << ", steps "
          << dop.stats().steps_accepted);
  CHECK(rel < 5e-14);
  CHECK(dop.time() == 5.0);
}

TEST_CASE("dop853: harmonic oscillator over 10 periods at tight tolerance") {
  Dop853<2> dop;
  Oscillator f{2.0};
  REQUIRE(dop.configure(1e-14, 1e-14, 100000) == Status::kOk);
  REQUIRE(dop.reset(0.0, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
  const double t_end = 10.0 * kTwoPi / 2.0;
  REQUIRE(dop.integrate_to(f, t_end) == Status::kOk);
  const double err = (dop.state() - oscillator_exact(2.0, t_end)).norm();
  MESSAGE("oscillator, 10 periods, rtol 1e-14: error " << err << ", steps "
          << dop.stats().steps_accepted << " + " << dop.stats().steps_rejected << " rejected");
  CHECK(err < 1e-12);
}

TEST_CASE("dop853: the step is of order 8 (global error ~ h^8 at fixed steps)") {
  // Halving h must divide the global error by ~2^8 = 256. The bounds [7.5, 8.8] on the observed
  // order reject an order-7 (or lower) method and a mis-transcribed coefficient.
  // (n stays <= 36: beyond that the error, ~1e-13, meets rounding.)
  int prev_n = 6;
  double prev = oscillator_fixed_step_error(prev_n);
  for (const int n : {12, 24, 36}) {
    const double e = oscillator_fixed_step_error(n);
    const double order = std::log(prev / e) / std::log(static_cast<double>(n) / prev_n);
    MESSAGE("n = " << n << " steps: error " << e << ", observed order " << order);
    CHECK(order > 7.5);
    CHECK(order < 8.8);
    prev = e;
    prev_n = n;
  }
}

TEST_CASE("dop853: global error follows the tolerance") {
  // With per-step control the global error is proportional to tol (here ~tol, a few periods).
  // Each tightening by 100x must gain at least 50x, and the error must stay within 100 tol.
  double prev_err = 0.0;
  for (const double tol : {1e-6, 1e-8, 1e-10, 1e-12}) {
    Dop853<2> dop;
    Oscillator f;
    REQUIRE(dop.configure(tol, tol, 100000) == Status::kOk);
    REQUIRE(dop.reset(0.0, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
    REQUIRE(dop.integrate_to(f, 3.0 * kTwoPi) == Status::kOk);
    const double err = (dop.state() - oscillator_exact(1.0, 3.0 * kTwoPi)).norm();
    MESSAGE("tol " << tol << ": error " << err << ", steps " << dop.stats().steps_accepted);
    CHECK(err < 100.0 * tol);
    if (prev_err > 0.0) CHECK(prev_err / err > 50.0);
    prev_err = err;
  }
}

TEST_CASE("dop853: dense output is accurate to order 7 inside a step") {
  // One fixed step of size h from t = 0.3; the interpolant's error at interior points behaves
  // like h^8 (local error of an order-7 continuous extension), so halving h gains ~2^8.
  auto max_dense_error = [](double h) {
    Dop853<2> dop;
    Oscillator f;
    REQUIRE(dop.configure(1.0, 1.0, 10, h, h) == Status::kOk);
    const double t0 = 0.3;
    REQUIRE(dop.reset(t0, oscillator_exact(1.0, t0)) == Status::kOk);
    REQUIRE(dop.integrate_to(f, t0 + h) == Status::kOk);
    REQUIRE(dop.stats().steps_accepted == 1);
    double worst = 0.0;
    for (int k = 1; k < 10; ++k) {
      const double t = t0 + 0.1 * k * h;
      Eigen::Vector2d y = Eigen::Vector2d::Zero();
      REQUIRE(dop.interpolate(f, t, &y) == Status::kOk);
      worst = std::fmax(worst, (y - oscillator_exact(1.0, t)).norm());
    }
    // The ends of the interpolant are the step's own values.
    Eigen::Vector2d y_end = Eigen::Vector2d::Zero();
    REQUIRE(dop.interpolate(f, t0 + h, &y_end) == Status::kOk);
    CHECK(y_end == dop.state());
    Eigen::Vector2d y_start = Eigen::Vector2d::Zero();
    REQUIRE(dop.interpolate(f, t0, &y_start) == Status::kOk);
    CHECK((y_start - oscillator_exact(1.0, t0)).norm() < 1e-15);
    return worst;
  };
  double prev = max_dense_error(0.8);
  for (const double h : {0.4, 0.2, 0.1}) {
    const double e = max_dense_error(h);
    const double order = std::log2(prev / e);
    MESSAGE("h = " << h << ": max dense error " << e << ", observed log2 ratio " << order);
    CHECK(order > 7.3);
    CHECK(e < 1e-9);
    prev = e;
  }
  // In an adaptive run at tight tolerance, dense output agrees with the solution everywhere.
  Dop853<2> dop;
  Oscillator f;
  REQUIRE(dop.configure(1e-12, 1e-12, 10000) == Status::kOk);
  REQUIRE(dop.reset(0.0, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
  REQUIRE(dop.begin(f, 20.0) == Status::kOk);
  double worst = 0.0;
  while (!dop.done()) {
    REQUIRE(dop.advance(f) == Status::kOk);
    const double a = dop.last_step_start();
    for (int k = 1; k < 8; ++k) {
      const double t = a + (dop.time() - a) * k / 8.0;
      Eigen::Vector2d y = Eigen::Vector2d::Zero();
      REQUIRE(dop.interpolate(f, t, &y) == Status::kOk);
      worst = std::fmax(worst, (y - oscillator_exact(1.0, t)).norm());
    }
  }
  MESSAGE("adaptive rtol 1e-12: worst dense-output error " << worst);
  CHECK(worst < 1e-10);
  // Outside the last step is refused.
  Eigen::Vector2d y = Eigen::Vector2d::Zero();
  CHECK(dop.interpolate(f, dop.time() + 1e-3, &y) == Status::kBadDuration);
  CHECK(dop.interpolate(f, dop.last_step_start() - 1e-3, &y) == Status::kBadDuration);
  CHECK(dop.interpolate(f, std::nan(""), &y) == Status::kNonFinite);
}

TEST_CASE("dop853: lands exactly on the requested end time, in both directions") {
  Dop853<2> dop;
  Oscillator f;
  REQUIRE(dop.configure(1e-10, 1e-10, 10000) == Status::kOk);
  REQUIRE(dop.reset(0.1, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
  for (const double t_end : {1.0 / 3.0, 0.7, 7.0 * 0.1, 12.345678901234567, 1e-9, -2.0 / 3.0,
                             -1e-300, 5.0}) {
    CAPTURE(t_end);
    REQUIRE(dop.integrate_to(f, t_end) == Status::kOk);
    CHECK(dop.time() == t_end);  // bit-exact
  }
}

TEST_CASE("dop853: backward integration") {
  Dop853<1> dop;
  Decay f;
  REQUIRE(dop.configure(1e-13, 1e-13, 100000) == Status::kOk);
  Eigen::Matrix<double, 1, 1> y0;
  y0 << 1.0;
  REQUIRE(dop.reset(0.0, y0) == Status::kOk);
  REQUIRE(dop.integrate_to(f, -3.0) == Status::kOk);
  CHECK(dop.time() == -3.0);
  const double rel_back = std::fabs(dop.state()(0) - std::exp(3.0)) / std::exp(3.0);
  // Back to the start: the direction change restarts the step size selection.
  REQUIRE(dop.integrate_to(f, 0.0) == Status::kOk);
  const double rel_round = std::fabs(dop.state()(0) - 1.0);
  MESSAGE("y'=-y backward to -3: relative error " << rel_back << "; round trip " << rel_round);
  CHECK(rel_back < 1e-12);
  CHECK(rel_round < 1e-12);
  // Dense output inside a backward step.
  Eigen::Matrix<double, 1, 1> y = Eigen::Matrix<double, 1, 1>::Zero();
  const double t_mid = 0.5 * (dop.last_step_start() + dop.time());
  CHECK(dop.last_step_start() < dop.time());
  REQUIRE(dop.interpolate(f, t_mid, &y) == Status::kOk);
  CHECK(std::fabs(y(0) - std::exp(-t_mid)) < 1e-12);
}

TEST_CASE("dop853: counters and allocation-free stepping") {
  Dop853<1> dop;
  Decay f;
  REQUIRE(dop.configure(1e-12, 1e-12, 100000) == Status::kOk);
  Eigen::Matrix<double, 1, 1> y0;
  y0 << 1.0;
  REQUIRE(dop.reset(0.0, y0) == Status::kOk);
  Status s = Status::kNonFinite;
  const long n_alloc = cubecorr_test::count_allocations([&] { s = dop.integrate_to(f, 10.0); });
  REQUIRE(s == Status::kOk);
  CHECK(n_alloc == 0);
  const auto& st = dop.stats();
  // 1 (first f) + 1 (HINIT) + 11 per attempt + 1 per accepted step (FSAL stage 13).
  CHECK(st.rhs_evals == 2 + 11 * (st.steps_accepted + st.steps_rejected) + st.steps_accepted);
  CHECK(st.rhs_evals == f.calls);
  CHECK(st.steps_accepted > 10);
  // The dense output costs 3 evaluations, once per step.
  Eigen::Matrix<double, 1, 1> y = Eigen::Matrix<double, 1, 1>::Zero();
  REQUIRE(dop.interpolate(f, 9.999, &y) == Status::kOk);
  REQUIRE(dop.interpolate(f, 9.998, &y) == Status::kOk);
  CHECK(dop.stats().rhs_evals == f.calls);
  CHECK(f.calls == 2 + 12 * st.steps_accepted + 11 * st.steps_rejected + 3);
  // A stiff start forces rejections, which are counted.
  Dop853<2> stiff;
  Oscillator fast{1000.0};
  REQUIRE(stiff.configure(1e-10, 1e-10, 100000, 0.0, 0.1) == Status::kOk);
  REQUIRE(stiff.reset(0.0, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
  REQUIRE(stiff.integrate_to(fast, 0.01) == Status::kOk);
  CHECK(stiff.stats().steps_rejected > 0);
}

TEST_CASE("dop853: step-size control follows Hairer's law") {
  // With a loose tolerance the error is tiny, so h grows by the maximum factor 6 per step
  // (dop853.f: WORK(4) = 6); from h_init = 1e-6 the first steps are 1e-6, 6e-6, 3.6e-5, ...
  Dop853<2> dop;
  Oscillator f;
  REQUIRE(dop.configure(1e-3, 1e-3, 1000, 0.0, 1e-6) == Status::kOk);
  REQUIRE(dop.reset(0.0, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
  REQUIRE(dop.begin(f, 10.0) == Status::kOk);
  double h_prev = 0.0;
  for (int k = 0; k < 4; ++k) {
    REQUIRE(dop.advance(f) == Status::kOk);
    const double h = dop.time() - dop.last_step_start();
    if (k == 0) CHECK(h == doctest::Approx(1e-6).epsilon(1e-12));
    if (k > 0) CHECK(h / h_prev == doctest::Approx(6.0).epsilon(1e-9));
    h_prev = h;
  }
  // After a rejection the next step may not grow (dop853.f: IF (REJECT) HNEW = MIN(HNEW, H)),
  // and each rejection shrinks the attempt by at most 1/0.333.
  Dop853<2> stiff;
  Oscillator fast{1000.0};
  REQUIRE(stiff.configure(1e-10, 1e-10, 100000, 0.0, 0.1) == Status::kOk);
  REQUIRE(stiff.reset(0.0, Eigen::Vector2d(1.0, 0.0)) == Status::kOk);
  REQUIRE(stiff.begin(fast, 0.05) == Status::kOk);
  int advances_with_rejection = 0;
  while (!stiff.done()) {
    const long rej_before = stiff.stats().steps_rejected;
    REQUIRE(stiff.advance(fast) == Status::kOk);
    const long rejections = stiff.stats().steps_rejected - rej_before;
    if (rejections > 0) {
      ++advances_with_rejection;
      const double h = stiff.time() - stiff.last_step_start();
      if (!stiff.done()) CHECK(std::fabs(stiff.next_step()) <= h * (1.0 + 1e-15));
      // The first attempt is h_init = 0.1 s capped at the interval, 0.05 s; getting from there
      // down to the accepted h took at least log(0.05/h)/log(1/0.333) rejections.
      if (stiff.stats().steps_accepted == 1) {
        const double min_rejections = std::log(0.05 / h) / std::log(1.0 / 0.333);
        CHECK(static_cast<double>(rejections) >= min_rejections - 1e-9);
      }
    }
  }
  CHECK(advances_with_rejection > 0);
}

TEST_CASE("dop853: failures are status codes") {
  Dop853<1> dop;
  Decay f;
  Eigen::Matrix<double, 1, 1> y0;
  y0 << 1.0;
  // Not configured.
  REQUIRE(dop.reset(0.0, y0) == Status::kOk);
  CHECK(dop.integrate_to(f, 1.0) == Status::kBadTolerance);
  CHECK(dop.configure(0.0, 1e-9, 100) == Status::kBadTolerance);
  CHECK(dop.configure(1e-9, 0.0, 100) == Status::kBadTolerance);
  CHECK(dop.configure(-1e-9, 1e-9, 100) == Status::kBadTolerance);
  CHECK(dop.configure(std::nan(""), 1e-9, 100) == Status::kNonFinite);
  CHECK(dop.configure(1e-9, 1e-9, 0) == Status::kMaxStepsExceeded);
  REQUIRE(dop.configure(1e-12, 1e-12, 5) == Status::kOk);
  Eigen::Matrix<double, 1, 1> bad;
  bad << std::nan("");
  CHECK(dop.reset(0.0, bad) == Status::kNonFinite);
  CHECK(dop.reset(std::nan(""), y0) == Status::kNonFinite);
  REQUIRE(dop.reset(0.0, y0) == Status::kOk);
  CHECK(dop.integrate_to(f, std::nan("")) == Status::kNonFinite);
  // Step budget: 5 attempts cannot reach t = 100 at rtol 1e-12.
  CHECK(dop.integrate_to(f, 100.0) == Status::kMaxStepsExceeded);
  CHECK(dop.time() > 0.0);
  CHECK(dop.time() < 100.0);
  CHECK(dop.stats().steps_accepted + dop.stats().steps_rejected == 5);
  CHECK(std::fabs(dop.state()(0) - std::exp(-dop.time())) < 1e-12);
  // Finite-time blow-up y' = y^2, y(0) = 1 (y = 1/(1 - t)): the integrator must stop before
  // t = 1 with a status, never return a non-finite state.
  struct Blowup {
    Eigen::Matrix<double, 1, 1> operator()(double, const Eigen::Matrix<double, 1, 1>& y) const {
      return y.cwiseProduct(y);
    }
  } g;
  Dop853<1> blow;
  REQUIRE(blow.configure(1e-10, 1e-10, 100000) == Status::kOk);
  REQUIRE(blow.reset(0.0, y0) == Status::kOk);
  const Status s = blow.integrate_to(g, 2.0);
  MESSAGE("blow-up: status " << static_cast<int>(s) << " at t - 1 = " << blow.time() - 1.0
          << ", y = " << blow.state()(0));
  // (The last accepted step may straddle the pole by ~1e-11 while y ~ 1e13 is still finite.)
  CHECK(s == Status::kStepSizeUnderflow);
  CHECK(blow.time() < 1.0 + 1e-9);
  CHECK(std::fabs(blow.state()(0)) > 1e8);
  CHECK(blow.time() > 0.999);
  CHECK(blow.state().allFinite());
}
