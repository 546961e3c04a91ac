#include "at/covariance.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <sstream>

namespace at {
namespace {

Status check_common(const Eigen::MatrixXd& C, const CovarianceTolerance& tol) {
  std::ostringstream os;
  os.precision(10);
  if (C.rows() != C.cols()) {
    os << "matrix is " << C.rows() << "x" << C.cols() << ", not square";
    return Error{os.str()};
  }
  if (C.size() == 0) return Error{"matrix is empty"};
  for (int j = 0; j < C.cols(); ++j) {
    for (int i = 0; i < C.rows(); ++i) {
      if (!std::isfinite(C(i, j))) {
        os << "entry (" << i << "," << j << ") is " << C(i, j) << ", not a finite number";
        return Error{os.str()};
      }
    }
  }
  const double scale = C.cwiseAbs().maxCoeff();
  double worst = 0.0;
  int wi = 0, wj = 0;
  for (int j = 0; j < C.cols(); ++j) {
    for (int i = 0; i < j; ++i) {
      const double gap = std::abs(C(i, j) - C(j, i));
      if (gap > worst) worst = gap, wi = i, wj = j;
    }
  }
  if (worst > tol.symmetry * scale) {
    os << "matrix is not symmetric: entry (" << wi << "," << wj << ") is " << C(wi, wj)
       << " but (" << wj << "," << wi << ") is " << C(wj, wi);
    return Error{os.str()};
  }
  return {};
}

}  // namespace

Status check_covariance(const Eigen::MatrixXd& C, const CovarianceTolerance& tol) {
  if (Status s = check_common(C, tol); !s) return Error{"covariance " + s.message()};
  const Eigen::VectorXd lambda =
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(0.5 * (C + C.transpose()), Eigen::EigenvaluesOnly)
          .eigenvalues();
  const double lmax = std::max(lambda.maxCoeff(), std::numeric_limits<double>::min());
  if (lambda.minCoeff() < -tol.negative_eigenvalue * lmax) {
    std::ostringstream os;
    os.precision(10);
    os << "covariance is not positive semi-definite: it has the negative eigenvalue "
       << lambda.minCoeff();
    return Error{os.str()};
  }
  return {};
}

Status check_positive_definite(const Eigen::MatrixXd& C, const CovarianceTolerance& tol) {
  if (Status s = check_common(C, tol); !s) return Error{"information " + s.message()};
  const Eigen::VectorXd lambda =
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(0.5 * (C + C.transpose()), Eigen::EigenvaluesOnly)
          .eigenvalues();
  if (!(lambda.minCoeff() > 0.0)) {
    std::ostringstream os;
    os.precision(10);
    os << "information matrix is not positive definite: its smallest eigenvalue is "
       << lambda.minCoeff();
    return Error{os.str()};
  }
  return {};
}

}  // namespace at
