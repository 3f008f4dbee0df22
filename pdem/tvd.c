/* The GPDEE's TVD stepper (pdem/gpdee.py) as one compiled loop over the analysis steps.
 *
 * It performs, row by row, the arithmetic of gpdee._Stepper.step and of the time loop of
 * gpdee.solve (the same operations in the same order, compiled without contraction into
 * fused multiply-adds) on each row's support only (TAIL_FLOOR), so it equals the NumPy
 * stepper to round-off (tests/pdem/test_gpdee_kernel.py). Loaded by pdem/kernel.py through
 * ctypes.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

/* the limiters, numbered as pdem.kernel.LIMITER_CODES */
enum { SUPERBEE = 0, MINMOD = 1, VAN_LEER = 2, UPWIND = 3, LAX_WENDROFF = 4 };

static inline double min2(double a, double b) { return a < b ? a : b; }
static inline double max2(double a, double b) { return a > b ? a : b; }

static inline double limiter(double r, int kind)
{
    double o;
    switch (kind) {
    case SUPERBEE: /* clip(max(min(2r, 1), r), 0, 2), as gpdee._superbee */
        o = max2(min2(2.0 * r, 1.0), r);
        return min2(max2(o, 0.0), 2.0);
    case MINMOD:
        return max2(min2(r, 1.0), 0.0);
    case VAN_LEER:
        return (r + fabs(r)) / (fabs(r) + 1.0);
    case UPWIND:
        return 0.0;
    default: /* LAX_WENDROFF */
        return 1.0;
    }
}

/* The density below which an edge cell of a row's support is set to zero: 1e-30 of the
 * initial peak 1/dx. Without it the support creeps over the whole grid with values down to
 * the underflow (a cell's neighbours feed it every sub-step); with it the row's work is its
 * support of a few tens of cells. What is dropped is below 1e-28 of the density's peak,
 * far below the round-off of the sum over the points. */
#define TAIL_FLOOR 1e-30

/* One sub-step of one row: s holds the g nodes p_j = s[j + 2] between two zero ghosts on
 * each side (length g + 4), nonzero only for j in [*lo, *hi]; d and flux are work buffers
 * of g + 3 and g + 1 values. A node changes only if one of p_{j−2} … p_{j+2} is nonzero, so
 * the update runs over [lo − 2, hi + 2]; the other nodes would get exactly zero increments. */
static void step_row(double *s, int g, double c, int kind, double floor, int *lo, int *hi,
                     double *d, double *flux)
{
    const int j0 = *lo - 2 > 0 ? *lo - 2 : 0;
    const int j1 = *hi + 2 < g - 1 ? *hi + 2 : g - 1;
    for (int j = j0; j <= j1 + 3; ++j)
        d[j] = s[j + 1] - s[j];
    const int pos = c >= 0.0;
    for (int j = j0; j <= j1 + 1; ++j) { /* den = d[j + 1], Δ_{j−½} of node j */
        const double den = d[j + 1];
        const double num = pos ? d[j] : d[j + 2];
        const double r = den != 0.0 ? num / den : 1.0;
        flux[j] = limiter(r, kind) * den;
    }
    const double ac = fabs(c);
    const double lim = 0.5 * (ac - c * c);
    const double up = 0.5 * (c - ac);
    const double down = 0.5 * (c + ac);
    double *p = s + 2;
    for (int j = j0; j <= j1; ++j) {
        double q = p[j];
        q -= (flux[j + 1] - flux[j]) * lim;
        q -= d[j + 2] * up;
        q -= d[j + 1] * down;
        p[j] = q;
    }
    int a = j0, b = j1;
    while (a <= b && fabs(p[a]) < floor)
        p[a++] = 0.0;
    while (b >= a && fabs(p[b]) < floor)
        p[b--] = 0.0;
    *lo = a;
    *hi = b;
}

/* The support [lo, hi] of a row (lo > hi when it is empty). */
static void support(const double *p, int g, int *lo, int *hi)
{
    int a = 0, b = g - 1;
    while (a <= b && p[a] == 0.0)
        ++a;
    while (b >= a && p[b] == 0.0)
        --b;
    *lo = a;
    *hi = b;
}

/* Advance m rows through n_steps analysis steps and add Σ_i P_i p_i(t_k) to pdf[k] for
 * k = 1 … n_steps − 1.
 *
 *   state  (m, g + 4) row-major, the densities at t_0 (ghosts zero), advanced in place
 *   rates  (m, n_steps) row-major, Ẋ of every row at every analysis time
 *   n_sub  (n_steps − 1) sub-steps of each analysis step
 *   dt     (n_steps − 1) the analysis steps
 *   prob   (m) the rows' probabilities
 *   pdf    (n_steps, g) row-major, accumulated
 *
 * Returns 0, −1 if the work buffers cannot be allocated, or k + 1 when a Courant number
 * exceeds 1 in step k (then *cmax_out holds it and nothing of step k was applied).
 */
int tvd_advance(int64_t m, int64_t n_steps, int64_t g, double *state, const double *rates,
                const int64_t *n_sub, const double *dt, double dx, const double *prob,
                int kind, double *pdf, double *cmax_out)
{
    double *d = malloc(sizeof(double) * (size_t)(g + 3));
    double *flux = malloc(sizeof(double) * (size_t)(g + 1));
    double *c = malloc(sizeof(double) * (size_t)(m > 0 ? m : 1));
    int *lo = malloc(sizeof(int) * (size_t)(m > 0 ? m : 1));
    int *hi = malloc(sizeof(int) * (size_t)(m > 0 ? m : 1));
    const double floor = TAIL_FLOOR / dx;
    int rc = 0;
    if (!d || !flux || !c || !lo || !hi) {
        rc = -1;
        goto done;
    }
    for (int64_t i = 0; i < m; ++i)
        support(state + i * (g + 4) + 2, (int)g, lo + i, hi + i);
    for (int64_t k = 0; k + 1 < n_steps; ++k) {
        const int64_t ms = n_sub[k];
        const double lam = dt[k] / (double)ms / dx;
        for (int64_t sub = 0; sub < ms; ++sub) {
            const double frac = (double)sub / (double)ms;
            double cmax = 0.0;
            for (int64_t i = 0; i < m; ++i) {
                const double a0 = rates[i * n_steps + k], a1 = rates[i * n_steps + k + 1];
                c[i] = lam * (a0 + (a1 - a0) * frac);
                cmax = max2(cmax, fabs(c[i]));
            }
            if (cmax > 1.0) {
                *cmax_out = cmax;
                rc = (int)(k + 1);
                goto done;
            }
            for (int64_t i = 0; i < m; ++i)
                if (lo[i] <= hi[i])
                    step_row(state + i * (g + 4), (int)g, c[i], kind, floor, lo + i, hi + i,
                             d, flux);
        }
        double *out = pdf + (k + 1) * g;
        for (int64_t i = 0; i < m; ++i) {
            const double *p = state + i * (g + 4) + 2;
            const double w = prob[i];
            for (int j = lo[i]; j <= hi[i]; ++j)
                out[j] += w * p[j];
        }
    }
done:
    free(d);
    free(flux);
    free(c);
    free(lo);
    free(hi);
    return rc;
}
