/*
 * FMI 2.0 Co-Simulation plumbing of the native Vehicle FMU (the equations are in model.c).
 *
 * vehicle_vars.h is generated at build time (fmus/native.py) from the modelDescription.xml of
 * the pythonfmu Vehicle: value references VR_<name>, names, start values and kinds of the Real
 * variables, and the GUID. The behaviour mirrors fmus/vehicle/tb_vehicle_slave.py:
 *
 * - every Real lives in one table indexed by value reference;
 * - parameters may be set until fmi2ExitInitializationMode, which validates them and assembles
 *   the matrices; outputs are valid in initialization mode (the car at rest under the inputs);
 * - fmi2DoStep(t, h) takes the inputs as the wheelset motion at t + h; a step size that differs
 *   from the current one by more than a relative 1e-9 rebuilds the Newmark constants;
 * - a non-finite value, an unknown value reference, setting an output or a fixed parameter after
 *   initialization, a bad parameter or a bad step size returns fmi2Error and logs a message that
 *   names the variable. Nothing here aborts the host;
 * - fmi2Instantiate takes parameter start values from <resources>/start_values.json when the FMU
 *   carries one (a copy made by `trainbridge export-ssp`), as if the host had set them; fmi2Reset
 *   returns to them. A file that cannot be read or applied fails fmi2Instantiate with a message;
 * - fmi2DoStep requires currentCommunicationPoint to be the FMU's time (the startTime of
 *   fmi2SetupExperiment, then the end of the previous step, within a relative 1e-9), as the
 *   pythonfmu Vehicle does;
 * - the live instances are registered: a call on a freed or foreign instance, or a second
 *   fmi2FreeInstance, returns fmi2Error (or nothing) instead of touching freed memory.
 *
 * What both native FMUs do alike (the registry, logging, fmi2Instantiate's checks, the start
 * values file, the checks of every get, set and step, serialized states, and the FMI functions
 * that are the same in both) is the shared layer of tb_fmi2.h, tb_fmi2.c and tb_fmi2_calls.h.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "tb_fmi2.h"
#include "vehicle_vars.h"

#define H_DEFAULT 1e-3
#define H_REL_TOL 1e-9
#define STATE_MAGIC 0x54425645484e3031ULL /* "TBVEHN01" */

enum { PHASE_INSTANTIATED, PHASE_INIT, PHASE_STEP, PHASE_TERMINATED };

/* Everything fmi2GetFMUstate saves: plain data, no pointers. */
typedef struct {
    double r[TB_N_REALS];
    VehicleModel model;  /* rigid contact (delta0 = 0) */
    HertzModel hertz;    /* Hertz contact (delta0 > 0) */
    int hertz_on;        /* which of the two runs */
    int model_valid;
    int initialized;
    int stale; /* parameters or inputs changed before initialization: outputs to refresh */
    int phase;
    double speed, x0, offsets[4];
    double time; /* the FMU's time: startTime, then the end of the last step */
} InstanceData;

typedef struct {
    TbHost host;
    InstanceData d;
    double start[TB_N_REALS]; /* start values: the model description's, then start_values.json */
    int file_starts;          /* start_values.json was applied */
} Instance;

static const TbTable TABLE = {TB_N_REALS, TB_REAL_NAMES, TB_REAL_KIND, NULL};


#define WS(k) VR_wheelset_##k##_y, VR_wheelset_##k##_roll, VR_wheelset_##k##_z
#define WS_V(k) VR_wheelset_##k##_vy, VR_wheelset_##k##_vroll, VR_wheelset_##k##_vz
#define WS_A(k) VR_wheelset_##k##_ay, VR_wheelset_##k##_aroll, VR_wheelset_##k##_az
#define WS_F(k) VR_wheelset_##k##_Fy, VR_wheelset_##k##_Mx, VR_wheelset_##k##_Fz
#define WS_FS(k) VR_wheelset_##k##_Fy_s, VR_wheelset_##k##_Mx_s, VR_wheelset_##k##_Fz_s
#define BODY_X(b) VR_##b##_y, VR_##b##_roll, VR_##b##_yaw, VR_##b##_z, VR_##b##_pitch
#define BODY_A(b) VR_##b##_ay, VR_##b##_aroll, VR_##b##_ayaw, VR_##b##_az, VR_##b##_apitch

static const fmi2ValueReference IN_U[TB_N_WHEELSET] = {WS(1), WS(2), WS(3), WS(4)};
static const fmi2ValueReference IN_V[TB_N_WHEELSET] = {WS_V(1), WS_V(2), WS_V(3), WS_V(4)};
static const fmi2ValueReference IN_A[TB_N_WHEELSET] = {WS_A(1), WS_A(2), WS_A(3), WS_A(4)};
static const fmi2ValueReference OUT_F[TB_N_WHEELSET] = {WS_F(1), WS_F(2), WS_F(3), WS_F(4)};
static const fmi2ValueReference OUT_FS[TB_N_WHEELSET] = {WS_FS(1), WS_FS(2), WS_FS(3), WS_FS(4)};
static const fmi2ValueReference OUT_X[4] = {VR_wheelset_1_x, VR_wheelset_2_x, VR_wheelset_3_x,
                                            VR_wheelset_4_x};
static const fmi2ValueReference OUT_M[4] = {VR_wheelset_1_m, VR_wheelset_2_m, VR_wheelset_3_m,
                                            VR_wheelset_4_m};
static const fmi2ValueReference OUT_J[4] = {VR_wheelset_1_J, VR_wheelset_2_J, VR_wheelset_3_J,
                                            VR_wheelset_4_J};
#define WS_SIDES(k) VR_wheelset_##k##_Fz_left, VR_wheelset_##k##_Fz_right, VR_wheelset_##k##_contact
static const fmi2ValueReference OUT_SIDES[12] = {WS_SIDES(1), WS_SIDES(2), WS_SIDES(3),
                                                 WS_SIDES(4)};
static const fmi2ValueReference OUT_DISP[TB_N_FREE] = {BODY_X(body), BODY_X(bogie_1),
                                                       BODY_X(bogie_2)};
static const fmi2ValueReference OUT_ACC[TB_N_FREE] = {BODY_A(body), BODY_A(bogie_1),
                                                      BODY_A(bogie_2)};

/* ---- the table and the model -------------------------------------------------------------- */

static void read_params(const InstanceData *d, VehicleParams *p) {
    p->m_c = d->r[VR_m_c]; p->J_cx = d->r[VR_J_cx]; p->J_cy = d->r[VR_J_cy];
    p->J_cz = d->r[VR_J_cz]; p->m_t = d->r[VR_m_t]; p->J_tx = d->r[VR_J_tx];
    p->J_ty = d->r[VR_J_ty]; p->J_tz = d->r[VR_J_tz]; p->m_w = d->r[VR_m_w];
    p->J_wx = d->r[VR_J_wx]; p->k1z = d->r[VR_k1z]; p->k1y = d->r[VR_k1y];
    p->c1z = d->r[VR_c1z]; p->c1y = d->r[VR_c1y]; p->k2z = d->r[VR_k2z];
    p->k2y = d->r[VR_k2y]; p->c2z = d->r[VR_c2z]; p->c2y = d->r[VR_c2y];
    p->s = d->r[VR_s]; p->d = d->r[VR_d]; p->d1 = d->r[VR_d1]; p->d2 = d->r[VR_d2];
    p->b = d->r[VR_b]; p->h1 = d->r[VR_h1]; p->h2 = d->r[VR_h2]; p->h3 = d->r[VR_h3];
    p->L_c = d->r[VR_L_c]; p->g = d->r[VR_g];
}

static void gather(const InstanceData *d, const fmi2ValueReference *vr, double *out, int n) {
    int i;
    for (i = 0; i < n; i++) out[i] = d->r[vr[i]];
}

static void write_outputs(InstanceData *d, double t) {
    const VehicleModel *m = &d->model;
    const HertzModel *hz = &d->hertz;
    const double *forces = d->hertz_on ? hz->forces : m->forces;
    const double *forces_s = d->hertz_on ? hz->forces_s : m->forces_s;
    const double *disp = d->hertz_on ? hz->x : m->z, *acc = d->hertz_on ? hz->a : m->z + 30;
    double sides[12];
    int i;
    for (i = 0; i < 4; i++) d->r[OUT_X[i]] = (d->x0 + d->speed * t) - d->offsets[i];
    for (i = 0; i < TB_N_WHEELSET; i++) {
        d->r[OUT_F[i]] = forces[i];
        d->r[OUT_FS[i]] = forces_s[i];
    }
    for (i = 0; i < TB_N_FREE; i++) {
        d->r[OUT_DISP[i]] = disp[i];
        d->r[OUT_ACC[i]] = acc[i];
    }
    if (d->hertz_on)
        hertz_wheel_loads(hz, sides);
    else
        vehicle_wheel_loads(m, sides);
    for (i = 0; i < 12; i++) d->r[OUT_SIDES[i]] = sides[i];
}

/* Build the model at rest under the current inputs and write the outputs at t = 0. */
static fmi2Status start(Instance *inst) {
    InstanceData *d = &inst->d;
    VehicleParams p;
    double h = d->model_valid ? (d->hertz_on ? d->hertz.h : d->model.h) : H_DEFAULT;
    double u[TB_N_WHEELSET], v[TB_N_WHEELSET], a[TB_N_WHEELSET];
    double delta0 = d->r[VR_delta0];
    char text[400];
    int i, failed;
    read_params(d, &p);
    if (!(d->r[VR_speed] >= 0.0) || !isfinite(d->r[VR_speed]))
        return tb_error(&inst->host, "speed must be non-negative, got %.17g m/s", d->r[VR_speed]);
    if (vehicle_check_delta0(delta0, text, sizeof(text))) return tb_error(&inst->host, "%s", text);
    d->hertz_on = delta0 > 0.0;
    if (d->hertz_on)
        failed = hertz_init(&d->hertz, &p, hertz_constant_of(&p, delta0), h, text, sizeof(text));
    else
        failed = vehicle_init(&d->model, &p, h, text, sizeof(text));
    if (failed) {
        d->model_valid = 0;
        return tb_error(&inst->host, "%s", text);
    }
    d->model_valid = 1;
    d->speed = d->r[VR_speed];
    d->x0 = d->r[VR_x0];
    vehicle_offsets(&p, d->offsets);
    for (i = 0; i < 4; i++) { /* the mass a carrier holds at the contact: none under Hertz */
        d->r[OUT_M[i]] = d->hertz_on ? 0.0 : p.m_w;
        d->r[OUT_J[i]] = d->hertz_on ? 0.0 : p.J_wx;
    }
    gather(d, IN_U, u, TB_N_WHEELSET);
    gather(d, IN_V, v, TB_N_WHEELSET);
    gather(d, IN_A, a, TB_N_WHEELSET);
    if (d->hertz_on)
        hertz_reset(&d->hertz, u, v, a);
    else
        vehicle_reset(&d->model, u, v, a);
    write_outputs(d, 0.0);
    return fmi2OK;
}

static void restart_data(Instance *inst) {
    InstanceData *d = &inst->d;
    memset(d, 0, sizeof(*d));
    memcpy(d->r, inst->start, sizeof(d->r));
    d->stale = inst->file_starts; /* the outputs in TB_REAL_START are those of the defaults */
    d->phase = PHASE_INSTANTIATED;
}

/* A call on an instance this library did not create, or has freed, returns fmi2Error (its logger
 * went with it: nothing can be logged). */
#define CHECK_INSTANCE(c) TB_CHECK_INSTANCE(Instance, c)

/* ---- the hooks of the shared get/set skeleton (tb_fmi2_calls.h) ---------------------------- */

/* Parameters may be set until fmi2ExitInitializationMode has built the car. */
static int parameters_settable(const Instance *inst) { return !inst->d.initialized; }

/* Before initialization the outputs follow what was set: the car at rest under the inputs. */
static fmi2Status refresh_outputs(Instance *inst) {
    if (!inst->d.stale) return fmi2OK;
    inst->d.stale = 0;
    return start(inst);
}

static void values_set(Instance *inst, const fmi2ValueReference vr[], size_t nvr) {
    (void)vr;
    (void)nvr;
    if (!inst->d.initialized) inst->d.stale = 1;
}

#include "tb_fmi2_calls.h"

/* ---- life cycle --------------------------------------------------------------------------- */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *inst;
    int found;
    (void)visible;
    inst = (Instance *)tb_instance_new(sizeof(Instance), instanceName, fmuType, fmuGUID,
                                       TB_MODEL_GUID, functions, loggingOn);
    if (!inst) return NULL;
    memcpy(inst->start, TB_REAL_START, sizeof(inst->start));
    found = tb_instance_start_values(&inst->host, fmuResourceLocation, &TABLE, inst->start);
    if (found < 0) {
        tb_instance_free(inst);
        return NULL;
    }
    inst->file_starts = found;
    restart_data(inst);
    return tb_instance_open(inst, "native C vehicle");
}

void fmi2FreeInstance(fmi2Component c) {
    if (!tb_live_find(TB_LIVE_FMI2, c, 1)) return; /* NULL, never created here, or freed already */
    tb_instance_free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    CHECK_INSTANCE(c);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (inst->d.phase != PHASE_INSTANTIATED)
        return tb_error(&inst->host, "fmi2SetupExperiment is allowed only after fmi2Instantiate");
    if (!isfinite(startTime))
        return tb_error(&inst->host, "startTime must be finite, got %g s", startTime);
    inst->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (inst->d.phase != PHASE_INSTANTIATED)
        return tb_error(&inst->host,
                        "fmi2EnterInitializationMode is allowed only after fmi2Instantiate");
    inst->d.phase = PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fmi2Status status;
    CHECK_INSTANCE(c);
    if (inst->d.phase != PHASE_INIT)
        return tb_error(&inst->host,
                        "fmi2ExitInitializationMode is allowed only in initialization mode");
    inst->d.stale = 0;
    status = start(inst);
    if (status != fmi2OK) return status;
    inst->d.initialized = 1;
    inst->d.phase = PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE(c);
    inst->d.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_INSTANCE(c);
    restart_data(inst);
    return fmi2OK;
}

/* ---- state -------------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    InstanceData *copy;
    CHECK_INSTANCE(c);
    if (!FMUstate) return tb_error(&inst->host, "fmi2GetFMUstate: FMUstate must not be NULL");
    copy = (InstanceData *)(*FMUstate ? *FMUstate : malloc(sizeof(InstanceData)));
    if (!copy) return tb_error(&inst->host, "fmi2GetFMUstate: out of memory");
    memcpy(copy, &inst->d, sizeof(InstanceData));
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK_INSTANCE(c);
    if (!FMUstate) return tb_error(&inst->host, "fmi2SetFMUstate: FMUstate must not be NULL");
    memcpy(&inst->d, FMUstate, sizeof(InstanceData));
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_INSTANCE(c);
    (void)FMUstate;
    if (!size)
        return tb_error(&inst->host, "fmi2SerializedFMUstateSize: size must not be NULL");
    *size = tb_state_serialized_size(sizeof(InstanceData));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    CHECK_INSTANCE(c);
    if (!FMUstate || !serializedState)
        return tb_error(&inst->host, "fmi2SerializeFMUstate: NULL argument");
    return tb_state_serialize(&inst->host, STATE_MAGIC, FMUstate, sizeof(InstanceData),
                              serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    InstanceData *copy;
    size_t payload;
    CHECK_INSTANCE(c);
    if (!serializedState || !FMUstate)
        return tb_error(&inst->host, "fmi2DeSerializeFMUstate: NULL argument");
    payload = tb_state_payload(&inst->host, STATE_MAGIC, serializedState, size,
                               sizeof(InstanceData));
    if (!payload) return fmi2Error;
    if (payload != sizeof(InstanceData))
        return tb_error(&inst->host, "fmi2DeSerializeFMUstate: the bytes are not a state of this "
                        "FMU");
    copy = (InstanceData *)(*FMUstate ? *FMUstate : malloc(sizeof(InstanceData)));
    if (!copy) return tb_error(&inst->host, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState + TB_STATE_HEADER, sizeof(InstanceData));
    *FMUstate = copy;
    return fmi2OK;
}

/* ---- co-simulation ------------------------------------------------------------------------ */

/* A communication step h under Hertz contact: split into the fewest equal sub-steps no longer
   than hertz_max_step, the rail motion linear between the step's start and end. */
static fmi2Status hertz_do_step(Instance *inst, double h) {
    InstanceData *d = &inst->d;
    HertzModel *m = &d->hertz;
    double start[3 * TB_N_WHEELSET], end[3 * TB_N_WHEELSET], mid[3 * TB_N_WHEELSET];
    double n_real = ceil(h / hertz_max_step(m) - 1e-9), hs;
    int n_sub, i, j;
    char text[400];
    if (n_real > 1e6)
        return tb_error(&inst->host,
                        "communicationStepSize %g s needs more than 10^6 Hertz sub-steps", h);
    n_sub = n_real > 1.0 ? (int)n_real : 1;
    hs = h / n_sub;
    if (fabs(hs - m->h) > H_REL_TOL * m->h) {
        if (hertz_set_step_size(m, hs, text, sizeof(text)))
            return tb_error(&inst->host, "%s", text);
        tb_log(&inst->host, fmi2OK, "logAll", "Newmark constants rebuilt for h = %g s "
                    "(%d sub-steps)", hs, n_sub);
    }
    gather(d, IN_U, end, TB_N_WHEELSET);
    gather(d, IN_V, end + TB_N_WHEELSET, TB_N_WHEELSET);
    gather(d, IN_A, end + 2 * TB_N_WHEELSET, TB_N_WHEELSET);
    if (n_sub == 1) {
        if (hertz_step(m, end, end + 12, end + 24, text, sizeof(text)))
            return tb_error(&inst->host, "%s", text);
        return fmi2OK;
    }
    memcpy(start, m->u, sizeof(m->u));
    memcpy(start + 12, m->ud, sizeof(m->ud));
    memcpy(start + 24, m->udd, sizeof(m->udd));
    for (i = 1; i <= n_sub; i++) {
        double w = (double)i / n_sub;
        for (j = 0; j < 3 * TB_N_WHEELSET; j++) mid[j] = (1.0 - w) * start[j] + w * end[j];
        if (hertz_step(m, mid, mid + 12, mid + 24, text, sizeof(text)))
            return tb_error(&inst->host, "%s", text);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    InstanceData *d;
    double u[TB_N_WHEELSET], v[TB_N_WHEELSET], a[TB_N_WHEELSET];
    double h = communicationStepSize;
    CHECK_INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    d = &inst->d;
    if (d->phase != PHASE_STEP || !d->model_valid)
        return tb_error(&inst->host,
                        "fmi2DoStep is allowed only after fmi2ExitInitializationMode");
    if (tb_refused_step(&inst->host, currentCommunicationPoint, h, d->time)) return fmi2Error;
    if (d->hertz_on) {
        fmi2Status status = hertz_do_step(inst, h);
        if (status != fmi2OK) return status;
    } else {
        if (fabs(h - d->model.h) > H_REL_TOL * d->model.h) {
            char text[400];
            if (vehicle_set_step_size(&d->model, h, text, sizeof(text)))
                return tb_error(&inst->host, "%s", text);
            tb_log(&inst->host, fmi2OK, "logAll", "Newmark constants rebuilt for h = %g s", h);
        }
        gather(d, IN_U, u, TB_N_WHEELSET);
        gather(d, IN_V, v, TB_N_WHEELSET);
        gather(d, IN_A, a, TB_N_WHEELSET);
        vehicle_step(&d->model, u, v, a);
    }
    write_outputs(d, currentCommunicationPoint + h);
    d->time = currentCommunicationPoint + h;
    return fmi2OK;
}

