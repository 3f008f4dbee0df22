/*
 * The bridge's equations (model.h): span assembly, modes, coordinates, contacts, one Newmark step.
 *
 * Each function mirrors one piece of the NumPy kernel, named beside it:
 *   bridge_check_params  kernel.BridgeParams.__post_init__ (the same rules and messages)
 *   assemble_span        beam.element_matrices, beam.assemble_span (free DOFs, row polynomials)
 *   bridge_init          kernel.BridgeKernel.__init__, solvers.ModalSolver / FullSolver
 *   bridge_set_contacts  kernel.BridgeKernel.set_contacts, _place
 *   bridge_step          kernel.BridgeKernel.step, solvers.*.solve
 *   bridge_monitor       kernel.BridgeKernel.monitors
 * Arrays are row-major; a span's coordinates are the n columns of its basis (modes or FE DOFs).
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { U = 0, V = 1, W = 2, TX = 3, TY = 4, TZ = 5 };
enum { KIND_AXIAL = 0, KIND_LATERAL = 1, KIND_VERTICAL = 2, KIND_TORSIONAL = 3 };

static const double PI = 3.14159265358979323846;

/* Cubic Hermite shape functions N_k(xi) = sum_p HERMITE[k][p] xi^p (beam.HERMITE). */
static const double HERMITE[4][4] = {
    {1.0, 0.0, -3.0, 2.0}, {0.0, 1.0, -2.0, 1.0}, {0.0, 0.0, 3.0, -2.0}, {0.0, 0.0, -1.0, 1.0}};
static const double LINEAR[2][4] = {{1.0, -1.0, 0.0, 0.0}, {0.0, 1.0, 0.0, 0.0}};

/* ---- parameters ------------------------------------------------------------------------- */

static int fail(char *message, size_t size, const char *name, const char *requirement,
                double value, const char *unit) {
    snprintf(message, size, "%s must be %s, got %g%s%s", name, requirement, value,
             *unit ? " " : "", unit);
    return 1;
}

int bridge_check_params(const BridgeParams *p, char *message, size_t size) {
    struct { const char *name; double value; const char *unit; } all[] = {
        {"n_spans", p->n_spans, ""}, {"span_length", p->span_length, "m"},
        {"n_elements", p->n_elements, ""}, {"m", p->m, "kg/m"},
        {"EI_y", p->EI_y, "N\xc2\xb7m\xc2\xb2"}, {"EI_z", p->EI_z, "N\xc2\xb7m\xc2\xb2"},
        {"GI_t", p->GI_t, "N\xc2\xb7m\xc2\xb2"}, {"I_0", p->I_0, "m\xe2\x81\xb4"},
        {"rho", p->rho, "kg/m\xc2\xb3"}, {"E", p->E, "Pa"}, {"damping_ratio", p->damping_ratio, ""},
        {"e", p->e, "m"}, {"h4", p->h4, "m"}, {"n_modes", p->n_modes, ""}};
    const int n_all = (int)(sizeof(all) / sizeof(all[0]));
    struct { int i; double lowest; } counts[] = {{0, 1}, {2, 2}, {13, 0}};
    const int positive[] = {1, 3, 4, 5, 6, 7, 8, 9};
    char text[64];
    int i, most;
    for (i = 0; i < n_all; i++)
        if (!isfinite(all[i].value)) return fail(message, size, all[i].name, "finite", all[i].value, all[i].unit);
    for (i = 0; i < 3; i++) {
        double v = all[counts[i].i].value;
        if (v != round(v)) return fail(message, size, all[counts[i].i].name, "an integer", v, "");
        if (v < counts[i].lowest) {
            snprintf(text, sizeof(text), "an integer >= %d", (int)counts[i].lowest);
            return fail(message, size, all[counts[i].i].name, text, v, "");
        }
    }
    for (i = 0; i < 8; i++)
        if (!(all[positive[i]].value > 0))
            return fail(message, size, all[positive[i]].name, "positive", all[positive[i]].value,
                        all[positive[i]].unit);
    if (p->n_elements > 100000 || p->n_spans > 100000)
        return fail(message, size, p->n_elements > 100000 ? "n_elements" : "n_spans",
                    "at most 100000 in the native FMU", p->n_elements > 100000 ? p->n_elements : p->n_spans, "");
    most = 5 * (int)p->n_elements - 1; /* beam.n_non_axial_modes: 5 (n + 1) - 6 */
    if (p->n_modes > most) {
        char req[128];
        snprintf(req, sizeof(req), "at most %d (the non-axial modes of a span with n_elements=%d)",
                 most, (int)p->n_elements);
        return fail(message, size, "n_modes", req, p->n_modes, "");
    }
    if (!(p->damping_ratio >= 0 && p->damping_ratio < 1))
        return fail(message, size, "damping_ratio", "in [0, 1)", p->damping_ratio, "");
    return 0;
}

/* ---- one span --------------------------------------------------------------------------- */

/* Stiffness and consistent mass of one bending plane on (d1, d1', d2, d2') (beam._bending). */
static void bending(double EI, double mass, double L, double k[4][4], double mm[4][4]) {
    const double kk[4][4] = {{12.0, 6 * L, -12.0, 6 * L},
                             {6 * L, 4 * L * L, -6 * L, 2 * L * L},
                             {-12.0, -6 * L, 12.0, -6 * L},
                             {6 * L, 2 * L * L, -6 * L, 4 * L * L}};
    const double mk[4][4] = {{156.0, 22 * L, 54.0, -13 * L},
                             {22 * L, 4 * L * L, 13 * L, -3 * L * L},
                             {54.0, 13 * L, 156.0, -22 * L},
                             {-13 * L, -3 * L * L, -22 * L, 4 * L * L}};
    int i, j;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            k[i][j] = EI / (L * L * L) * kk[i][j];
            mm[i][j] = mass * L / 420.0 * mk[i][j];
        }
}

/* beam.element_matrices: K, M (12 x 12) on (u, v, w, tx, ty, tz) of node 1 then node 2. */
static void element_matrices(const BridgeParams *p, double L, double K[12][12], double M[12][12]) {
    const double area = p->m / p->rho, EA = p->E * area, Jx = p->rho * p->I_0;
    const int lateral[4] = {V, TZ, 6 + V, 6 + TZ}, vertical[4] = {W, TY, 6 + W, 6 + TY};
    const double flip[4] = {1.0, -1.0, 1.0, -1.0};
    double k[4][4], mm[4][4];
    int a, b;
    memset(K, 0, 144 * sizeof(double));
    memset(M, 0, 144 * sizeof(double));
    for (a = 0; a < 2; a++)
        for (b = 0; b < 2; b++) {
            double bar = a == b ? 1.0 : -1.0, bar_mass = (a == b ? 2.0 : 1.0) / 6.0;
            K[6 * a + U][6 * b + U] = EA / L * bar;
            M[6 * a + U][6 * b + U] = p->m * L * bar_mass;
            K[6 * a + TX][6 * b + TX] = p->GI_t / L * bar;
            M[6 * a + TX][6 * b + TX] = Jx * L * bar_mass;
        }
    bending(p->EI_z, p->m, L, k, mm); /* lateral plane (v, tz), tz = +dv/dx */
    for (a = 0; a < 4; a++)
        for (b = 0; b < 4; b++) {
            K[lateral[a]][lateral[b]] = k[a][b];
            M[lateral[a]][lateral[b]] = mm[a][b];
        }
    bending(p->EI_y, p->m, L, k, mm); /* vertical plane (w, ty), ty = -dw/dx: slopes flip */
    for (a = 0; a < 4; a++)
        for (b = 0; b < 4; b++) {
            K[vertical[a]][vertical[b]] = flip[a] * k[a][b] * flip[b];
            M[vertical[a]][vertical[b]] = flip[a] * mm[a][b] * flip[b];
        }
}

/* beam.assemble_span: K, M over the free DOFs (n_free x n_free, allocated), the index of each
   free DOF among all 6 (n_el + 1), and the centroid polynomials coeff (n_el, 4, 3, n_free) of
   (Y, theta, Z). Returns n_free, or -1 when out of memory. */
static int assemble_span(const BridgeParams *p, int n_el, double **K_out, double **M_out,
                         int **free_out, double **coeff_out) {
    const int n_nodes = n_el + 1, n_all = 6 * n_nodes;
    const double L = p->span_length / n_el;
    double Ke[12][12], Me[12][12];
    double *K = NULL, *M = NULL, *Kf = NULL, *Mf = NULL, *coeff = NULL;
    int *free_dof = NULL, *where = NULL;
    int e, i, j, n_free = 0;
    K = calloc((size_t)n_all * n_all, sizeof(double));
    M = calloc((size_t)n_all * n_all, sizeof(double));
    free_dof = malloc(sizeof(int) * n_all);
    where = malloc(sizeof(int) * n_all);
    if (!K || !M || !free_dof || !where) goto oom;
    element_matrices(p, L, Ke, Me);
    for (e = 0; e < n_el; e++)
        for (i = 0; i < 12; i++)
            for (j = 0; j < 12; j++) {
                K[(size_t)(6 * e + i) * n_all + 6 * e + j] += Ke[i][j];
                M[(size_t)(6 * e + i) * n_all + 6 * e + j] += Me[i][j];
            }
    /* supports: first node u, v, w, tx; last node v, w, tx */
    for (i = 0; i < n_all; i++) {
        int node = i / 6, dof = i % 6;
        int held = (node == 0 && dof <= TX) || (node == n_nodes - 1 && dof >= V && dof <= TX);
        where[i] = held ? -1 : n_free;
        if (!held) free_dof[n_free++] = i;
    }
    Kf = malloc(sizeof(double) * (size_t)n_free * n_free);
    Mf = malloc(sizeof(double) * (size_t)n_free * n_free);
    coeff = calloc((size_t)n_el * 12 * n_free, sizeof(double));
    if (!Kf || !Mf || !coeff) goto oom;
    for (i = 0; i < n_free; i++)
        for (j = 0; j < n_free; j++) {
            Kf[(size_t)i * n_free + j] = K[(size_t)free_dof[i] * n_all + free_dof[j]];
            Mf[(size_t)i * n_free + j] = M[(size_t)free_dof[i] * n_all + free_dof[j]];
        }
    /* Centroid motion inside element e: Y from (v, tz), Z from (w, -ty), theta from tx. */
    for (e = 0; e < n_el; e++) {
        const int a = 6 * e, b = 6 * (e + 1);
        const struct { int field, dof; const double *shape; double scale; } terms[] = {
            {0, a + V, HERMITE[0], 1.0},  {0, a + TZ, HERMITE[1], L},  {0, b + V, HERMITE[2], 1.0},
            {0, b + TZ, HERMITE[3], L},   {1, a + TX, LINEAR[0], 1.0}, {1, b + TX, LINEAR[1], 1.0},
            {2, a + W, HERMITE[0], 1.0},  {2, a + TY, HERMITE[1], -L}, {2, b + W, HERMITE[2], 1.0},
            {2, b + TY, HERMITE[3], -L}};
        int t, q;
        for (t = 0; t < 10; t++) {
            int f = where[terms[t].dof];
            if (f < 0) continue;
            for (q = 0; q < 4; q++)
                coeff[(((size_t)e * 4 + q) * 3 + terms[t].field) * n_free + f] =
                    terms[t].scale * terms[t].shape[q];
        }
    }
    free(K);
    free(M);
    free(where);
    *K_out = Kf;
    *M_out = Mf;
    *free_out = free_dof;
    *coeff_out = coeff;
    return n_free;
oom:
    free(K); free(M); free(Kf); free(Mf); free(coeff); free(free_dof); free(where);
    return -1;
}

/* ---- dense SPD solve -------------------------------------------------------------------- */

/* In-place Cholesky A = L L^T of the row-major n x n A (lower triangle holds L). 0, or 1 if A
   is not positive definite. */
static int cholesky(double *A, int n) {
    int i, j, k;
    for (j = 0; j < n; j++) {
        double d = A[(size_t)j * n + j];
        for (k = 0; k < j; k++) d -= A[(size_t)j * n + k] * A[(size_t)j * n + k];
        if (!(d > 0.0)) return 1;
        d = sqrt(d);
        A[(size_t)j * n + j] = d;
        for (i = j + 1; i < n; i++) {
            double s = A[(size_t)i * n + j];
            for (k = 0; k < j; k++) s -= A[(size_t)i * n + k] * A[(size_t)j * n + k];
            A[(size_t)i * n + j] = s / d;
        }
    }
    return 0;
}

/* b <- (L L^T)^-1 b with the factor of cholesky(). */
static void cholesky_solve(const double *L, int n, double *b) {
    int i, k;
    for (i = 0; i < n; i++) {
        double s = b[i];
        for (k = 0; k < i; k++) s -= L[(size_t)i * n + k] * b[k];
        b[i] = s / L[(size_t)i * n + i];
    }
    for (i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (k = i + 1; k < n; k++) s -= L[(size_t)k * n + i] * b[k];
        b[i] = s / L[(size_t)i * n + i];
    }
}

/* ---- the kernel ------------------------------------------------------------------------- */

void bridge_free(BridgeModel *m) {
    free(m->k_diag); free(m->c_diag); free(m->keff_inv);
    free(m->M); free(m->C); free(m->K); free(m->keff_chol);
    free(m->poly); free(m->mid); free(m->state);
    free(m->on); free(m->span_on); free(m->rows);
    free(m->x_m); free(m->x_c); free(m->q_new); free(m->work);
    free(m->cap); free(m->bd); free(m->z); free(m->idx);
    memset(m, 0, sizeof(*m));
}

#define ALLOC(ptr, count) \
    do { if (!((ptr) = calloc((size_t)(count) > 0 ? (size_t)(count) : 1, sizeof(*(ptr))))) goto oom; } while (0)

int bridge_init(BridgeModel *m, const BridgeParams *p, int n_contacts, double h, char *message,
                size_t size) {
    double *K = NULL, *Mm = NULL, *coeff = NULL, *lambda = NULL, *vec = NULL, *basis = NULL;
    int *free_dof = NULL, *kind = NULL;
    int n_el, n_free, n, i, j, k, e, q, f;
    double w_vert[2];
    memset(m, 0, sizeof(*m));
    if (bridge_check_params(p, message, size)) return 1;
    if (n_contacts < 1) {
        snprintf(message, size, "n_contacts must be a positive integer, got %d", n_contacts);
        return 1;
    }
    m->p = *p;
    m->n_spans = (int)p->n_spans;
    m->n_elements = n_el = (int)p->n_elements;
    m->n_modes = (int)p->n_modes;
    m->n_contacts = n_contacts;
    m->length = p->n_spans * p->span_length;
    m->inv_le = p->n_elements / p->span_length;
    n_free = assemble_span(p, n_el, &K, &Mm, &free_dof, &coeff);
    if (n_free < 0) goto oom;
    m->n_free = n_free;

    /* Modes of a span (kernel: eigh_generalized, omega2 clipped at 0, kinds by energy share). */
    ALLOC(lambda, n_free);
    ALLOC(vec, (size_t)n_free * n_free);
    ALLOC(kind, n_free);
    if (tb_sygv(n_free, K, Mm, lambda, vec)) {
        snprintf(message, size, "the span's eigenproblem has no solution (mass matrix not "
                 "positive definite: check m, rho, I_0)");
        goto fail;
    }
    for (j = 0; j < n_free; j++) {
        double share[4] = {0, 0, 0, 0};
        int best = 0;
        if (lambda[j] < 0.0) lambda[j] = 0.0;
        for (i = 0; i < n_free; i++) {
            double mv = 0.0;
            int dof = free_dof[i] % 6, family;
            for (k = 0; k < n_free; k++) mv += Mm[(size_t)i * n_free + k] * vec[(size_t)k * n_free + j];
            family = dof == U ? KIND_AXIAL : (dof == V || dof == TZ) ? KIND_LATERAL
                   : (dof == W || dof == TY) ? KIND_VERTICAL : KIND_TORSIONAL;
            share[family] += vec[(size_t)i * n_free + j] * mv;
        }
        for (f = 1; f < 4; f++)
            if (share[f] > share[best]) best = f;
        kind[j] = best;
    }
    /* Rayleigh damping at the first two vertical modes. */
    for (j = 0, k = 0; j < n_free && k < 2; j++)
        if (kind[j] == KIND_VERTICAL) w_vert[k++] = 2 * PI * (sqrt(lambda[j]) / (2 * PI));
    if (k < 2) {
        snprintf(message, size, "the span has fewer than two vertical modes (n_elements=%d)", n_el);
        goto fail;
    }
    m->alpha = 2 * p->damping_ratio * w_vert[0] * w_vert[1] / (w_vert[0] + w_vert[1]);
    m->beta = 2 * p->damping_ratio / (w_vert[0] + w_vert[1]);

    /* Coordinates of a span: the kept modes (modal) or every free DOF (full FE). */
    if (m->n_modes > 0) {
        int kept = 0;
        n = m->n_modes;
        ALLOC(basis, (size_t)n_free * n);
        ALLOC(m->k_diag, n);
        ALLOC(m->c_diag, n);
        ALLOC(m->keff_inv, n);
        for (j = 0; j < n_free && kept < n; j++) {
            if (kind[j] == KIND_AXIAL) continue;
            for (i = 0; i < n_free; i++) basis[(size_t)i * n + kept] = vec[(size_t)i * n_free + j];
            m->k_diag[kept] = lambda[j];
            m->c_diag[kept] = m->alpha + m->beta * lambda[j];
            kept++;
        }
        if (kept < n) {
            snprintf(message, size, "the span (n_elements=%d) has %d non-axial modes, fewer than "
                     "n_modes = %d", n_el, kept, n);
            goto fail;
        }
    } else {
        n = n_free;
        ALLOC(basis, (size_t)n_free * n);
        for (i = 0; i < n; i++) basis[(size_t)i * n + i] = 1.0;
        ALLOC(m->M, (size_t)n * n);
        ALLOC(m->C, (size_t)n * n);
        ALLOC(m->K, (size_t)n * n);
        ALLOC(m->keff_chol, (size_t)n * n);
        for (i = 0; i < n * n; i++) {
            m->M[i] = Mm[i];
            m->K[i] = K[i];
            m->C[i] = m->alpha * Mm[i] + m->beta * K[i];
        }
    }
    m->n = n;
    m->n_dof = m->n_spans * n;

    /* Row polynomials of the contacts (lever: y = Y - h4 theta, roll = theta, z = Z + e theta)
       and the mid-span monitor rows (centroid z, y, roll). */
    ALLOC(m->poly, (size_t)n_el * 12 * n);
    for (e = 0; e < n_el; e++)
        for (q = 0; q < 4; q++) {
            const double *c = coeff + ((size_t)e * 4 + q) * 3 * n_free;
            double *out = m->poly + ((size_t)e * 4 + q) * 3 * n;
            for (k = 0; k < n; k++) {
                double Y = 0.0, T = 0.0, Z = 0.0;
                for (i = 0; i < n_free; i++) {
                    double b = basis[(size_t)i * n + k];
                    Y += c[i] * b;
                    T += c[n_free + i] * b;
                    Z += c[2 * n_free + i] * b;
                }
                out[k] = Y - p->h4 * T;
                out[n + k] = T;
                out[2 * n + k] = Z + p->e * T;
            }
        }
    ALLOC(m->mid, 3 * n);
    {
        const double le = p->span_length / n_el, local = 0.5 * p->span_length;
        double u = floor(local / le), xi, pw[4];
        int el = u < 0 ? 0 : u > n_el - 1 ? n_el - 1 : (int)u;
        xi = local / le - el;
        pw[0] = 1.0; pw[1] = xi; pw[2] = xi * xi; pw[3] = xi * xi * xi;
        for (k = 0; k < n; k++) {
            double Y = 0.0, T = 0.0, Z = 0.0;
            for (q = 0; q < 4; q++) {
                const double *c = coeff + ((size_t)el * 4 + q) * 3 * n_free;
                double y = 0.0, t = 0.0, z = 0.0;
                for (i = 0; i < n_free; i++) {
                    double b = basis[(size_t)i * n + k];
                    y += c[i] * b;
                    t += c[n_free + i] * b;
                    z += c[2 * n_free + i] * b;
                }
                Y += pw[q] * y; T += pw[q] * t; Z += pw[q] * z;
            }
            m->mid[k] = Z;
            m->mid[n + k] = Y;
            m->mid[2 * n + k] = T;
        }
    }

    ALLOC(m->state, 3 * (size_t)m->n_dof);
    ALLOC(m->on, n_contacts);
    ALLOC(m->span_on, n_contacts);
    ALLOC(m->rows, (size_t)n_contacts * 3 * n);
    ALLOC(m->x_m, m->n_dof);
    ALLOC(m->x_c, m->n_dof);
    ALLOC(m->q_new, m->n_dof);
    ALLOC(m->work, m->n_dof);
    ALLOC(m->idx, 6 * (size_t)n_contacts);
    if (m->n_modes > 0) {
        ALLOC(m->cap, (size_t)9 * n_contacts * n_contacts);
        ALLOC(m->bd, (size_t)3 * n_contacts * n);
        ALLOC(m->z, 3 * n_contacts);
    } else {
        ALLOC(m->cap, (size_t)n * n);
        ALLOC(m->z, n);
    }
    free(K); free(Mm); free(coeff); free(lambda); free(vec); free(basis); free(free_dof); free(kind);
    if (bridge_set_step_size(m, h, message, size)) {
        bridge_free(m);
        return 1;
    }
    return 0;
oom:
    snprintf(message, size, "out of memory building the bridge (n_spans=%d, n_elements=%d)",
             (int)p->n_spans, (int)p->n_elements);
fail:
    free(K); free(Mm); free(coeff); free(lambda); free(vec); free(basis); free(free_dof); free(kind);
    bridge_free(m);
    return 1;
}

int bridge_set_step_size(BridgeModel *m, double h, char *message, size_t size) {
    const double beta = 0.25, gamma = 0.5; /* average acceleration (fmus/newmark.py) */
    int i, n = m->n;
    if (!(isfinite(h) && h > 0)) {
        snprintf(message, size, "step size h must be positive, got %g s", h);
        return 1;
    }
    m->h = h;
    m->a0 = 1.0 / (beta * h * h);
    m->a1 = gamma / (beta * h);
    m->a2 = 1.0 / (beta * h);
    m->a3 = 1.0 / (2.0 * beta) - 1.0;
    m->a4 = gamma / beta - 1.0;
    m->a5 = 0.5 * h * (gamma / beta - 2.0);
    if (m->n_modes > 0) {
        for (i = 0; i < n; i++)
            m->keff_inv[i] = 1.0 / (m->k_diag[i] + m->a0 * 1.0 + m->a1 * m->c_diag[i]);
    } else {
        for (i = 0; i < n * n; i++) m->keff_chol[i] = m->K[i] + m->a0 * m->M[i] + m->a1 * m->C[i];
        if (cholesky(m->keff_chol, n)) {
            snprintf(message, size, "effective matrix of the bridge is not positive definite");
            return 1;
        }
    }
    return 0;
}

void bridge_set_contacts(BridgeModel *m, const double *x) {
    const int n = m->n, n_el = m->n_elements, total = m->n_spans * n_el;
    int c, k = 0;
    for (c = 0; c < m->n_contacts; c++) {
        double u, xi, pw[4];
        int element, el, q, j;
        double *row;
        const double *poly;
        if (!(x[c] >= 0.0 && x[c] <= m->length)) continue;
        u = x[c] * m->inv_le;
        element = (int)u; /* floor, as u >= 0 */
        if (element > total - 1) element = total - 1;
        xi = u - element;
        pw[0] = 1.0; pw[1] = xi; pw[2] = xi * xi; pw[3] = pw[2] * xi;
        m->on[k] = c;
        m->span_on[k] = element / n_el;
        el = element % n_el;
        row = m->rows + (size_t)k * 3 * n;
        poly = m->poly + (size_t)el * 12 * n;
        for (j = 0; j < 3 * n; j++) {
            double s = 0.0;
            for (q = 0; q < 4; q++) s += pw[q] * poly[(size_t)q * 3 * n + j];
            row[j] = s;
        }
        k++;
    }
    m->n_on = k;
}

void bridge_contact_motion(const BridgeModel *m, double *out) {
    const int n = m->n, nc = m->n_contacts;
    int i, d, f, j;
    memset(out, 0, sizeof(double) * 9 * (size_t)nc);
    for (i = 0; i < m->n_on; i++) {
        const double *row = m->rows + (size_t)i * 3 * n;
        for (d = 0; d < 3; d++) {
            const double *s = m->state + (size_t)d * m->n_dof + (size_t)m->span_on[i] * n;
            for (f = 0; f < 3; f++) {
                double v = 0.0;
                for (j = 0; j < n; j++) v += s[j] * row[f * n + j];
                out[(size_t)(3 * d + f) * nc + m->on[i]] = v;
            }
        }
    }
}

int bridge_step(BridgeModel *m, const double *Fy, const double *Mx, const double *Fz,
                const double *mass, const double *J, char *message, size_t size) {
    const int n = m->n, nd = m->n_dof, k = m->n_on;
    double *q = m->state, *qd = m->state + nd, *qdd = m->state + 2 * (size_t)nd;
    double *x_m = m->x_m, *x_c = m->x_c, *rhs = m->work, *q_new = m->q_new;
    int i, j, f, any_mass = 0;
    for (j = 0; j < nd; j++) {
        x_m[j] = m->a0 * q[j] + m->a2 * qd[j] + m->a3 * qdd[j];
        x_c[j] = m->a1 * q[j] + m->a4 * qd[j] + m->a5 * qdd[j];
        rhs[j] = 0.0;
    }
    /* Generalized loads plus the contact masses' share of M' x_m: rhs = R^T (W R x_m + f). */
    for (i = 0; i < k; i++) {
        const int c = m->on[i], base = m->span_on[i] * n;
        const double load[3] = {Fy[c], Mx[c], -Fz[c]}, w[3] = {mass[c], J[c], mass[c]};
        const double *row = m->rows + (size_t)i * 3 * n;
        if (w[0] != 0.0 || w[1] != 0.0) any_mass = 1;
        for (f = 0; f < 3; f++) {
            const double *r = row + f * n;
            double g = 0.0;
            for (j = 0; j < n; j++) g += r[j] * x_m[base + j];
            g = g * w[f] + load[f];
            for (j = 0; j < n; j++) rhs[base + j] += g * r[j];
        }
    }
    if (m->n_modes > 0) {
        /* M = I, C and K_eff diagonal (solvers.ModalSolver.solve). */
        for (j = 0; j < nd; j++) {
            rhs[j] += x_m[j] + m->c_diag[j % n] * x_c[j];
            q_new[j] = rhs[j] * m->keff_inv[j % n];
        }
        if (any_mass) {
            /* Woodbury over the rows b = sqrt(a0 w) r of the contacts with mass:
               (I + B D^-1 B^T) z = B D^-1 rhs, q_new -= (B D^-1)^T z. Rows of different spans
               do not overlap, so the capacitance matrix couples rows of one span only. */
            double *bd = m->bd, *cap = m->cap, *z = m->z;
            int *row_span = m->idx, *row_off = m->idx + 3 * (size_t)m->n_contacts, nb = 0, a, b;
            for (i = 0; i < k; i++) {
                const int c = m->on[i];
                const double w[3] = {mass[c], J[c], mass[c]};
                for (f = 0; f < 3; f++) {
                    const double s = sqrt(m->a0 * w[f]);
                    const double *r = m->rows + (size_t)i * 3 * n + f * n;
                    double *out = bd + (size_t)nb * n;
                    if (w[f] == 0.0) continue;
                    for (j = 0; j < n; j++) out[j] = s * r[j] * m->keff_inv[j];
                    row_span[nb] = m->span_on[i];
                    z[nb] = s; /* the row's scale until the right-hand side replaces it */
                    row_off[nb] = (int)(r - m->rows);
                    nb++;
                }
            }
            for (a = 0; a < nb; a++) {
                const double *r_a = m->rows + row_off[a];
                const double s_a = z[a];
                for (b = 0; b <= a; b++) {
                    double v = 0.0;
                    if (row_span[a] == row_span[b]) {
                        const double *bp = bd + (size_t)b * n;
                        for (j = 0; j < n; j++) v += r_a[j] * bp[j];
                        v *= s_a;
                    }
                    cap[(size_t)a * nb + b] = v + (a == b ? 1.0 : 0.0);
                }
            }
            for (a = 0; a < nb; a++) {
                const double *r = bd + (size_t)a * n, *g = rhs + (size_t)row_span[a] * n;
                double v = 0.0;
                for (j = 0; j < n; j++) v += r[j] * g[j];
                z[a] = v;
            }
            if (cholesky(cap, nb)) {
                snprintf(message, size, "effective matrix of the bridge is not positive definite");
                return 1;
            }
            cholesky_solve(cap, nb, z);
            for (a = 0; a < nb; a++) {
                const double *r = bd + (size_t)a * n;
                double *out = q_new + (size_t)row_span[a] * n;
                for (j = 0; j < n; j++) out[j] -= z[a] * r[j];
            }
        }
    } else {
        /* Full FE (solvers.FullSolver.solve): per span, rhs += M x_m + C x_c, then K_eff, or
           K_eff + a0 R^T W R for a span carrying contact masses. */
        int s;
        for (s = 0; s < m->n_spans; s++) {
            const int base = s * n;
            int massive = 0;
            for (i = 0; i < n; i++) {
                double v = 0.0;
                const double *Mr = m->M + (size_t)i * n, *Cr = m->C + (size_t)i * n;
                for (j = 0; j < n; j++) v += Mr[j] * x_m[base + j] + Cr[j] * x_c[base + j];
                rhs[base + i] += v;
            }
            for (i = 0; i < n; i++) q_new[base + i] = rhs[base + i];
            for (i = 0; i < k; i++) {
                const int c = m->on[i];
                if (m->span_on[i] == s && (mass[c] != 0.0 || J[c] != 0.0)) massive = 1;
            }
            if (!massive) {
                cholesky_solve(m->keff_chol, n, q_new + base);
                continue;
            }
            {
                double *gram = m->cap;
                int a, b;
                for (a = 0; a < n; a++)
                    for (b = 0; b <= a; b++)
                        gram[(size_t)a * n + b] = m->K[(size_t)a * n + b] +
                                                  m->a0 * m->M[(size_t)a * n + b] +
                                                  m->a1 * m->C[(size_t)a * n + b];
                for (i = 0; i < k; i++) {
                    const int c = m->on[i];
                    const double w[3] = {mass[c], J[c], mass[c]};
                    if (m->span_on[i] != s) continue;
                    for (f = 0; f < 3; f++) {
                        const double *r = m->rows + (size_t)i * 3 * n + f * n;
                        const double aw = m->a0 * w[f];
                        if (w[f] == 0.0) continue;
                        for (a = 0; a < n; a++) {
                            const double ra = aw * r[a];
                            if (ra == 0.0) continue;
                            for (b = 0; b <= a; b++) gram[(size_t)a * n + b] += ra * r[b];
                        }
                    }
                }
                if (cholesky(gram, n)) {
                    snprintf(message, size, "effective matrix of span %d is not positive definite", s + 1);
                    return 1;
                }
                cholesky_solve(gram, n, q_new + base);
            }
        }
    }
    /* Newmark update: qdd' = a0 (q' - q) - a2 qd - a3 qdd, qd' = qd + h ((1 - g) qdd + g qdd'). */
    for (j = 0; j < nd; j++) {
        const double a_new = m->a0 * (q_new[j] - q[j]) - m->a2 * qd[j] - m->a3 * qdd[j];
        qd[j] += m->h * (0.5 * qdd[j] + 0.5 * a_new);
        qdd[j] = a_new;
        q[j] = q_new[j];
    }
    return 0;
}

void bridge_monitor(const BridgeModel *m, int s, double *out) {
    const int n = m->n;
    const double *q = m->state + (size_t)s * n, *qdd = m->state + 2 * (size_t)m->n_dof + (size_t)s * n;
    double z = 0, az = 0, y = 0, ay = 0, roll = 0;
    int j;
    for (j = 0; j < n; j++) {
        z += q[j] * m->mid[j];
        az += qdd[j] * m->mid[j];
        y += q[j] * m->mid[n + j];
        ay += qdd[j] * m->mid[n + j];
        roll += q[j] * m->mid[2 * n + j];
    }
    out[0] = z; out[1] = az; out[2] = y; out[3] = ay; out[4] = roll;
}

void bridge_reset(BridgeModel *m) {
    memset(m->state, 0, sizeof(double) * 3 * (size_t)m->n_dof);
    m->n_on = 0;
}
