/*
 * The equations of the car (see model.h and fmus/vehicle/README.md).
 *
 * Every spring-damper joins a point of an upper body to a point of a lower body along y or z.
 * With small rotations its elongation is a row over the 27 DOFs q = (x, u_w), delta = B q, and
 * K = sum k B^T B, C = sum c B^T B. Partitioned into free (v) and wheelset (w) DOFs:
 *
 *     M xddot + C_vv xdot + K_vv x = -K_vw u_w - C_vw u_w dot
 *
 * and the forces of the wheelsets on the rail, per wheelset (Fy, Mx, Fz; Fz positive down):
 *
 *     F_s = f_static - S (K_wv x + K_ww u_w + C_wv xdot + C_ww u_w dot),  S = diag(1, 1, -1)
 *     F   = F_s + (-m_w ay, -J_wx aroll, +m_w az)
 *
 * Newmark-beta, average acceleration (beta = 1/4, gamma = 1/2; Bathe, Finite Element Procedures,
 * Table 9.3), folded with the excitation and the force map into one linear map of the state.
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define N_Q 27
#define N_SPRINGS 24
#define BETA 0.25
#define GAMMA 0.5

typedef struct {
    const char *name;
    size_t offset;
    const char *unit;
    int rule; /* 0: finite, 1: positive, 2: non-negative */
} ParamRule;

#define P_(name, unit, rule) {#name, offsetof(VehicleParams, name), unit, rule}
static const ParamRule PARAM_RULES[] = {
    P_(m_c, "kg", 1), P_(J_cx, "kg m^2", 1), P_(J_cy, "kg m^2", 1), P_(J_cz, "kg m^2", 1),
    P_(m_t, "kg", 1), P_(J_tx, "kg m^2", 1), P_(J_ty, "kg m^2", 1), P_(J_tz, "kg m^2", 1),
    P_(m_w, "kg", 1), P_(J_wx, "kg m^2", 1),
    P_(k1z, "N/m", 1), P_(k1y, "N/m", 1), P_(c1z, "N s/m", 2), P_(c1y, "N s/m", 2),
    P_(k2z, "N/m", 1), P_(k2y, "N/m", 1), P_(c2z, "N s/m", 2), P_(c2y, "N s/m", 2),
    P_(s, "m", 1), P_(d, "m", 1), P_(d1, "m", 1), P_(d2, "m", 1), P_(b, "m", 1),
    P_(h1, "m", 0), P_(h2, "m", 0), P_(h3, "m", 0), P_(L_c, "m", 1), P_(g, "m/s^2", 2),
};
#undef P_

int vehicle_check_params(const VehicleParams *p, char *message, size_t size) {
    size_t i;
    for (i = 0; i < sizeof(PARAM_RULES) / sizeof(PARAM_RULES[0]); i++) {
        const ParamRule *r = &PARAM_RULES[i];
        double value = *(const double *)((const char *)p + r->offset);
        if (!isfinite(value)) {
            snprintf(message, size, "%s must be finite, got %g %s", r->name, value, r->unit);
            return 1;
        }
        if (r->rule == 1 && !(value > 0.0)) {
            snprintf(message, size, "%s must be positive, got %.17g %s", r->name, value, r->unit);
            return 1;
        }
        if (r->rule == 2 && value < 0.0) {
            snprintf(message, size, "%s must be non-negative, got %.17g %s", r->name, value,
                     r->unit);
            return 1;
        }
    }
    if (!(p->d < p->s)) {
        snprintf(message, size,
                 "d must be smaller than s (wheelsets of the two bogies may not overlap), "
                 "got d = %.17g m, s = %.17g m", p->d, p->s);
        return 1;
    }
    if (!(p->s + p->d <= 0.5 * p->L_c)) {
        snprintf(message, size,
                 "L_c must be at least 2 (s + d) = %.17g m so that every wheelset is under the "
                 "car, got %.17g m", 2.0 * (p->s + p->d), p->L_c);
        return 1;
    }
    return 0;
}

/* Add to row[first..] the map from a body's DOFs to the displacement of its point r along
   direction dir (0: y, 1: z), times sign. A body (y, roll, yaw, z, pitch) moves its point r by
   u + omega x r: dy = Y - roll r_z + yaw r_x, dz = Z + roll r_y - pitch r_x. A wheelset
   (y, roll, z) has no yaw or pitch. */
static void add_point_row(double *row, int first, int n_dofs, const double r[3], int dir,
                          double sign) {
    if (n_dofs == 5) {
        if (dir == 0) {
            row[first + 0] += sign * 1.0;
            row[first + 1] += sign * -r[2];
            row[first + 2] += sign * r[0];
        } else {
            row[first + 1] += sign * r[1];
            row[first + 3] += sign * 1.0;
            row[first + 4] += sign * -r[0];
        }
    } else {
        if (dir == 0) {
            row[first + 0] += sign * 1.0;
            row[first + 1] += sign * -r[2];
        } else {
            row[first + 1] += sign * r[1];
            row[first + 2] += sign * 1.0;
        }
    }
}

/* Bodies: 0 car body, 1-2 bogies, 3-6 wheelsets; first DOF index in q and number of DOFs. */
static void body_dofs(int body, int *first, int *n_dofs) {
    if (body < 3) {
        *first = 5 * body;
        *n_dofs = 5;
    } else {
        *first = TB_N_FREE + 3 * (body - 3);
        *n_dofs = 3;
    }
}

static void add_spring(double B[N_SPRINGS][N_Q], double k[N_SPRINGS], double c[N_SPRINGS],
                       int *n, int a, const double r_a[3], int b, const double r_b[3], int dir,
                       double stiffness, double damping) {
    int first, n_dofs;
    body_dofs(a, &first, &n_dofs);
    add_point_row(B[*n], first, n_dofs, r_a, dir, 1.0);
    body_dofs(b, &first, &n_dofs);
    add_point_row(B[*n], first, n_dofs, r_b, dir, -1.0);
    k[*n] = stiffness;
    c[*n] = damping;
    (*n)++;
}

/* K_full, C_full (27 x 27) from the 24 springs (the order of kernel._springs). */
static void assemble(const VehicleParams *p, double K[N_Q][N_Q], double C[N_Q][N_Q]) {
    double B[N_SPRINGS][N_Q], k[N_SPRINGS], c[N_SPRINGS];
    int n = 0, i, j, l, side_i, bogie, ws;
    const double sides[2] = {1.0, -1.0};
    memset(B, 0, sizeof(B));
    for (bogie = 1; bogie <= 2; bogie++) { /* secondary: body - bogie, at the pivot */
        double x_t = bogie == 1 ? p->s : -p->s;
        for (side_i = 0; side_i < 2; side_i++) {
            double side = sides[side_i];
            double r_a[3] = {x_t, side * p->d2, -p->h1};
            double r_b[3] = {0.0, side * p->d2, p->h2};
            add_spring(B, k, c, &n, 0, r_a, bogie, r_b, 0, p->k2y, p->c2y);
            add_spring(B, k, c, &n, 0, r_a, bogie, r_b, 1, p->k2z, p->c2z);
        }
    }
    for (ws = 0; ws < 4; ws++) { /* primary: bogie - wheelset, at the wheelset centre height */
        int upper = ws < 2 ? 1 : 2;
        double dx = ws % 2 == 0 ? p->d : -p->d;
        for (side_i = 0; side_i < 2; side_i++) {
            double side = sides[side_i];
            double r_a[3] = {dx, side * p->d1, -p->h3};
            double r_b[3] = {0.0, side * p->d1, 0.0};
            add_spring(B, k, c, &n, upper, r_a, 3 + ws, r_b, 0, p->k1y, p->c1y);
            add_spring(B, k, c, &n, upper, r_a, 3 + ws, r_b, 1, p->k1z, p->c1z);
        }
    }
    for (i = 0; i < N_Q; i++) {
        for (j = 0; j < N_Q; j++) {
            double sk = 0.0, sc = 0.0;
            for (l = 0; l < N_SPRINGS; l++) {
                sk += B[l][i] * k[l] * B[l][j];
                sc += B[l][i] * c[l] * B[l][j];
            }
            K[i][j] = sk;
            C[i][j] = sc;
        }
    }
}

/* Inverse of an n x n matrix (n <= 15) by Gauss-Jordan elimination with partial pivoting.
   Returns 1 if the matrix is singular. */
static int invert15(double a[TB_N_FREE][TB_N_FREE], double inv[TB_N_FREE][TB_N_FREE]) {
    int n = TB_N_FREE, i, j, col, piv;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) inv[i][j] = i == j ? 1.0 : 0.0;
    for (col = 0; col < n; col++) {
        double best = fabs(a[col][col]), f;
        piv = col;
        for (i = col + 1; i < n; i++)
            if (fabs(a[i][col]) > best) {
                best = fabs(a[i][col]);
                piv = i;
            }
        if (!(best > 0.0) || !isfinite(best)) return 1;
        if (piv != col) {
            for (j = 0; j < n; j++) {
                double t = a[col][j];
                a[col][j] = a[piv][j];
                a[piv][j] = t;
                t = inv[col][j];
                inv[col][j] = inv[piv][j];
                inv[piv][j] = t;
            }
        }
        f = 1.0 / a[col][col];
        for (j = 0; j < n; j++) {
            a[col][j] *= f;
            inv[col][j] *= f;
        }
        for (i = 0; i < n; i++) {
            double r;
            if (i == col) continue;
            r = a[i][col];
            if (r == 0.0) continue;
            for (j = 0; j < n; j++) {
                a[i][j] -= r * a[col][j];
                inv[i][j] -= r * inv[col][j];
            }
        }
    }
    return 0;
}

int vehicle_set_step_size(VehicleModel *m, double h, char *message, size_t size) {
    enum { n = TB_N_FREE };
    const double a0 = 1.0 / (BETA * h * h), a1 = GAMMA / (BETA * h), a2 = 1.0 / (BETA * h);
    const double a3 = 1.0 / (2.0 * BETA) - 1.0, a4 = GAMMA / BETA - 1.0;
    const double a5 = 0.5 * h * (GAMMA / BETA - 2.0);
    double k_eff[n][n], S[n][n], hist[n][3 * n], T[3 * n][3 * n], P[3 * n][n];
    int i, j, l;
    if (!(isfinite(h) && h > 0.0)) {
        snprintf(message, size, "communicationStepSize must be positive and finite, got %g s", h);
        return 1;
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double mij = i == j ? m->mass[i] : 0.0;
            k_eff[i][j] = m->K[i][j] + a0 * mij + a1 * m->C[i][j];
            /* history terms: m_u = a0 M + a1 C, m_v = a2 M + a4 C, m_a = a3 M + a5 C */
            hist[i][j] = a0 * mij + a1 * m->C[i][j];
            hist[i][n + j] = a2 * mij + a4 * m->C[i][j];
            hist[i][2 * n + j] = a3 * mij + a5 * m->C[i][j];
        }
    if (invert15(k_eff, S)) {
        snprintf(message, size, "the effective stiffness K + a0 M + a1 C is singular for "
                 "communicationStepSize = %g s", h);
        return 1;
    }
    /* u' = Su s + S F;  a' = a0 (u' - u) - a2 v - a3 a;  v' = v + h ((1 - g) a + g a') */
    for (i = 0; i < n; i++) {
        for (j = 0; j < 3 * n; j++) {
            double su = 0.0;
            for (l = 0; l < n; l++) su += S[i][l] * hist[l][j];
            T[i][j] = su;
        }
        for (j = 0; j < n; j++) P[i][j] = S[i][j];
    }
    for (i = 0; i < n; i++) {
        for (j = 0; j < 3 * n; j++) {
            int blk = j / n, jj = j % n;
            double eye = jj == i ? 1.0 : 0.0;
            double coef = blk == 0 ? a0 : (blk == 1 ? a2 : a3);
            double sa = a0 * T[i][j] - coef * eye;
            double sv = (blk == 1 ? eye : 0.0) + (blk == 2 ? h * (1.0 - GAMMA) * eye : 0.0);
            T[2 * n + i][j] = sa;
            T[n + i][j] = sv + h * GAMMA * sa;
        }
        for (j = 0; j < n; j++) {
            P[2 * n + i][j] = a0 * P[i][j];
            P[n + i][j] = h * GAMMA * P[2 * n + i][j];
        }
    }
    /* state rows [T, P E] (45 x 69), force rows F_x [T, P E][0:30] + [0, F_w] (12 x 69) */
    for (i = 0; i < 3 * n; i++) {
        for (j = 0; j < 3 * n; j++) m->step_map[i][j] = T[i][j];
        for (j = 0; j < 24; j++) {
            double pe = 0.0;
            for (l = 0; l < n; l++) pe += P[i][l] * m->excitation_map[l][j];
            m->step_map[i][3 * n + j] = pe;
        }
    }
    for (i = 0; i < TB_N_WHEELSET; i++) {
        for (j = 0; j < TB_N_STEP_IN; j++) {
            double f = 0.0;
            for (l = 0; l < 2 * n; l++) f += m->force_map_x[i][l] * m->step_map[l][j];
            if (j >= 3 * n) f += m->force_map_w[i][j - 3 * n];
            m->step_map[3 * n + i][j] = f;
        }
    }
    for (i = 0; i < TB_N_STEP_OUT; i++)
        for (j = 0; j < TB_N_STEP_IN; j++) m->step_cols[j][i] = m->step_map[i][j];
    m->h = h;
    return 0;
}

int vehicle_init(VehicleModel *m, const VehicleParams *p, double h, char *message, size_t size) {
    double K[N_Q][N_Q], C[N_Q][N_Q];
    const double sign[3] = {1.0, 1.0, -1.0};
    int i, j;
    if (vehicle_check_params(p, message, size)) return 1;
    memset(m, 0, sizeof(*m));
    m->p = *p;
    assemble(p, K, C);
    for (i = 0; i < N_Q; i++) /* exact symmetry, as the NumPy kernel */
        for (j = 0; j < i; j++) {
            double k = 0.5 * (K[i][j] + K[j][i]), c = 0.5 * (C[i][j] + C[j][i]);
            K[i][j] = K[j][i] = k;
            C[i][j] = C[j][i] = c;
        }
    {
        const double body[5] = {p->m_c, p->J_cx, p->J_cz, p->m_c, p->J_cy};
        const double bogie[5] = {p->m_t, p->J_tx, p->J_tz, p->m_t, p->J_ty};
        for (i = 0; i < 5; i++) {
            m->mass[i] = body[i];
            m->mass[5 + i] = bogie[i];
            m->mass[10 + i] = bogie[i];
        }
    }
    for (i = 0; i < TB_N_FREE; i++) {
        for (j = 0; j < TB_N_FREE; j++) {
            m->K[i][j] = K[i][j];
            m->C[i][j] = C[i][j];
        }
        for (j = 0; j < TB_N_WHEELSET; j++) {
            m->excitation_map[i][j] = -K[i][TB_N_FREE + j];
            m->excitation_map[i][TB_N_WHEELSET + j] = -C[i][TB_N_FREE + j];
        }
    }
    for (i = 0; i < TB_N_WHEELSET; i++) {
        double si = sign[i % 3];
        for (j = 0; j < TB_N_FREE; j++) {
            m->force_map_x[i][j] = -si * K[TB_N_FREE + i][j];
            m->force_map_x[i][TB_N_FREE + j] = -si * C[TB_N_FREE + i][j];
        }
        for (j = 0; j < TB_N_WHEELSET; j++) {
            m->force_map_w[i][j] = -si * K[TB_N_FREE + i][TB_N_FREE + j];
            m->force_map_w[i][TB_N_WHEELSET + j] = -si * C[TB_N_FREE + i][TB_N_FREE + j];
        }
    }
    for (i = 0; i < 4; i++) {
        m->f_static[3 * i] = 0.0;
        m->f_static[3 * i + 1] = 0.0;
        m->f_static[3 * i + 2] = p->g * (p->m_c / 4.0 + p->m_t / 2.0 + p->m_w);
        m->m_fw[3 * i] = -p->m_w;
        m->m_fw[3 * i + 1] = -p->J_wx;
        m->m_fw[3 * i + 2] = p->m_w;
    }
    if (vehicle_set_step_size(m, h, message, size)) return 1;
    vehicle_reset(m, NULL, NULL, NULL);
    return 0;
}

static void update_forces(VehicleModel *m) {
    const double *z = m->z;
    int i, j;
    for (i = 0; i < TB_N_WHEELSET; i++) {
        double fx = 0.0, fw = 0.0;
        for (j = 0; j < 30; j++) fx += m->force_map_x[i][j] * z[j];
        for (j = 0; j < 24; j++) fw += m->force_map_w[i][j] * z[45 + j];
        m->forces_s[i] = fx + fw + m->f_static[i];
        m->forces[i] = m->m_fw[i] * z[69 + i] + m->forces_s[i];
    }
}

void vehicle_reset(VehicleModel *m, const double *u, const double *v, const double *a) {
    int i, j;
    memset(m->z, 0, sizeof(m->z));
    for (i = 0; i < TB_N_WHEELSET; i++) {
        m->z[45 + i] = u ? u[i] : 0.0;
        m->z[57 + i] = v ? v[i] : 0.0;
        m->z[69 + i] = a ? a[i] : 0.0;
    }
    for (i = 0; i < TB_N_FREE; i++) { /* M a = -K_vw u - C_vw v (x = xdot = 0); M diagonal */
        double e = 0.0;
        for (j = 0; j < 24; j++) e += m->excitation_map[i][j] * m->z[45 + j];
        m->z[30 + i] = e / m->mass[i];
    }
    update_forces(m);
}

void vehicle_step(VehicleModel *m, const double *u, const double *v, const double *a) {
    double next[TB_N_STEP_OUT];
    double *z = m->z;
    int i, j;
    for (i = 0; i < TB_N_WHEELSET; i++) {
        z[45 + i] = u[i];
        z[57 + i] = v[i];
        z[69 + i] = a[i];
    }
    /* next = step_map z as a sum of columns: 57 independent accumulators (the compiler
       vectorises the inner loop; a row-by-row dot product is one long dependency chain).
       A zero entry of z (a wheelset DOF the rail does not move) adds exactly nothing. */
    memset(next, 0, sizeof(next));
    for (j = 0; j < TB_N_STEP_IN; j++) {
        const double zj = z[j], *col = m->step_cols[j];
        if (zj == 0.0) continue;
        for (i = 0; i < TB_N_STEP_OUT; i++) next[i] += col[i] * zj;
    }
    memcpy(z, next, 45 * sizeof(double));
    for (i = 0; i < TB_N_WHEELSET; i++) {
        m->forces_s[i] = next[45 + i] + m->f_static[i];
        m->forces[i] = m->m_fw[i] * z[69 + i] + m->forces_s[i];
    }
}

void vehicle_offsets(const VehicleParams *p, double offsets[4]) {
    const double x[4] = {p->s + p->d, p->s - p->d, -p->s + p->d, -p->s - p->d};
    int k;
    for (k = 0; k < 4; k++) offsets[k] = 0.5 * p->L_c - x[k];
}

void vehicle_wheel_loads(const VehicleModel *m, double out[12]) {
    int k;
    for (k = 0; k < 4; k++) {
        double half = 0.5 * m->forces[3 * k + 2];
        double transfer = m->forces[3 * k + 1] / (2.0 * m->p.b);
        out[3 * k] = half - transfer;
        out[3 * k + 1] = half + transfer;
        out[3 * k + 2] = (out[3 * k] < out[3 * k + 1] ? out[3 * k] : out[3 * k + 1]) > 0.0;
    }
}

int vehicle_check_contact(double delta0, char *message, size_t size) {
    if (delta0 == 0.0) return 0;
    snprintf(message, size, "delta0 must be 0 in the native vehicle (rigid contact only; Hertz "
             "contact is the pythonfmu Vehicle.fmu's), got %.17g m", delta0);
    return 1;
}

/* ---- Hertz wheel-rail contact (see model.h and fmus/vehicle/hertz.py) ----------------------- */

#define NH TB_N_HERTZ
#define NW TB_N_WHEELS
#define HERTZ_EXPONENT 1.5

int vehicle_check_delta0(double delta0, char *message, size_t size) {
    if (isfinite(delta0) && delta0 >= 0.0 && delta0 < 0.01) return 0;
    snprintf(message, size, "delta0 must be in [0, 0.01) m (0: rigid contact), got %.17g m",
             delta0);
    return 1;
}

static double static_wheel_load(const VehicleParams *p) {
    return 0.5 * p->g * (p->m_c / 4.0 + p->m_t / 2.0 + p->m_w);
}

double hertz_constant_of(const VehicleParams *p, double delta0) {
    return delta0 / pow(static_wheel_load(p), 2.0 / 3.0);
}

/* Inverse of the NH x NH matrix a (destroyed) by Gauss-Jordan elimination with partial
   pivoting, as invert15. Returns 1 if the matrix is singular. */
static int invert_hertz(double a[NH][NH], double inv[NH][NH]) {
    int i, j, col, piv;
    for (i = 0; i < NH; i++)
        for (j = 0; j < NH; j++) inv[i][j] = i == j ? 1.0 : 0.0;
    for (col = 0; col < NH; col++) {
        double best = fabs(a[col][col]), f;
        piv = col;
        for (i = col + 1; i < NH; i++)
            if (fabs(a[i][col]) > best) {
                best = fabs(a[i][col]);
                piv = i;
            }
        if (!(best > 0.0) || !isfinite(best)) return 1;
        if (piv != col) {
            for (j = 0; j < NH; j++) {
                double t = a[col][j];
                a[col][j] = a[piv][j];
                a[piv][j] = t;
                t = inv[col][j];
                inv[col][j] = inv[piv][j];
                inv[piv][j] = t;
            }
        }
        f = 1.0 / a[col][col];
        for (j = 0; j < NH; j++) {
            a[col][j] *= f;
            inv[col][j] *= f;
        }
        for (i = 0; i < NH; i++) {
            double r;
            if (i == col) continue;
            r = a[i][col];
            if (r == 0.0) continue;
            for (j = 0; j < NH; j++) {
                a[i][j] -= r * a[col][j];
                inv[i][j] -= r * inv[col][j];
            }
        }
    }
    return 0;
}

int hertz_set_step_size(HertzModel *m, double h, char *message, size_t size) {
    const double a0 = 1.0 / (BETA * h * h), a1 = GAMMA / (BETA * h);
    double k_eff[NH][NH];
    int i, j, l;
    if (!(isfinite(h) && h > 0.0)) {
        snprintf(message, size, "communicationStepSize must be positive and finite, got %g s", h);
        return 1;
    }
    for (i = 0; i < NH; i++)
        for (j = 0; j < NH; j++)
            k_eff[i][j] = m->K[i][j] + a0 * (i == j ? m->mass[i] : 0.0) + a1 * m->C[i][j];
    if (invert_hertz(k_eff, m->A_inv)) {
        snprintf(message, size, "the effective stiffness K + a0 M + a1 C of the Hertz car is "
                 "singular for a step of %g s", h);
        return 1;
    }
    for (i = 0; i < NH; i++) /* AL = A_inv L, L = e_x^T */
        for (j = 0; j < NW; j++) {
            double s = 0.0;
            for (l = 0; l < NH; l++) s += m->A_inv[i][l] * m->e_x[j][l];
            m->AL[i][j] = s;
        }
    m->h = h;
    return 0;
}

/* Index in q = (x, u_w) (27) of entry i of (X, u) (35) under Hertz contact, or -1 when the entry
   moves no spring-damper (the rail's roll and vertical motion: the wheelset's are free). */
static int hertz_to_q(int i) {
    if (i < TB_N_FREE) return i;
    if (i < NH) { /* (theta_w, z_w) of wheelset w */
        int w = (i - TB_N_FREE) / 2, dof = (i - TB_N_FREE) % 2;
        return TB_N_FREE + 3 * w + 1 + dof;
    }
    i -= NH; /* rail (y, theta, z) of wheelset w: the wheelset follows y */
    return i % 3 == 0 ? TB_N_FREE + i : -1;
}

int hertz_init(HertzModel *m, const VehicleParams *p, double G, double h, char *message,
               size_t size) {
    enum { NT = NH + TB_N_WHEELSET };
    double K27[N_Q][N_Q], C27[N_Q][N_Q], K[NT][NT], C[NT][NT], e[NW][NT];
    const double sign[3] = {1.0, 1.0, -1.0};
    int i, j, l, w;
    if (vehicle_check_params(p, message, size)) return 1;
    if (!(isfinite(G) && G > 0.0)) {
        snprintf(message, size, "G must be positive, got %g m/N^(2/3)", G);
        return 1;
    }
    memset(m, 0, sizeof(*m));
    m->p = *p;
    assemble(p, K27, C27);
    memset(e, 0, sizeof(e));
    for (w = 0; w < 4; w++) {
        for (l = 0; l < 2; l++) { /* left at +b, right at -b */
            double side = l == 0 ? 1.0 : -1.0;
            int jw = 2 * w + l;
            e[jw][TB_N_FREE + 2 * w] = side * p->b;
            e[jw][TB_N_FREE + 2 * w + 1] = 1.0;
            e[jw][NH + 3 * w + 1] = -side * p->b;
            e[jw][NH + 3 * w + 2] = -1.0;
        }
    }
    m->G = G;
    m->P0 = static_wheel_load(p);
    m->delta0 = G * pow(m->P0, 1.0 / HERTZ_EXPONENT);
    m->k_H = HERTZ_EXPONENT * pow(m->P0, 1.0 / 3.0) / G;
    for (i = 0; i < NT; i++)
        for (j = 0; j < NT; j++) {
            int qi = hertz_to_q(i), qj = hertz_to_q(j);
            double contact = 0.0;
            for (l = 0; l < NW; l++) contact += e[l][i] * e[l][j];
            K[i][j] = (qi >= 0 && qj >= 0 ? K27[qi][qj] : 0.0) + m->k_H * contact;
            C[i][j] = qi >= 0 && qj >= 0 ? C27[qi][qj] : 0.0;
        }
    for (i = 0; i < NT; i++) /* exact symmetry, as the NumPy kernel */
        for (j = 0; j < i; j++) {
            double k = 0.5 * (K[i][j] + K[j][i]), c = 0.5 * (C[i][j] + C[j][i]);
            K[i][j] = K[j][i] = k;
            C[i][j] = C[j][i] = c;
        }
    {
        const double body[5] = {p->m_c, p->J_cx, p->J_cz, p->m_c, p->J_cy};
        const double bogie[5] = {p->m_t, p->J_tx, p->J_tz, p->m_t, p->J_ty};
        for (i = 0; i < 5; i++) {
            m->mass[i] = body[i];
            m->mass[5 + i] = bogie[i];
            m->mass[10 + i] = bogie[i];
        }
        for (w = 0; w < 4; w++) {
            m->mass[TB_N_FREE + 2 * w] = p->J_wx;
            m->mass[TB_N_FREE + 2 * w + 1] = p->m_w;
        }
    }
    for (i = 0; i < NH; i++) {
        for (j = 0; j < NH; j++) {
            m->K[i][j] = K[i][j];
            m->C[i][j] = C[i][j];
        }
        for (j = 0; j < TB_N_WHEELSET; j++) {
            m->K_vw[i][j] = K[i][NH + j];
            m->C_vw[i][j] = C[i][NH + j];
        }
    }
    for (i = 0; i < TB_N_WHEELSET; i++) {
        double si = sign[i % 3];
        for (j = 0; j < NH; j++) {
            m->K_fv[i][j] = -si * K[NH + i][j];
            m->C_fv[i][j] = -si * C[NH + i][j];
        }
        for (j = 0; j < TB_N_WHEELSET; j++) {
            m->K_fw[i][j] = -si * K[NH + i][NH + j];
            m->C_fw[i][j] = -si * C[NH + i][NH + j];
        }
        for (j = 0; j < NW; j++) m->F_N[i][j] = si * e[j][NH + i];
        m->f_static[i] = i % 3 == 2 ? 2.0 * m->P0 : 0.0;
        m->m_fw[i] = i % 3 == 0 ? -p->m_w : 0.0;
    }
    for (j = 0; j < NW; j++) {
        for (i = 0; i < NH; i++) m->e_x[j][i] = e[j][i];
        for (i = 0; i < TB_N_WHEELSET; i++) m->e_u[j][i] = e[j][NH + i];
    }
    if (hertz_set_step_size(m, h, message, size)) return 1;
    hertz_reset(m, NULL, NULL, NULL);
    return 0;
}

double hertz_max_step(const HertzModel *m) {
    const double pi = 3.14159265358979323846;
    double frequency = sqrt(2.0 * m->k_H / m->p.m_w) / (2.0 * pi);
    return 1.0 / (TB_HERTZ_STEPS_PER_PERIOD * frequency);
}

/* Compression delta = delta0 - e_x X - e_u u of each wheel. */
static void hertz_compression(const HertzModel *m, const double *x, const double *u,
                              double delta[NW]) {
    int j, i;
    for (j = 0; j < NW; j++) {
        double s = 0.0, t = 0.0;
        for (i = 0; i < NH; i++) s += m->e_x[j][i] * x[i];
        for (i = 0; i < TB_N_WHEELSET; i++) t += m->e_u[j][i] * u[i];
        delta[j] = m->delta0 - s - t;
    }
}

static double hertz_force(double delta, double G) {
    return pow(fmax(delta, 0.0) / G, HERTZ_EXPONENT);
}

static double hertz_remainder(const HertzModel *m, double delta) {
    return hertz_force(delta, m->G) - m->P0 - m->k_H * (delta - m->delta0);
}

/* -K_vw u - C_vw u' + L N */
static void hertz_load(const HertzModel *m, const double *N, double f[NH]) {
    int i, j;
    for (i = 0; i < NH; i++) {
        double s = 0.0, t = 0.0, r = 0.0;
        for (j = 0; j < TB_N_WHEELSET; j++) {
            s += m->K_vw[i][j] * m->u[j];
            t += m->C_vw[i][j] * m->ud[j];
        }
        for (j = 0; j < NW; j++) r += m->e_x[j][i] * N[j];
        f[i] = -s - t + r;
    }
}

static void hertz_update_forces(HertzModel *m) {
    double delta[NW];
    int i, j;
    for (i = 0; i < TB_N_WHEELSET; i++) {
        double s = m->f_static[i];
        for (j = 0; j < NH; j++) s += m->K_fv[i][j] * m->x[j] + m->C_fv[i][j] * m->v[j];
        for (j = 0; j < TB_N_WHEELSET; j++) s += m->K_fw[i][j] * m->u[j] + m->C_fw[i][j] * m->ud[j];
        for (j = 0; j < NW; j++) s += m->F_N[i][j] * m->N[j];
        m->forces_s[i] = s;
        m->forces[i] = s + m->m_fw[i] * m->udd[i];
    }
    for (i = 0; i < TB_N_WHEELSET; i++) m->forces_s[i] = m->forces[i];
    hertz_compression(m, m->x, m->u, delta);
    for (j = 0; j < NW; j++) m->wheels[j] = hertz_force(delta[j], m->G);
}

void hertz_reset(HertzModel *m, const double *u, const double *v, const double *a) {
    double delta[NW], f[NH];
    int i, j, w;
    memset(m->x, 0, sizeof(m->x));
    memset(m->v, 0, sizeof(m->v));
    memset(m->a, 0, sizeof(m->a));
    for (i = 0; i < TB_N_WHEELSET; i++) {
        m->u[i] = u ? u[i] : 0.0;
        m->ud[i] = v ? v[i] : 0.0;
        m->udd[i] = a ? a[i] : 0.0;
    }
    for (w = 0; w < 4; w++) { /* the wheelsets on the rail */
        for (j = 0; j < 2; j++) {
            m->x[TB_N_FREE + 2 * w + j] = m->u[3 * w + 1 + j];
            m->v[TB_N_FREE + 2 * w + j] = m->ud[3 * w + 1 + j];
        }
    }
    hertz_compression(m, m->x, m->u, delta);
    for (j = 0; j < NW; j++) m->N[j] = hertz_remainder(m, delta[j]);
    hertz_load(m, m->N, f);
    for (i = 0; i < NH; i++) { /* M a = f - C v - K x; M diagonal */
        double s = f[i];
        for (j = 0; j < NH; j++) s -= m->C[i][j] * m->v[j] + m->K[i][j] * m->x[j];
        m->a[i] = s / m->mass[i];
    }
    m->iterations = 0;
    hertz_update_forces(m);
}

int hertz_step(HertzModel *m, const double *u, const double *v, const double *a, char *message,
               size_t size) {
    const double h = m->h;
    const double a0 = 1.0 / (BETA * h * h), a1 = GAMMA / (BETA * h), a2 = 1.0 / (BETA * h);
    const double a3 = 1.0 / (2.0 * BETA) - 1.0, a4 = GAMMA / BETA - 1.0;
    const double a5 = 0.5 * h * (GAMMA / BETA - 2.0);
    const double tol = TB_HERTZ_CHORD_TOLERANCE * m->P0;
    double u_old[TB_N_WHEELSET], ud_old[TB_N_WHEELSET], udd_old[TB_N_WHEELSET];
    double rhs[NH], hm[NH], hc[NH], x_new[NH], N[NW], delta[NW], dN[NW];
    int i, j, it;
    memcpy(u_old, m->u, sizeof(u_old));
    memcpy(ud_old, m->ud, sizeof(ud_old));
    memcpy(udd_old, m->udd, sizeof(udd_old));
    memcpy(m->u, u, sizeof(m->u));
    memcpy(m->ud, v, sizeof(m->ud));
    memcpy(m->udd, a, sizeof(m->udd));
    memcpy(N, m->N, sizeof(N));
    hertz_load(m, N, rhs);
    for (i = 0; i < NH; i++) {
        hm[i] = a0 * m->x[i] + a2 * m->v[i] + a3 * m->a[i];
        hc[i] = a1 * m->x[i] + a4 * m->v[i] + a5 * m->a[i];
    }
    for (i = 0; i < NH; i++) { /* + M (a0 x + a2 v + a3 a) + C (a1 x + a4 v + a5 a) */
        double s = m->mass[i] * hm[i];
        for (j = 0; j < NH; j++) s += m->C[i][j] * hc[j];
        rhs[i] += s;
    }
    for (i = 0; i < NH; i++) {
        double s = 0.0;
        for (j = 0; j < NH; j++) s += m->A_inv[i][j] * rhs[j];
        x_new[i] = s;
    }
    for (it = 1; it <= TB_HERTZ_CHORD_MAX_ITERATIONS; it++) {
        double largest = 0.0;
        hertz_compression(m, x_new, m->u, delta);
        for (j = 0; j < NW; j++) {
            dN[j] = hertz_remainder(m, delta[j]) - N[j];
            N[j] += dN[j];
            if (isnan(dN[j]))
                largest = INFINITY; /* never converged */
            else if (fabs(dN[j]) > largest)
                largest = fabs(dN[j]);
        }
        for (i = 0; i < NH; i++) {
            double s = 0.0;
            for (j = 0; j < NW; j++) s += m->AL[i][j] * dN[j];
            x_new[i] += s;
        }
        if (largest <= tol) break;
    }
    if (it > TB_HERTZ_CHORD_MAX_ITERATIONS) {
        memcpy(m->u, u_old, sizeof(u_old));
        memcpy(m->ud, ud_old, sizeof(ud_old));
        memcpy(m->udd, udd_old, sizeof(udd_old));
        snprintf(message, size, "the contact iteration did not converge in %d iterations",
                 TB_HERTZ_CHORD_MAX_ITERATIONS);
        return 1;
    }
    memcpy(m->N, N, sizeof(N));
    m->iterations = it;
    for (i = 0; i < NH; i++) { /* Newmark update */
        double a_new = a0 * (x_new[i] - m->x[i]) - a2 * m->v[i] - a3 * m->a[i];
        m->v[i] += h * ((1.0 - GAMMA) * m->a[i] + GAMMA * a_new);
        m->x[i] = x_new[i];
        m->a[i] = a_new;
    }
    hertz_update_forces(m);
    return 0;
}

void hertz_wheel_loads(const HertzModel *m, double out[12]) {
    int k;
    for (k = 0; k < 4; k++) {
        double left = m->wheels[2 * k], right = m->wheels[2 * k + 1];
        out[3 * k] = left;
        out[3 * k + 1] = right;
        out[3 * k + 2] = left > 0.0 && right > 0.0;
    }
}
