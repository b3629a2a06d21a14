// Onboard EKF (core_cpp/include/cubecorr/ekf.hpp) and the exponential atmosphere
// (atmosphere_exponential.hpp). Calling errors (bad configuration, bad initial state, time going
// backwards) raise InputError; sensor problems in update_gnss (NaN/Inf, outliers) do not raise:
// they return an EkfUpdateResult and are counted, as onboard.
//
// The process map f(x, dt, u), its Jacobian F (the RK4 STM) and Q, R are exposed separately so
// that a reference filter (filterpy, tests only) can be fed the identical model.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <chrono>
#include <limits>
#include <cstdint>
#include <sstream>
#include <string>

#include "bind_common.hpp"
#include "cubecorr/atmosphere_exponential.hpp"
#include "cubecorr/ekf.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using TimeArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;
using BoolArray = py::array_t<bool, py::array::c_style | py::array::forcecast>;

EkfConfig checked_config(const EkfConfig& c, const char* where) {
  const char* msg = nullptr;
  if (!ok(check_ekf_config(c, &msg))) throw InputError(std::string(where) + ": " + msg);
  return c;
}

void raise_reset(const Status s) {
  if (s == Status::kBadTolerance) {
    throw InputError("Ekf.reset: P0 must be a symmetric positive definite 9x9 covariance "
                     "(and init() must have succeeded)");
  }
  if (s == Status::kBadRadius) {
    throw InputError("Ekf.reset: x0 position must have |r| >= half the Earth's radius "
                     "(3189068 m) and r x v != 0");
  }
  raise_if_error(s, "Ekf.reset");
}

void raise_predict(const Status s, const Ekf& ekf) {
  if (ok(s)) return;
  if (!ekf.ready()) throw InputError("Ekf.predict: no state; call reset() first");
  if (s == Status::kBadDuration) {
    std::ostringstream os;
    os << "Ekf.predict: t_ns must satisfy time_ns() = " << ekf.time_ns()
       << " <= t_ns <= time_ns() + " << kEkfMaxSubsteps << " * h_max_s";
    throw InputError(os.str());
  }
  raise_if_error(s, "Ekf.predict");
}

// Checks for the batch helpers: t (N,), thrust (N, 3), meas (N, 6), valid (N,).
py::ssize_t check_batch(const TimeArray& t, const Array& thrust, const Array& meas,
                        const BoolArray& valid) {
  const py::ssize_t n = t.ndim() == 1 ? t.shape(0) : -1;
  if (n < 0 || thrust.ndim() != 2 || thrust.shape(0) != n || thrust.shape(1) != 3 ||
      meas.ndim() != 2 || meas.shape(0) != n || meas.shape(1) != 6 || valid.ndim() != 1 ||
      valid.shape(0) != n) {
    throw InputError("Ekf batch: need t_ns (N,), thrust_rtn (N, 3), meas (N, 6) [r, v] and "
                     "meas_valid (N,) of one length N");
  }
  return n;
}

}  // namespace

void bind_ekf(py::module_& m) {
  // ---- exponential atmosphere ----------------------------------------------------------------
  m.def("exponential_density", py::overload_cast<double>(&exponential_density),
        py::arg("altitude_m"),
        "Vallado (2013) Table 8-4 exponential atmosphere density [kg/m^3] at altitude [m] "
        "(below 0: first band; above 1000 km: top band)");
  m.def("exponential_band", &exponential_band, py::arg("altitude_m"),
        "Index of the Table 8-4 band used at altitude [m]");
  py::list bands;
  for (const ExponentialBand& b : kExponentialBands) {
    bands.append(py::make_tuple(b.h0_m, b.rho0_kgm3, b.H_m));
  }
  m.attr("EXPONENTIAL_BANDS") = bands;  // (h0 [m], rho0 [kg/m^3], H [m])

  // ---- EKF constants and model functions -------------------------------------------------------
  m.attr("EKF_STATE_DIM") = kEkfStateDim;
  m.attr("EKF_MEAS_DIM") = kEkfMeasDim;
  m.attr("EKF_MAX_SUBSTEPS") = kEkfMaxSubsteps;
  m.attr("EKF_MAX_STEP_S") = kEkfMaxStep;
  m.attr("CHI2_GATE_6DOF_999") = kChi2Gate6Dof999;

  py::class_<EkfConfig>(m, "EkfConfig", "EKF configuration (SI units; see ekf.hpp)")
      .def(py::init<>())
      .def_readwrite("mu", &EkfConfig::mu, "[m^3/s^2]")
      .def_readwrite("j2", &EkfConfig::j2, "[-]")
      .def_readwrite("r_ref", &EkfConfig::r_ref, "[m]")
      .def_readwrite("omega_earth", &EkfConfig::omega_earth, "[rad/s]")
      .def_readwrite("ballistic_m2kg", &EkfConfig::ballistic_m2kg, "Cd A / m [m^2/kg]")
      .def_readwrite("h_max_s", &EkfConfig::h_max_s, "RK4 maximum step [s]")
      .def_readwrite("q_accel_m2s3", &EkfConfig::q_accel_m2s3, "white accel PSD [m^2/s^3]")
      .def_readwrite("q_bias_rad2s", &EkfConfig::q_bias_rad2s, "bias random walk [rad^2/s]")
      .def_readwrite("q_drag_1s", &EkfConfig::q_drag_1s, "k_drag random walk [1/s]")
      .def_readwrite("sigma_pos_m", &EkfConfig::sigma_pos_m, "GNSS position 1 sigma [m]")
      .def_readwrite("sigma_vel_mps", &EkfConfig::sigma_vel_mps, "GNSS velocity 1 sigma [m/s]")
      .def_readwrite("gate_nis", &EkfConfig::gate_nis, "NIS gate (inf: off)");

  py::enum_<EkfUpdateResult>(m, "EkfUpdateResult", "Outcome of Ekf.update_gnss")
      .value("none", EkfUpdateResult::kNone)
      .value("accepted", EkfUpdateResult::kAccepted)
      .value("gated", EkfUpdateResult::kGated)
      .value("non_finite", EkfUpdateResult::kNonFinite)
      .value("bad_time", EkfUpdateResult::kBadTime)
      .value("numerical", EkfUpdateResult::kNumerical)
      .value("not_ready", EkfUpdateResult::kNotReady);

  py::class_<EkfCounters>(m, "EkfCounters", "EKF telemetry counters since init()")
      .def_readonly("predicts", &EkfCounters::predicts)
      .def_readonly("predicts_rejected", &EkfCounters::predicts_rejected)
      .def_readonly("meas_accepted", &EkfCounters::meas_accepted)
      .def_readonly("meas_gated", &EkfCounters::meas_gated)
      .def_readonly("meas_non_finite", &EkfCounters::meas_non_finite)
      .def_readonly("meas_bad_time", &EkfCounters::meas_bad_time)
      .def_readonly("meas_numerical", &EkfCounters::meas_numerical)
      .def("as_dict", [](const EkfCounters& c) {
        py::dict d;
        d["predicts"] = c.predicts;
        d["predicts_rejected"] = c.predicts_rejected;
        d["meas_accepted"] = c.meas_accepted;
        d["meas_gated"] = c.meas_gated;
        d["meas_non_finite"] = c.meas_non_finite;
        d["meas_bad_time"] = c.meas_bad_time;
        d["meas_numerical"] = c.meas_numerical;
        return d;
      });

  m.def(
      "ekf_propagate",
      [](const EkfVec& x, double dt_s, const Vec3& u, const EkfConfig& c) {
        EkfVec xo;
        EkfMat phi;
        raise_if_error(ekf_propagate(checked_config(c, "ekf_propagate"), x, dt_s, u, &xo, &phi),
                       "ekf_propagate");
        return py::make_tuple(xo, phi);
      },
      py::arg("x"), py::arg("dt_s"), py::arg("thrust_rtn"), py::arg("config") = EkfConfig{},
      "(f(x, dt, u), F = df/dx): RK4 state and STM, as Ekf.predict uses them");
  m.def(
      "ekf_process",
      [](const EkfVec& x, double dt_s, const Vec3& u, const EkfConfig& c) {
        EkfVec xo;
        raise_if_error(
            ekf_propagate(checked_config(c, "ekf_process"), x, dt_s, u, &xo, nullptr),
            "ekf_process");
        return xo;
      },
      py::arg("x"), py::arg("dt_s"), py::arg("thrust_rtn"), py::arg("config") = EkfConfig{},
      "Process map f(x, dt, u) (RK4)");
  m.def(
      "ekf_jacobian",
      [](const EkfVec& x, double dt_s, const Vec3& u, const EkfConfig& c) {
        EkfVec xo;
        EkfMat phi;
        raise_if_error(
            ekf_propagate(checked_config(c, "ekf_jacobian"), x, dt_s, u, &xo, &phi),
            "ekf_jacobian");
        return phi;
      },
      py::arg("x"), py::arg("dt_s"), py::arg("thrust_rtn"), py::arg("config") = EkfConfig{},
      "Jacobian F = df/dx of the process map (RK4-integrated STM)");
  m.def(
      "ekf_dynamics",
      [](const EkfVec& x, const Vec3& u, const EkfConfig& c) {
        EkfVec xdot;
        EkfMatTop a;
        ekf_dynamics(checked_config(c, "ekf_dynamics"), x, u, &xdot, &a);
        return py::make_tuple(xdot, a);
      },
      py::arg("x"), py::arg("thrust_rtn"), py::arg("config") = EkfConfig{},
      "Continuous dynamics: (xdot (9,), top 6 rows of A = dxdot/dx (6, 9))");
  m.def(
      "ekf_process_noise",
      [](double dt_s, const EkfConfig& c) {
        return ekf_process_noise(checked_config(c, "ekf_process_noise"), dt_s);
      },
      py::arg("dt_s"), py::arg("config") = EkfConfig{}, "Process noise Q(dt) (9, 9)");
  m.def(
      "ekf_measurement_noise",
      [](const EkfConfig& c) {
        return ekf_measurement_noise(checked_config(c, "ekf_measurement_noise"));
      },
      py::arg("config") = EkfConfig{}, "GNSS measurement noise R (6, 6)");
  m.def("ekf_thrust_rtn", &ekf_thrust_rtn, py::arg("thrust_cmd_rtn"), py::arg("bias"),
        "Achieved RTN thrust acceleration for a command and pointing bias (b1, b2) [rad]");

  // ---- the filter -----------------------------------------------------------------------------
  py::class_<Ekf>(m, "Ekf",
                  "Onboard EKF: init(config), reset(x0, P0, t0_ns), then predict(t_ns, "
                  "thrust_cmd_rtn) / update_gnss(t_ns, r, v). Time: int64 ns since the epoch.")
      .def(py::init<>())
      .def(py::init([](const EkfConfig& c) {
             Ekf e;
             raise_if_error(e.init(checked_config(c, "Ekf")), "Ekf");
             return e;
           }),
           py::arg("config"))
      .def(
          "init",
          [](Ekf& e, const EkfConfig& c) {
            raise_if_error(e.init(checked_config(c, "Ekf.init")), "Ekf.init");
          },
          py::arg("config"))
      .def(
          "reset",
          [](Ekf& e, const EkfVec& x0, const EkfMat& P0, std::int64_t t0_ns) {
            raise_reset(e.reset(x0, P0, t0_ns));
          },
          py::arg("x0"), py::arg("P0"), py::arg("t0_ns") = 0)
      .def(
          "predict",
          [](Ekf& e, std::int64_t t_ns, const Vec3& u) { raise_predict(e.predict(t_ns, u), e); },
          py::arg("t_ns"), py::arg("thrust_cmd_rtn") = Vec3::Zero(),
          "Propagate to t_ns with the RTN thrust acceleration command [m/s^2] held")
      .def(
          "update_gnss",
          [](Ekf& e, std::int64_t t_ns, const Vec3& r, const Vec3& v) {
            const Status s = e.update_gnss(GnssMeasurement{t_ns, r, v});
            if (s == Status::kBadDuration) {
              throw InputError("Ekf.update_gnss: t_ns must equal time_ns(); predict() first");
            }
            if (e.last_update() == EkfUpdateResult::kNotReady) {
              throw InputError("Ekf.update_gnss: no state; call reset() first");
            }
            return e.last_update();  // accepted | gated | non_finite | numerical: counted
          },
          py::arg("t_ns"), py::arg("r_eci"), py::arg("v_eci"))
      .def_property_readonly("state", &Ekf::state)
      .def_property_readonly("covariance", &Ekf::covariance)
      .def_property_readonly("time_ns", &Ekf::time_ns)
      .def_property_readonly("ready", &Ekf::ready)
      .def_property_readonly("config", &Ekf::config)
      .def_property_readonly("counters", &Ekf::counters)
      .def_property_readonly("last_update", &Ekf::last_update)
      .def_property_readonly("last_nis", &Ekf::last_nis)
      .def_property_readonly("pointing_bias", &Ekf::pointing_bias, "(b1, b2) [rad]")
      .def_property_readonly("pointing_bias_sigma", &Ekf::pointing_bias_sigma, "1 sigma [rad]")
      .def_property_readonly("drag_scale", &Ekf::drag_scale)
      .def("cartesian", &Ekf::cartesian)
      .def("mean_elements",
           [](const Ekf& e) {
             MeanElements me;
             raise_if_error(e.mean_elements(&me), "Ekf.mean_elements");
             return me;
           })
      .def(
          "run_batch",
          [](Ekf& e, const TimeArray& t, const Array& thrust, const Array& meas,
             const BoolArray& valid) {
            const py::ssize_t n = check_batch(t, thrust, meas, valid);
            py::array_t<double> xs({n, static_cast<py::ssize_t>(kEkfStateDim)});
            py::array_t<double> ps({n, static_cast<py::ssize_t>(kEkfStateDim),
                                    static_cast<py::ssize_t>(kEkfStateDim)});
            py::array_t<double> nis(n);
            py::array_t<int> res(n);
            auto xo = xs.mutable_unchecked<2>();
            auto po = ps.mutable_unchecked<3>();
            auto no = nis.mutable_unchecked<1>();
            auto ro = res.mutable_unchecked<1>();
            const auto tt = t.unchecked<1>();
            const auto uu = thrust.unchecked<2>();
            const auto zz = meas.unchecked<2>();
            const auto vv = valid.unchecked<1>();
            for (py::ssize_t k = 0; k < n; ++k) {
              raise_predict(e.predict(tt(k), Vec3(uu(k, 0), uu(k, 1), uu(k, 2))), e);
              double nis_k = std::numeric_limits<double>::quiet_NaN();
              EkfUpdateResult r = EkfUpdateResult::kNone;
              if (vv(k)) {
                const GnssMeasurement g{tt(k), Vec3(zz(k, 0), zz(k, 1), zz(k, 2)),
                                        Vec3(zz(k, 3), zz(k, 4), zz(k, 5))};
                (void)e.update_gnss(g);
                r = e.last_update();
                if (r == EkfUpdateResult::kAccepted || r == EkfUpdateResult::kGated) {
                  nis_k = e.last_nis();
                }
              }
              const EkfVec& x = e.state();
              const EkfMat& P = e.covariance();
              for (int i = 0; i < kEkfStateDim; ++i) {
                xo(k, i) = x(i);
                for (int j = 0; j < kEkfStateDim; ++j) po(k, i, j) = P(i, j);
              }
              no(k) = nis_k;
              ro(k) = static_cast<int>(r);
            }
            py::dict out;
            out["x"] = xs;
            out["P"] = ps;
            out["nis"] = nis;
            out["result"] = res;
            return out;
          },
          py::arg("t_ns"), py::arg("thrust_rtn"), py::arg("meas"), py::arg("meas_valid"),
          "For each k: predict(t_ns[k], thrust_rtn[k]), then update_gnss(meas[k]) when "
          "meas_valid[k]. Returns dict x (N, 9), P (N, 9, 9), nis (N,; NaN when no NIS), "
          "result (N,; int(EkfUpdateResult)) of the posteriors.")
      .def(
          "time_cycles",
          [](Ekf& e, const TimeArray& t, const Array& thrust, const Array& meas) {
            const py::ssize_t n = t.ndim() == 1 ? t.shape(0) : 0;
            if (n == 0 || thrust.ndim() != 2 || thrust.shape(0) != n || thrust.shape(1) != 3 ||
                meas.ndim() != 2 || meas.shape(0) != n || meas.shape(1) != 6) {
              throw InputError("Ekf.time_cycles: need t_ns (N,), thrust_rtn (N, 3), meas (N, 6)");
            }
            const auto tt = t.unchecked<1>();
            const auto uu = thrust.unchecked<2>();
            const auto zz = meas.unchecked<2>();
            Status worst = Status::kOk;
            const auto t0 = std::chrono::steady_clock::now();
            for (py::ssize_t k = 0; k < n; ++k) {
              const Status sp = e.predict(tt(k), Vec3(uu(k, 0), uu(k, 1), uu(k, 2)));
              const Status su = e.update_gnss(GnssMeasurement{
                  tt(k), Vec3(zz(k, 0), zz(k, 1), zz(k, 2)), Vec3(zz(k, 3), zz(k, 4), zz(k, 5))});
              if (!ok(sp)) worst = sp;
              if (!ok(su)) worst = su;
            }
            const auto t1 = std::chrono::steady_clock::now();
            raise_if_error(worst, "Ekf.time_cycles");
            return std::chrono::duration<double>(t1 - t0).count();
          },
          py::arg("t_ns"), py::arg("thrust_rtn"), py::arg("meas"),
          "Benchmark: N predict+update cycles in one native loop (no Python in between); "
          "returns the elapsed wall time [s] of the loop (steady_clock)");
}

}  // namespace cubecorr::bind
