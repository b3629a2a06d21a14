// Truth-model environment: ephemerides, atmospheres, SRP with shadow, third-body gravity.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "bind_common.hpp"
#include "ephemeris.hpp"
#include "harris_priester.hpp"
#include "solar_radiation.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

void bind_environment(py::module_& m) {
  m.attr("AU") = sim::kAu;
  m.attr("MU_SUN") = sim::kMuSun;
  m.attr("MU_MOON") = sim::kMuMoon;
  m.attr("JD_J2000") = sim::kJdJ2000;
  m.attr("SOLAR_PRESSURE_1AU") = sim::kSolarPressure1Au;
  m.def("sun_position_eci", &sim::sun_position_eci, py::arg("jd_tt"),
        "Geocentric Sun position, EME2000 [m] (Montenbruck & Gill §3.3.2)");
  m.def("moon_position_eci", &sim::moon_position_eci, py::arg("jd_tt"),
        "Geocentric Moon position, EME2000 [m] (Montenbruck & Gill §3.3.2)");
  m.def("ellipsoid_height", &sim::ellipsoid_height, py::arg("r_eci"));
  m.def("harris_priester_density", &sim::harris_priester_density, py::arg("r_eci"),
        py::arg("r_sun_eci"), py::arg("n") = sim::kHarrisPriesterPolarExponent);
  m.def(
      "harris_priester_min_max",
      [](double h_m) {
        double lo = 0.0, hi = 0.0;
        sim::harris_priester_min_max(h_m, &lo, &hi);
        return py::make_tuple(lo, hi);
      },
      py::arg("h_m"));
  m.def("sunlit_fraction", &sim::sunlit_fraction, py::arg("r_eci"), py::arg("r_sun_eci"));
  m.def("srp_acceleration", &sim::srp_acceleration, py::arg("r_eci"), py::arg("r_sun_eci"),
        py::arg("cr_area_over_mass"));
  m.def("third_body_acceleration", &sim::third_body_acceleration, py::arg("r_eci"),
        py::arg("s_eci"), py::arg("mu_body"));
}

}  // namespace cubecorr::bind
