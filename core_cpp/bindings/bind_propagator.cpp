// Truth propagator (core_cpp/sim): gravity model, force model, options, the Propagator class and
// the one-shot propagate / propagate_many helpers. Non-ok statuses become InputError. The GIL is
// released while the integrator runs, so Python threads can propagate in parallel.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <sstream>
#include <string>
#include <vector>

#include "bind_common.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/gravity_zonal.hpp"
#include "propagator.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

namespace {

using sim::ForceModel;
using sim::Propagator;
using sim::PropagatorOptions;
using sim::PropagatorStats;

using GridArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// Scenario TOML spelling -> enum ("point" | "j2" | "j2-j6"; "j2_j6" accepted too).
GravityModel gravity_from_name(const std::string& name) {
  if (name == "point") return GravityModel::kPoint;
  if (name == "j2") return GravityModel::kJ2Only;
  if (name == "j2-j6" || name == "j2_j6") return GravityModel::kJ2J6;
  throw InputError("environment.gravity must be one of \"point\", \"j2\", \"j2-j6\"; got \"" +
                   name + "\"");
}

// Propagate through a 1-D grid and return an (N, 6) array of [r_eci, v_eci] rows.
py::array_t<double> run_grid(Propagator& prop, const GridArray& t_grid, const char* context) {
  if (t_grid.ndim() != 1) throw InputError(std::string(context) + ": t_grid must be 1-D");
  const auto n = static_cast<std::size_t>(t_grid.shape(0));
  std::vector<CartesianState> states(n);
  Status s = Status::kOk;
  {
    py::gil_scoped_release release;
    s = prop.propagate_through(t_grid.data(), n, states.data());
  }
  raise_if_error(s, context);
  py::array_t<double> out({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(6)});
  auto o = out.mutable_unchecked<2>();
  for (std::size_t k = 0; k < n; ++k) {
    const auto i = static_cast<py::ssize_t>(k);
    for (int j = 0; j < 3; ++j) {
      o(i, j) = states[k].r_eci(j);
      o(i, j + 3) = states[k].v_eci(j);
    }
  }
  return out;
}

std::string stats_repr(const PropagatorStats& st) {
  std::ostringstream os;
  os << "PropagatorStats(steps_accepted=" << st.steps_accepted
     << ", steps_rejected=" << st.steps_rejected << ", rhs_evals=" << st.rhs_evals << ")";
  return os.str();
}

}  // namespace

void bind_propagator(py::module_& m) {
  py::enum_<GravityModel>(m, "GravityModel",
                          "Truth gravity: point mass, + J2, or + J2..J6 (EGM2008 zonals)")
      .value("point", GravityModel::kPoint)
      .value("j2", GravityModel::kJ2Only)
      .value("j2_j6", GravityModel::kJ2J6);
  m.def("gravity_model_from_name", &gravity_from_name, py::arg("name"),
        "Scenario spelling \"point\" | \"j2\" | \"j2-j6\" -> GravityModel (InputError otherwise)");
  m.def("zonal_degree", &zonal_degree, py::arg("gravity"));
  m.def(
      "zonal_acceleration",
      [](const Vec3& r_eci, int max_degree, double mu, double r_ref) {
        return zonal_acceleration(r_eci, max_degree, mu, r_ref);
      },
      py::arg("r_eci"), py::arg("max_degree"), py::arg("mu") = kMuEarth,
      py::arg("r_ref") = kREarth, "Gravity acceleration [m/s^2, ECI], point mass + J2..J_max");
  m.def(
      "zonal_potential",
      [](const Vec3& r_eci, int max_degree, double mu, double r_ref) {
        return zonal_potential(r_eci, max_degree, mu, r_ref);
      },
      py::arg("r_eci"), py::arg("max_degree"), py::arg("mu") = kMuEarth,
      py::arg("r_ref") = kREarth, "Potential U [m^2/s^2] with a = +grad U");

  py::enum_<sim::DragModel>(m, "DragModel", "Truth drag model")
      .value("none", sim::DragModel::kNone)
      .value("exponential", sim::DragModel::kExponential)
      .value("harris_priester", sim::DragModel::kHarrisPriester);

  py::class_<sim::ThrustArc>(m, "ThrustArc",
                             "Finite burn arc: constant thrust along a fixed RTN direction")
      .def(py::init<>())
      .def_readwrite("active", &sim::ThrustArc::active)
      .def_readwrite("inertial", &sim::ThrustArc::inertial, "dir_rtn is a fixed ECI direction")
      .def_readwrite("dir_rtn", &sim::ThrustArc::dir_rtn, "unit direction in RTN")
      .def_readwrite("thrust_n", &sim::ThrustArc::thrust_n, "[N]")
      .def_readwrite("isp_s", &sim::ThrustArc::isp_s, "[s]")
      .def_readwrite("t_start_s", &sim::ThrustArc::t_start_s, "[s since epoch]")
      .def_readwrite("mass_start_kg", &sim::ThrustArc::mass_start_kg, "[kg]");

  py::class_<ForceModel>(m, "ForceModel", "Truth force model of the propagator")
      .def(py::init<const ForceModel&>(), py::arg("other"), "copy")
      .def(py::init([](GravityModel g, const Vec3& a_rtn, double mu, double r_ref) {
             ForceModel f;
             f.gravity = g;
             f.accel_rtn_mps2 = a_rtn;
             f.mu = mu;
             f.r_ref = r_ref;
             return f;
           }),
           py::arg("gravity") = GravityModel::kJ2J6, py::arg("accel_rtn_mps2") = Vec3::Zero(),
           py::arg("mu") = kMuEarth, py::arg("r_ref") = kREarth)
      .def_readwrite("gravity", &ForceModel::gravity)
      .def_readwrite("accel_rtn_mps2", &ForceModel::accel_rtn_mps2,
                     "constant acceleration [m/s^2] in the instantaneous RTN frame")
      .def_readwrite("mu", &ForceModel::mu, "gravitational parameter [m^3/s^2]")
      .def_readwrite("r_ref", &ForceModel::r_ref, "zonal reference radius [m]")
      .def_readwrite("drag", &ForceModel::drag)
      .def_readwrite("srp", &ForceModel::srp)
      .def_readwrite("third_body", &ForceModel::third_body, "Sun and Moon point masses")
      .def_readwrite("mass_kg", &ForceModel::mass_kg, "mass outside thrust arcs [kg]")
      .def_readwrite("area_m2", &ForceModel::area_m2, "cross-section [m^2]")
      .def_readwrite("cd", &ForceModel::cd)
      .def_readwrite("cr", &ForceModel::cr)
      .def_readwrite("jd_tt_epoch", &ForceModel::jd_tt_epoch, "TT Julian date of t = 0")
      .def_readwrite("hp_exponent", &ForceModel::hp_exponent)
      .def_readwrite("arc", &ForceModel::arc)
      .def(
          "acceleration",
          [](const ForceModel& f, const Vec3& r, const Vec3& v, double t_s) {
            return sim::force_acceleration(f, t_s, r, v);
          },
          py::arg("r_eci"), py::arg("v_eci"), py::arg("t_s") = 0.0,
          "Total acceleration [m/s^2, ECI] at time t [s] and state (r, v)")
      .def("mass_at", &sim::mass_at, py::arg("t_s"), "mass [kg] at time t [s]")
      .def(
          "check",
          [](const ForceModel& f) { raise_if_error(sim::check_force_model(f), "ForceModel"); },
          "raise InputError unless the parameters are valid");

  py::class_<PropagatorOptions>(m, "PropagatorOptions",
                                "DOP853 tolerances and step budget (see propagator.hpp)")
      .def(py::init([](double rtol, double atol, long max_steps) {
             return PropagatorOptions{rtol, atol, max_steps};
           }),
           py::arg("rtol") = PropagatorOptions{}.rtol, py::arg("atol") = PropagatorOptions{}.atol,
           py::arg("max_steps") = PropagatorOptions{}.max_steps)
      .def_readwrite("rtol", &PropagatorOptions::rtol)
      .def_readwrite("atol", &PropagatorOptions::atol)
      .def_readwrite("max_steps", &PropagatorOptions::max_steps);

  py::class_<PropagatorStats>(m, "PropagatorStats", "Integrator counters since reset")
      .def(py::init<>())
      .def_readonly("steps_accepted", &PropagatorStats::steps_accepted)
      .def_readonly("steps_rejected", &PropagatorStats::steps_rejected)
      .def_readonly("rhs_evals", &PropagatorStats::rhs_evals)
      .def("__repr__", &stats_repr);

  py::class_<Propagator>(m, "Propagator",
                         "Cartesian truth propagator (DOP853). reset(), then propagate_to() "
                         "any time, forward or backward.")
      .def(py::init<const ForceModel&, const PropagatorOptions&>(),
           py::arg("force") = ForceModel{}, py::arg("options") = PropagatorOptions{})
      .def(
          "reset",
          [](Propagator& p, const CartesianState& s, double t0_s) {
            raise_if_error(p.reset(s, t0_s), "Propagator.reset");
          },
          py::arg("state"), py::arg("t0_s") = 0.0)
      .def(
          "reset",
          [](Propagator& p, const Vec3& r_eci, const Vec3& v_eci, double t0_s) {
            raise_if_error(p.reset(CartesianState{r_eci, v_eci}, t0_s), "Propagator.reset");
          },
          py::arg("r_eci"), py::arg("v_eci"), py::arg("t0_s") = 0.0)
      .def(
          "propagate_to",
          [](Propagator& p, double t_s) {
            Status s = Status::kOk;
            {
              py::gil_scoped_release release;
              s = p.propagate_to(t_s);
            }
            raise_if_error(s, "Propagator.propagate_to");
          },
          py::arg("t_s"))
      .def(
          "propagate_through",
          [](Propagator& p, const GridArray& t_grid) {
            return run_grid(p, t_grid, "Propagator.propagate_through");
          },
          py::arg("t_grid"),
          "States at the monotonic times t_grid [s] as an (N, 6) array [r, v], one sweep, "
          "dense output between steps")
      .def(
          "interpolate",
          [](Propagator& p, double t_s) {
            CartesianState s;
            raise_if_error(p.interpolate(t_s, &s), "Propagator.interpolate");
            return s;
          },
          py::arg("t_s"), "Dense output inside the last accepted step")
      .def(
          "change_force_model",
          [](Propagator& p, const ForceModel& f) {
            raise_if_error(p.change_force_model(f), "Propagator.change_force_model");
          },
          py::arg("force"), "switch the force model now and restart from the current state")
      .def("state", &Propagator::state)
      .def("time", &Propagator::time)
      .def("stats", &Propagator::stats)
      .def_property_readonly("force", &Propagator::force_model)
      .def_property_readonly("options", &Propagator::options);

  m.def(
      "propagate",
      [](const Vec3& r_eci, const Vec3& v_eci, double duration_s, const ForceModel& force,
         const PropagatorOptions& options) {
        CartesianState out;
        PropagatorStats st;
        Status s = Status::kOk;
        {
          py::gil_scoped_release release;
          s = sim::propagate(CartesianState{r_eci, v_eci}, duration_s, force, options, &out, &st);
        }
        raise_if_error(s, "propagate");
        return py::make_tuple(out.r_eci, out.v_eci, st);
      },
      py::arg("r_eci"), py::arg("v_eci"), py::arg("duration_s"), py::arg("force") = ForceModel{},
      py::arg("options") = PropagatorOptions{},
      "Propagate (r [m], v [m/s]) over duration_s >= 0 [s]; returns (r, v, stats)");

  m.def(
      "propagate_many",
      [](const Vec3& r0, const Vec3& v0, const GridArray& t_grid, const ForceModel& force,
         const PropagatorOptions& options) {
        if (t_grid.ndim() != 1) throw InputError("propagate_many: t_grid must be 1-D");
        const double* t = t_grid.data();
        for (py::ssize_t k = 0; k < t_grid.shape(0); ++k) {
          if (!(t[k] >= 0.0)) {
            throw InputError("propagate_many: t_grid must hold finite times >= 0 s (seconds "
                             "since the initial state)");
          }
          if (k > 0 && t[k] < t[k - 1]) {
            throw InputError("propagate_many: t_grid must be sorted in increasing order");
          }
        }
        Propagator prop(force, options);
        raise_if_error(prop.reset(CartesianState{r0, v0}, 0.0), "propagate_many");
        return run_grid(prop, t_grid, "propagate_many");
      },
      py::arg("r0"), py::arg("v0"), py::arg("t_grid"), py::arg("force") = ForceModel{},
      py::arg("options") = PropagatorOptions{},
      "States at the sorted times t_grid [s since (r0, v0)], (N, 6) array [r, v]. One "
      "integration to t_grid[-1]; samples come from the order-7 dense output of the step that "
      "contains them, so the steps (and the final state) are those of propagate() to the end.");
}

}  // namespace cubecorr::bind
