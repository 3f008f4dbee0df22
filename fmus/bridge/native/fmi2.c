/*
 * FMI 2.0 Co-Simulation plumbing of the native Bridge FMU (the equations are in model.c).
 *
 * bridge_vars.h is generated at build time (fmus/native.py) from the modelDescription.xml of the
 * pythonfmu Bridge: names, kinds, types and start values of every variable (one table indexed by
 * value reference; the Integer parameters n_spans, n_elements, n_modes are whole numbers in it),
 * the value references of the parameters, contacts and monitors, and the GUID. The behaviour
 * mirrors fmus/bridge/tb_bridge_slave.py and fmus/slave_support.py:
 *
 * - states instantiated -> initialization -> stepping -> terminated, and error after a failed
 *   fmi2ExitInitializationMode or fmi2DoStep (left by fmi2Reset or fmi2SetFMUstate only);
 * - parameters may be set until fmi2ExitInitializationMode, which validates them with the
 *   kernel's rules and assembles the span; every output is 0 until then;
 * - the contact outputs depend on the contact positions (feedthrough): after a contact[c].x is
 *   set, the next fmi2GetReal recomputes them at the new positions with the current state;
 * - fmi2DoStep(t, h) takes the inputs as the loads at t + h; t must be the FMU's time, h positive
 *   and finite; a new h rebuilds the Newmark constants and keeps the state;
 * - a non-finite value, an unknown value reference, a value of the other type, setting an output
 *   or a fixed parameter after initialization, a bad parameter or a bad step returns fmi2Error and
 *   logs a message naming the variable. Nothing here aborts the host;
 * - fmi2Instantiate takes parameter start values from <resources>/start_values.json when the FMU
 *   carries one; fmi2Reset returns to them;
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

#include "bridge_vars.h"
#include "fmi2Functions.h"
#include "model.h"
#include "tb_fmi2.h"

#define H_DEFAULT 1e-3
#define STATE_MAGIC 0x54424252494e3031ULL /* "TBBRIN01" */

enum { PHASE_INSTANTIATED, PHASE_INIT, PHASE_STEP, PHASE_TERMINATED, PHASE_ERROR };
static const char *const PHASE_NAME[] = {"instantiated", "initialization", "stepping",
                                         "terminated", "error"};

/* What fmi2GetFMUstate saves besides the bridge's (q, q dot, q ddot). */
typedef struct {
    double r[TB_N_VARS];
    int phase;
    int dirty; /* contact positions set since they were last placed */
    double time;
} Head;

typedef struct {
    TbHost host;
    Head d;
    BridgeModel model;
    int model_valid;
    double start[TB_N_VARS]; /* the model description's start values, then start_values.json */
    double motion[9 * TB_N_CONTACTS];
    double x[TB_N_CONTACTS], load[5][TB_N_CONTACTS];
} Instance;

static const TbTable TABLE = {TB_N_VARS, TB_VAR_NAMES, TB_VAR_KIND, TB_VAR_INTEGER};


/* A saved state: the head and n_state doubles of the bridge's state. */
typedef struct {
    Head d;
    int model_valid;
    int n_state;
    double state[1];
} Saved;

/* ---- status ------------------------------------------------------------------------------ */

/* fmi2Error unless the instance is in one of the phases of the mask (Lifecycle.require). */
static int refused(Instance *inst, const char *call, unsigned mask) {
    if (mask & (1u << inst->d.phase)) return 0;
    tb_error(&inst->host, "%s is not allowed in the %s state%s", call, PHASE_NAME[inst->d.phase],
             inst->d.phase == PHASE_ERROR
                 ? "; after an error only fmi2Reset, fmi2SetFMUstate or fmi2FreeInstance" : "");
    return 1;
}
#define IN(phase) (1u << (phase))

/* ---- the table and the model -------------------------------------------------------------- */

static void read_params(const Instance *inst, BridgeParams *p) {
    const double *r = inst->d.r;
    p->n_spans = r[TB_PARAM_VR[0]]; p->span_length = r[TB_PARAM_VR[1]];
    p->n_elements = r[TB_PARAM_VR[2]]; p->m = r[TB_PARAM_VR[3]]; p->EI_y = r[TB_PARAM_VR[4]];
    p->EI_z = r[TB_PARAM_VR[5]]; p->GI_t = r[TB_PARAM_VR[6]]; p->I_0 = r[TB_PARAM_VR[7]];
    p->rho = r[TB_PARAM_VR[8]]; p->E = r[TB_PARAM_VR[9]]; p->damping_ratio = r[TB_PARAM_VR[10]];
    p->e = r[TB_PARAM_VR[11]]; p->h4 = r[TB_PARAM_VR[12]]; p->n_modes = r[TB_PARAM_VR[13]];
}

/* Place the contacts at the positions in the table and write the contact outputs. */
static void place_contacts(Instance *inst) {
    int q, c;
    for (c = 0; c < TB_N_CONTACTS; c++) inst->x[c] = inst->d.r[TB_CONTACT_IN_VR[0][c]];
    bridge_set_contacts(&inst->model, inst->x);
    bridge_contact_motion(&inst->model, inst->motion);
    for (q = 0; q < 9; q++)
        for (c = 0; c < TB_N_CONTACTS; c++)
            inst->d.r[TB_CONTACT_OUT_VR[q][c]] = inst->motion[q * TB_N_CONTACTS + c];
    inst->d.dirty = 0;
}

static void write_monitors(Instance *inst) {
    int s, q, n = inst->model.n_spans < TB_N_SPANS_MONITORED ? inst->model.n_spans
                                                            : TB_N_SPANS_MONITORED;
    double out[5];
    for (s = 0; s < n; s++) {
        bridge_monitor(&inst->model, s, out);
        for (q = 0; q < 5; q++) inst->d.r[TB_MONITOR_VR[s][q]] = out[q];
    }
}

static void restart_data(Instance *inst) {
    if (inst->model_valid) bridge_free(&inst->model);
    inst->model_valid = 0;
    memset(&inst->d, 0, sizeof(inst->d));
    memcpy(inst->d.r, inst->start, sizeof(inst->d.r));
    inst->d.phase = PHASE_INSTANTIATED;
}

/* A call on an instance this library did not create, or has freed, returns fmi2Error (its logger
 * went with it: nothing can be logged). */
#define CHECK_INSTANCE(c) TB_CHECK_INSTANCE(Instance, c)

/* ---- the hooks of the shared get/set skeleton (tb_fmi2_calls.h) ---------------------------- */

/* Parameters may be set until fmi2ExitInitializationMode (RealTable.set's allow_parameters). */
static int parameters_settable(const Instance *inst) {
    return inst->d.phase == PHASE_INSTANTIATED || inst->d.phase == PHASE_INIT;
}

/* The contact outputs depend on the contact positions (feedthrough): moved contacts are placed
   again, with the current state, before a read. */
static fmi2Status refresh_outputs(Instance *inst) {
    if (inst->d.dirty && inst->model_valid) place_contacts(inst);
    return fmi2OK;
}

static void values_set(Instance *inst, const fmi2ValueReference vr[], size_t nvr) {
    size_t i;
    for (i = 0; i < nvr; i++)
        if (TB_VAR_IS_X[vr[i]]) inst->d.dirty = 1;
}

#include "tb_fmi2_calls.h"

/* ---- life cycle --------------------------------------------------------------------------- */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *inst;
    (void)visible;
    inst = (Instance *)tb_instance_new(sizeof(Instance), instanceName, fmuType, fmuGUID,
                                       TB_MODEL_GUID, functions, loggingOn);
    if (!inst) return NULL;
    memcpy(inst->start, TB_VAR_START, sizeof(inst->start));
    if (tb_instance_start_values(&inst->host, fmuResourceLocation, &TABLE, inst->start) < 0) {
        tb_instance_free(inst);
        return NULL;
    }
    restart_data(inst);
    return tb_instance_open(inst, "native C bridge");
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!tb_live_find(TB_LIVE_FMI2, inst, 1)) return; /* NULL, never created here, or freed */
    if (inst->model_valid) bridge_free(&inst->model);
    tb_instance_free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    CHECK_INSTANCE(c);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (refused(inst, "fmi2SetupExperiment", IN(PHASE_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime))
        return tb_error(&inst->host, "startTime must be finite, got %g s", startTime);
    inst->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (refused(inst, "fmi2EnterInitializationMode", IN(PHASE_INSTANTIATED))) return fmi2Error;
    inst->d.phase = PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BridgeParams p;
    char text[512];
    CHECK_INSTANCE(c);
    if (refused(inst, "fmi2ExitInitializationMode", IN(PHASE_INIT))) return fmi2Error;
    read_params(inst, &p);
    if (bridge_init(&inst->model, &p, TB_N_CONTACTS, H_DEFAULT, text, sizeof(text))) {
        inst->d.phase = PHASE_ERROR;
        return tb_error(&inst->host, "%s", text);
    }
    inst->model_valid = 1;
    inst->d.phase = PHASE_STEP;
    if (inst->model.n_spans < TB_N_SPANS_MONITORED)
        tb_log(&inst->host, fmi2OK, "logAll", "n_spans=%d < %d monitored spans: span[%d..%d].mid.* "
                    "stay 0", inst->model.n_spans, TB_N_SPANS_MONITORED, inst->model.n_spans + 1,
                    TB_N_SPANS_MONITORED);
    tb_log(&inst->host, fmi2OK, "logAll", "bridge: %d spans, %d coordinates per span (%s), "
                "alpha=%.4g 1/s, beta=%.4g s", inst->model.n_spans, inst->model.n,
                inst->model.n_modes > 0 ? "modes" : "full FE", inst->model.alpha, inst->model.beta);
    place_contacts(inst);
    write_monitors(inst);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (refused(inst, "fmi2Terminate", IN(PHASE_STEP) | IN(PHASE_INIT))) return fmi2Error;
    inst->d.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_INSTANCE(c);
    restart_data(inst);
    return fmi2OK;
}

/* ---- state -------------------------------------------------------------------------------- */

static size_t saved_size(int n_state) { return sizeof(Saved) + sizeof(double) * (size_t)n_state; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Saved *copy;
    int n_state;
    CHECK_INSTANCE(c);
    if (!FMUstate) return tb_error(&inst->host, "fmi2GetFMUstate: FMUstate must not be NULL");
    n_state = inst->model_valid ? 3 * inst->model.n_dof : 0;
    if (*FMUstate && ((Saved *)*FMUstate)->n_state != n_state) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    copy = (Saved *)(*FMUstate ? *FMUstate : malloc(saved_size(n_state)));
    if (!copy) return tb_error(&inst->host, "fmi2GetFMUstate: out of memory");
    copy->d = inst->d;
    copy->model_valid = inst->model_valid;
    copy->n_state = n_state;
    if (n_state) memcpy(copy->state, inst->model.state, sizeof(double) * (size_t)n_state);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    const Saved *s = (const Saved *)FMUstate;
    CHECK_INSTANCE(c);
    if (!s) return tb_error(&inst->host, "fmi2SetFMUstate: FMUstate must not be NULL");
    if (s->model_valid && (!inst->model_valid || s->n_state != 3 * inst->model.n_dof))
        return tb_error(&inst->host,
                        "fmi2SetFMUstate: the state belongs to an initialized bridge of %d "
                     "coordinates, this instance has %d", s->n_state / 3,
                     inst->model_valid ? inst->model.n_dof : 0);
    inst->d = s->d;
    if (s->model_valid) {
        memcpy(inst->model.state, s->state, sizeof(double) * (size_t)s->n_state);
        {
            int dirty = inst->d.dirty;
            place_contacts(inst); /* the kernel places the saved positions, as the Python FMU */
            inst->d = s->d;        /* and the saved outputs stay what they were */
            inst->d.dirty = dirty;
        }
    } else if (inst->model_valid) {
        bridge_free(&inst->model);
        inst->model_valid = 0;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_INSTANCE(c);
    if (!FMUstate || !size)
        return tb_error(&inst->host, "fmi2SerializedFMUstateSize: NULL argument");
    *size = tb_state_serialized_size(saved_size(((Saved *)FMUstate)->n_state));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    const Saved *s = (const Saved *)FMUstate;
    CHECK_INSTANCE(c);
    if (!s || !serializedState)
        return tb_error(&inst->host, "fmi2SerializeFMUstate: NULL argument");
    return tb_state_serialize(&inst->host, STATE_MAGIC, s, saved_size(s->n_state),
                              serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Saved probe;
    Saved *copy;
    size_t payload;
    CHECK_INSTANCE(c);
    if (!serializedState || !FMUstate)
        return tb_error(&inst->host, "fmi2DeSerializeFMUstate: NULL argument");
    payload = tb_state_payload(&inst->host, STATE_MAGIC, serializedState, size, sizeof(Saved));
    if (!payload) return fmi2Error;
    memcpy(&probe, serializedState + TB_STATE_HEADER, sizeof(Saved));
    if (probe.n_state < 0 || probe.n_state > (1 << 26) || payload != saved_size(probe.n_state))
        return tb_error(&inst->host, "fmi2DeSerializeFMUstate: the bytes are not a state of this "
                        "FMU");
    if (*FMUstate) free(*FMUstate);
    copy = (Saved *)malloc(payload);
    if (!copy) return tb_error(&inst->host, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState + TB_STATE_HEADER, payload);
    *FMUstate = copy;
    return fmi2OK;
}

/* ---- co-simulation ------------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    const double h = communicationStepSize, t = currentCommunicationPoint;
    char text[512];
    int q, k;
    CHECK_INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (refused(inst, "fmi2DoStep", IN(PHASE_STEP))) return fmi2Error;
    if (tb_refused_step(&inst->host, t, h, inst->d.time)) return fmi2Error;
    if (h != inst->model.h) {
        if (bridge_set_step_size(&inst->model, h, text, sizeof(text))) {
            inst->d.phase = PHASE_ERROR;
            return tb_error(&inst->host, "%s", text);
        }
        tb_log(&inst->host, fmi2OK, "logAll", "Newmark constants rebuilt for h = %g s", h);
    }
    if (inst->d.dirty) {
        int c2;
        for (c2 = 0; c2 < TB_N_CONTACTS; c2++) inst->x[c2] = inst->d.r[TB_CONTACT_IN_VR[0][c2]];
        bridge_set_contacts(&inst->model, inst->x);
    }
    for (q = 0; q < 5; q++)
        for (k = 0; k < TB_N_CONTACTS; k++) inst->load[q][k] = inst->d.r[TB_CONTACT_IN_VR[q + 1][k]];
    if (bridge_step(&inst->model, inst->load[0], inst->load[1], inst->load[2], inst->load[3],
                    inst->load[4], text, sizeof(text))) {
        inst->d.phase = PHASE_ERROR;
        return tb_error(&inst->host, "%s", text);
    }
    bridge_contact_motion(&inst->model, inst->motion);
    for (q = 0; q < 9; q++)
        for (k = 0; k < TB_N_CONTACTS; k++)
            inst->d.r[TB_CONTACT_OUT_VR[q][k]] = inst->motion[q * TB_N_CONTACTS + k];
    inst->d.dirty = 0;
    write_monitors(inst);
    inst->d.time = t + h;
    return fmi2OK;
}

