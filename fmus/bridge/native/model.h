/*
 * Simply supported 3D beam spans carrying moving contacts: the equations of the native Bridge FMU.
 *
 * The same model as fmus/bridge/kernel.py, beam.py and solvers.py (Yu, Mao, Guo & Guo 2016,
 * Sections 2.1.3 and 3.1, Table 1, Eqs. 6, 12a, 12e; fmus/bridge/README.md has the equations):
 * every span is its own beam of n_elements 3D Euler-Bernoulli elements (6 DOF per node, Hermite
 * cubics in both bending planes, linear axial and twist, consistent masses), solved in modal
 * coordinates (the lowest n_modes non-axial modes of a span, mass-normalised) or, with
 * n_modes = 0, in full finite-element coordinates. Contacts add their mass m and roll inertia J
 * to the mass matrix (Eq. 12a); Newmark average acceleration with the loads at the step end.
 *
 * This file and model.c know nothing of FMI; fmi2.c is the FMI 2.0 plumbing. The one generalized
 * symmetric eigen-solution (K phi = lambda M phi of a span) is Eigen's, in eigen_sygv.cpp.
 */
#ifndef TB_BRIDGE_MODEL_H
#define TB_BRIDGE_MODEL_H

#include <stddef.h>

/* Parameters of the bridge, SI units; the names are the FMI parameter names. The three counts
   are FMI Integers, held here as doubles so that model.c checks them as the kernel does. */
typedef struct {
    double n_spans, span_length, n_elements, m, EI_y, EI_z, GI_t, I_0, rho, E, damping_ratio, e,
        h4, n_modes;
} BridgeParams;

/* Where the on-bridge contacts are, and the step's work arrays. */
typedef struct {
    BridgeParams p;
    int n_spans, n_elements, n_modes;
    int n_contacts;
    int n_free;     /* free FE DOFs of a span */
    int n;          /* coordinates per span: n_modes, or n_free for full FE */
    int n_dof;      /* n_spans * n */
    double length;  /* n_spans * span_length [m] */
    double inv_le;  /* n_elements / span_length [1/m] */
    double alpha, beta;  /* Rayleigh damping C = alpha M + beta K [1/s, s] */
    double h, a0, a1, a2, a3, a4, a5;  /* step size [s] and Newmark constants */
    /* modal (n_modes > 0): diagonal matrices over the modes */
    double *k_diag, *c_diag, *keff_inv;   /* (n) */
    /* full FE (n_modes = 0): dense span matrices, row-major (n x n) */
    double *M, *C, *K, *keff_chol;        /* keff_chol: Cholesky factor L of K + a0 M + a1 C */
    double *poly;   /* (n_elements, 4, 3, n): rows (y, roll, z) at the contact = sum_p xi^p poly[e][p] */
    double *mid;    /* (3, n): centroid (z, y, roll) at mid-span over one span's coordinates */
    double *state;  /* (3, n_dof): q, q dot, q ddot, span-major */
    /* contacts */
    int n_on;       /* contacts on the bridge */
    int *on;        /* (n_contacts) their indices */
    int *span_on;   /* (n_contacts) their span */
    double *rows;   /* (n_contacts, 3, n): their rows over their own span's coordinates */
    /* work */
    double *x_m, *x_c, *q_new, *work;  /* (n_dof) each; work (n_dof) */
    double *cap, *bd, *z;              /* Woodbury / full-FE per-span systems */
    int *idx;
} BridgeModel;

/* 0 if every parameter is acceptable, else 1 with a message naming the first bad one (the
   kernel's BridgeParams rules and messages). */
int bridge_check_params(const BridgeParams *p, char *message, size_t size);

/* Assemble one span, solve its modes, choose the coordinates, allocate; h is the step size [s].
   The state is at rest, every contact off the bridge. 0, or 1 with a message. */
int bridge_init(BridgeModel *m, const BridgeParams *p, int n_contacts, double h, char *message,
                size_t size);

/* Release what bridge_init allocated (safe on a zeroed model). */
void bridge_free(BridgeModel *m);

/* Newmark constants and the contact-free effective matrix for step size h [s]. 0 or 1 + message. */
int bridge_set_step_size(BridgeModel *m, double h, char *message, size_t size);

/* Place the contacts at positions x (n_contacts) [m], finite; outside [0, length] = rigid ground. */
void bridge_set_contacts(BridgeModel *m, const double *x);

/* The deck motion at the contacts with the current state: out (9, n_contacts), rows
   y, roll, z, vy, vroll, vz, ay, aroll, az; 0 off the bridge. */
void bridge_contact_motion(const BridgeModel *m, double *out);

/* One step t_n -> t_n + h under the loads at the step end (each n_contacts). 0, or 1 + message
   (an effective matrix that is not positive definite). */
int bridge_step(BridgeModel *m, const double *Fy, const double *Mx, const double *Fz,
                const double *mass, const double *J, char *message, size_t size);

/* Mid-span centroid motion of span s (0-based < n_spans): out (5) z, az, y, ay, roll. */
void bridge_monitor(const BridgeModel *m, int s, double *out);

/* Back to rest (the model keeps its matrices). */
void bridge_reset(BridgeModel *m);

/* The generalized symmetric-definite eigenproblem K v = lambda M v (eigen_sygv.cpp, Eigen):
   K, M row-major (n x n), M positive definite. lambda ascending (n), V row-major (n x n) with
   column i the M-normalised vector of lambda_i. 0, or 1 if M is not positive definite or the
   iteration failed. */
#ifdef __cplusplus
extern "C" {
#endif
int tb_sygv(int n, const double *K, const double *M, double *lambda, double *V);
#ifdef __cplusplus
}
#endif

#endif
