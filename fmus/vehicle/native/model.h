/*
 * One rail car with 15 degrees of freedom: the equations of the native Vehicle FMU.
 *
 * The same model as fmus/vehicle/kernel.py (Yu, Mao, Guo & Guo 2016, Section 2.1.2, Table 2):
 * a car body and two bogies, rigid, five DOF each (y, roll, yaw, z, pitch), on four wheelsets
 * whose (y, roll, z) follow the rail. Axes x forward, y left, z up; right-hand rotations.
 * Newmark-beta, average acceleration, with the wheelset motion at the step end.
 * Under Hertz contact (HertzModel, below) the wheelsets' roll and vertical motion are free.
 *
 * This file and model.c know nothing of FMI; fmi2.c is the FMI 2.0 plumbing.
 */
#ifndef TB_VEHICLE_MODEL_H
#define TB_VEHICLE_MODEL_H

#include <stddef.h>

#define TB_N_FREE 15      /* free DOFs x: body, bogie 1, bogie 2, each (y, roll, yaw, z, pitch) */
#define TB_N_WHEELSET 12  /* prescribed DOFs u_w: wheelsets 1..4, each (y, roll, z) */
#define TB_N_STATE 81     /* z = (x, xdot, xddot, u_w, u_w dot, u_w ddot) */
#define TB_N_STEP_IN 69   /* z[0:69]: (x, xdot, xddot, u_w, u_w dot) */
#define TB_N_STEP_OUT 57  /* (x, xdot, xddot) at the step end, then the 12 wheel forces F_s */

/* Parameters of one car, SI units; the names are the FMI parameter names. */
typedef struct {
    double m_c, J_cx, J_cy, J_cz;   /* body mass [kg], roll/pitch/yaw mass moments [kg m2] */
    double m_t, J_tx, J_ty, J_tz;   /* bogie mass [kg], roll/pitch/yaw mass moments [kg m2] */
    double m_w, J_wx;               /* wheelset mass [kg], roll mass moment [kg m2] */
    double k1z, k1y, c1z, c1y;      /* primary stiffness [N/m], damping [N s/m], per side */
    double k2z, k2y, c2z, c2y;      /* secondary stiffness [N/m], damping [N s/m], per side */
    double s, d, d1, d2, b;         /* half pivot distance, half wheelbase, half spans [m] */
    double h1, h2, h3;              /* heights [m] (see fmus/vehicle/README.md) */
    double L_c, g;                  /* car length [m], gravitational acceleration [m/s2] */
} VehicleParams;

/* The car's stepping kernel: matrices assembled from VehicleParams, state and wheel forces. */
typedef struct {
    VehicleParams p;
    double h;                                      /* step size [s] */
    double mass[TB_N_FREE];                        /* diagonal of M */
    double excitation_map[TB_N_FREE][24];          /* -[K_vw, C_vw] */
    double force_map_x[TB_N_WHEELSET][30];         /* [K_fv, C_fv] over (x, xdot) */
    double force_map_w[TB_N_WHEELSET][24];         /* [K_fw, C_fw] over (u_w, u_w dot) */
    double f_static[TB_N_WHEELSET];                /* (0, 0, g (m_c/4 + m_t/2 + m_w)) per wheelset */
    double m_fw[TB_N_WHEELSET];                    /* (-m_w, -J_wx, +m_w) per wheelset */
    double K[TB_N_FREE][TB_N_FREE], C[TB_N_FREE][TB_N_FREE];
    double step_map[TB_N_STEP_OUT][TB_N_STEP_IN];  /* one step: next = step_map z[0:69] */
    double step_cols[TB_N_STEP_IN][TB_N_STEP_OUT]; /* its transpose (column j = step_cols[j]) */
    double z[TB_N_STATE];                          /* state */
    double forces_s[TB_N_WHEELSET];                /* wheel forces without the wheelset inertia */
    double forces[TB_N_WHEELSET];                  /* wheel forces with the wheelset inertia */
} VehicleModel;

/* 0 if every parameter is acceptable, else 1 with a message naming the first bad one. */
int vehicle_check_params(const VehicleParams *p, char *message, size_t size);

/* Assemble the matrices and the step map for step size h [s]; the state is zeroed.
   0 on success, else 1 with a message (bad parameter or step size). */
int vehicle_init(VehicleModel *m, const VehicleParams *p, double h, char *message, size_t size);

/* Change the step size (rebuilds the Newmark constants, keeps the state). 0 or 1 + message. */
int vehicle_set_step_size(VehicleModel *m, double h, char *message, size_t size);

/* Back to rest (x = xdot = 0) under the wheelset motion u, v, a (each 12, may be NULL = 0),
   with the acceleration that satisfies the equation of motion. */
void vehicle_reset(VehicleModel *m, const double *u, const double *v, const double *a);

/* One step of size m->h under the wheelset motion at the step end (each 12). */
void vehicle_step(VehicleModel *m, const double *u, const double *v, const double *a);

/* Distance of each wheelset behind the car's front end [m]: L_c/2 - x_k. */
void vehicle_offsets(const VehicleParams *p, double offsets[4]);

/* The wheel loads of each wheelset from its resultant (the rigid wheelset's contacts at +-b, the
   lateral force at the wheelset centre): out[3k] = Fz/2 - Mx/(2b) (left), out[3k + 1] =
   Fz/2 + Mx/(2b) (right), out[3k + 2] = 1 while both are positive, else 0. */
void vehicle_wheel_loads(const VehicleModel *m, double out[12]);

/* 0 if the contact parameter delta0 [m] is 0, else 1 with a message naming it: the check of an FMI
   layer that runs the rigid model (VehicleModel) only. fmi2.c runs both and checks delta0 with
   vehicle_check_delta0 (below). */
int vehicle_check_contact(double delta0, char *message, size_t size);

/* ---- Hertz wheel-rail contact (the same model as fmus/vehicle/hertz.py) ----------------------

   Each wheelset k gets its roll theta_k and vertical z_k as free DOFs (laterally it still follows
   the rail), and each wheel stands on the rail through P = (max(delta, 0) / G)^(3/2), delta =
   delta0 - e with the elongation e = (z_k +- b theta_k) - (u_z +- b u_theta) (left +b, right -b),
   delta0 = G P0^(2/3), P0 = g (m_c/4 + m_t/2 + m_w) / 2. The car is linear on the linearised
   stiffness k_H = (3/2) P0^(1/3) / G per wheel; the remainder N = P - P0 - k_H (delta - delta0)
   enters through L = e_x^T:

       M X'' + C X' + K X = -K_vw u - C_vw u' + L N(delta)     X: 15 car DOFs + (theta_k, z_k) x 4

   The implicit Newmark step solves for N by a fixed-point (chord) iteration on the eight wheel
   compressions with the step's constant inverse, until no N changes by more than
   TB_HERTZ_CHORD_TOLERANCE P0 (at most TB_HERTZ_CHORD_MAX_ITERATIONS). */
#define TB_N_HERTZ 23  /* free DOFs under Hertz contact: the 15 of the car, (theta, z) x 4 */
#define TB_N_WHEELS 8  /* wheels, (left, right) per wheelset */
#define TB_HERTZ_CHORD_TOLERANCE 1e-10
#define TB_HERTZ_CHORD_MAX_ITERATIONS 50
#define TB_HERTZ_STEPS_PER_PERIOD 20 /* (sub-)steps per period of the wheelset's contact mode */

typedef struct {
    VehicleParams p;
    double h;                              /* step size [s] */
    double G, P0, delta0, k_H;             /* Hertz constant [m/N^(2/3)], P0 [N], delta0 [m], k_H [N/m] */
    double mass[TB_N_HERTZ];               /* diagonal of M */
    double K[TB_N_HERTZ][TB_N_HERTZ], C[TB_N_HERTZ][TB_N_HERTZ];
    double K_vw[TB_N_HERTZ][TB_N_WHEELSET], C_vw[TB_N_HERTZ][TB_N_WHEELSET];
    double K_fv[TB_N_WHEELSET][TB_N_HERTZ], C_fv[TB_N_WHEELSET][TB_N_HERTZ];
    double K_fw[TB_N_WHEELSET][TB_N_WHEELSET], C_fw[TB_N_WHEELSET][TB_N_WHEELSET];
    double F_N[TB_N_WHEELSET][TB_N_WHEELS]; /* wheel forces on the rail per unit N */
    double f_static[TB_N_WHEELSET];        /* (0, 0, 2 P0) per wheelset */
    double m_fw[TB_N_WHEELSET];            /* (-m_w, 0, 0) per wheelset: the rail's lateral mass */
    double e_x[TB_N_WHEELS][TB_N_HERTZ], e_u[TB_N_WHEELS][TB_N_WHEELSET]; /* e = e_x X + e_u u */
    double A_inv[TB_N_HERTZ][TB_N_HERTZ];  /* (K + a0 M + a1 C)^-1 */
    double AL[TB_N_HERTZ][TB_N_WHEELS];    /* A_inv L: displacement per unit N */
    double x[TB_N_HERTZ], v[TB_N_HERTZ], a[TB_N_HERTZ];                 /* X, X', X'' */
    double u[TB_N_WHEELSET], ud[TB_N_WHEELSET], udd[TB_N_WHEELSET];     /* rail motion */
    double N[TB_N_WHEELS];                 /* remainder of the last step's iteration */
    double forces[TB_N_WHEELSET];          /* (Fy, Mx, Fz) on the rail per wheelset */
    double forces_s[TB_N_WHEELSET];        /* the same (the vehicle owns every inertia) */
    double wheels[TB_N_WHEELS];            /* wheel loads P (left, right) per wheelset [N] */
    int iterations;                        /* chord iterations of the last step */
} HertzModel;

/* 0 if delta0 [m] is in [0, 0.01) (0: rigid contact, > 0: Hertz contact), else 1 with a message
   naming it (the pythonfmu Vehicle's rule and words). */
int vehicle_check_delta0(double delta0, char *message, size_t size);

/* G = delta0 / P0^(2/3) [m/N^(2/3)] of the static compression delta0 [m]. */
double hertz_constant_of(const VehicleParams *p, double delta0);

/* Assemble the Hertz car for the Hertz constant G > 0 and step size h, at rest on a smooth rail.
   0 on success, else 1 with a message. */
int hertz_init(HertzModel *m, const VehicleParams *p, double G, double h, char *message,
               size_t size);

/* Change the step size (rebuilds A_inv and AL, keeps the state). 0 or 1 + message. */
int hertz_set_step_size(HertzModel *m, double h, char *message, size_t size);

/* Longest (sub-)step [s]: 1/20 of the period of the wheelset's contact mode sqrt(2 k_H/m_w)/2pi. */
double hertz_max_step(const HertzModel *m);

/* At rest, the wheelsets on the rail under the rail motion u, v, a (each 12, may be NULL = 0):
   theta_k, z_k and their rates the rail's, the acceleration from the equations of motion. */
void hertz_reset(HertzModel *m, const double *u, const double *v, const double *a);

/* One step of size m->h to the rail motion at the step end (each 12). 0, or 1 with a message if
   the chord iteration did not converge (the state is then not advanced). */
int hertz_step(HertzModel *m, const double *u, const double *v, const double *a, char *message,
               size_t size);

/* Per wheelset: out[3k] = P_left, out[3k + 1] = P_right [N], out[3k + 2] = 1 while both carry
   load, else 0 (the layout of vehicle_wheel_loads). */
void hertz_wheel_loads(const HertzModel *m, double out[12]);

#endif
