// Fixed-size Eigen aliases shared by the flight core. Fixed sizes keep everything on the stack.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products

namespace cubecorr {

using Vec3 = Eigen::Matrix<double, 3, 1>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat3 = Eigen::Matrix<double, 3, 3>;
using Mat63 = Eigen::Matrix<double, 6, 3>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

}  // namespace cubecorr
