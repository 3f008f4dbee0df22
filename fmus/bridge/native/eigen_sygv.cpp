/*
 * The span's generalized symmetric-definite eigenproblem K v = lambda M v, by Eigen 3.4
 * (GeneralizedSelfAdjointEigenSolver: Cholesky M = L L^T, the standard problem of
 * L^-1 K L^-T by Householder tridiagonalisation and implicit symmetric QR, v = L^-T y; the
 * reduction LAPACK's dsygv performs). Eigen is header-only and bundled in sources/eigen
 * (MPL 2.0, sources/eigen/COPYING.MPL2), so the FMU builds from its sources alone.
 *
 * The only C++ in the FMU: one function with C linkage, called once at initialisation.
 */
#if defined(__GNUC__) && !defined(__clang__)
/* GCC's -Wmaybe-uninitialized misfires inside Eigen's products (a known false positive of
   GCC 12+ on Eigen 3.4); nothing of ours is silenced. */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

#include "model.h"

extern "C" int tb_sygv(int n, const double *K, const double *M, double *lambda, double *V) {
    try {
        // Row-major input read as column-major is the transpose: K and M are symmetric.
        Eigen::Map<const Eigen::MatrixXd> k(K, n, n), m(M, n, n);
        Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> solver(
            k, m, Eigen::ComputeEigenvectors | Eigen::Ax_lBx);
        if (solver.info() != Eigen::Success) return 1;
        const Eigen::VectorXd &values = solver.eigenvalues();  // ascending
        const Eigen::MatrixXd &vectors = solver.eigenvectors();  // M-normalised columns
        for (int i = 0; i < n; i++) {
            lambda[i] = values(i);
            for (int j = 0; j < n; j++) V[i * n + j] = vectors(i, j);
        }
        return 0;
    } catch (...) {  // bad_alloc: nothing may leave a C entry point
        return 1;
    }
}
