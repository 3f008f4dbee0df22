/*
 * One rail car with 15 degrees of freedom: the equations of the native Vehicle FMU.
 *
 * The same model as fmus/vehicle/kernel.py (Yu, Mao, Guo & Guo 2016, Section 2.1.2, Table 2):
 * a car body and two bogies, rigid, five DOF each (y, roll, yaw, z, pitch), on four wheelsets
 * whose (y, roll, z) follow the rail. Axes x forward, y left, z up; right-hand rotations.
 * Newmark-beta, average acceleration, with the wheelset motion at the step end.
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

/* 0 if the contact parameter delta0 [m] is 0 (the native vehicle has rigid contact only; the
   Hertz contact of delta0 > 0 is the pythonfmu Vehicle's), else 1 with a message naming it. */
int vehicle_check_contact(double delta0, char *message, size_t size);

#endif
