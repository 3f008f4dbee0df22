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
 *   carries one (start_values.c); fmi2Reset returns to them.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bridge_vars.h"
#include "fmi2Functions.h"
#include "model.h"
#include "start_values.h"

#define H_DEFAULT 1e-3
#define TIME_REL_TOL 1e-9
#define STATE_MAGIC 0x54424252494e3031ULL /* "TBBRIN01" */
#define PATH_BYTES 4096

enum { KIND_PARAMETER = 0, KIND_INPUT = 1, KIND_OUTPUT = 2 };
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
    Head d;
    BridgeModel model;
    int model_valid;
    double start[TB_N_VARS]; /* the model description's start values, then start_values.json */
    unsigned char is_parameter[TB_N_VARS];
    double motion[9 * TB_N_CONTACTS];
    double x[TB_N_CONTACTS], load[5][TB_N_CONTACTS];
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    char message[1024];
} Instance;

/* A saved state: the head and n_state doubles of the bridge's state. */
typedef struct {
    Head d;
    int model_valid;
    int n_state;
    double state[1];
} Saved;

/* ---- logging and status ------------------------------------------------------------------- */

static void log_message(Instance *inst, fmi2Status status, const char *category, const char *fmt,
                        ...) {
    va_list ap;
    if (!inst || !inst->cb.logger) return;
    if (status == fmi2OK && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(inst->message, sizeof(inst->message), fmt, ap);
    va_end(ap);
    inst->cb.logger(inst->cb.componentEnvironment, inst->name ? inst->name : "", status, category,
                    inst->message);
}

static fmi2Status error(Instance *inst, const char *fmt, ...) {
    char text[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof(text), fmt, ap);
    va_end(ap);
    log_message(inst, fmi2Error, "logStatusError", "%s", text);
    return fmi2Error;
}

/* fmi2Error unless the instance is in one of the phases of the mask (Lifecycle.require). */
static int refused(Instance *inst, const char *call, unsigned mask) {
    if (mask & (1u << inst->d.phase)) return 0;
    error(inst, "%s is not allowed in the %s state%s", call, PHASE_NAME[inst->d.phase],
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

#define CHECK_INSTANCE(c)                         \
    Instance *inst = (Instance *)(c);             \
    if (!inst) return fmi2Error

/* ---- common functions --------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CHECK_INSTANCE(c);
    (void)nCategories;
    (void)categories;
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *inst;
    char path[PATH_BYTES], text[PATH_BYTES + 256];
    int i, found;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                          fmi2Error, "logStatusError",
                          "this FMU supports co-simulation only (fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, TB_MODEL_GUID) != 0) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                          fmi2Error, "logStatusError",
                          "fmuGUID does not match the GUID of this binary (" TB_MODEL_GUID ")");
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->cb = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    if (instanceName) {
        inst->name = (char *)malloc(strlen(instanceName) + 1);
        if (!inst->name) {
            free(inst);
            return NULL;
        }
        strcpy(inst->name, instanceName);
    }
    memcpy(inst->start, TB_VAR_START, sizeof(inst->start));
    for (i = 0; i < TB_N_VARS; i++) inst->is_parameter[i] = TB_VAR_KIND[i] == KIND_PARAMETER;
    found = tb_read_start_values(fmuResourceLocation, TB_N_VARS, TB_VAR_NAMES, inst->is_parameter,
                                 inst->start, path, sizeof(path), text, sizeof(text));
    if (found == TB_START_VALUES_ERROR) {
        error(inst, "%s", text);
        free(inst->name);
        free(inst);
        return NULL;
    }
    if (found == TB_START_VALUES_NOT_LOCAL)
        log_message(inst, fmi2Warning, "logStatusWarning", "%s", text);
    if (found == TB_START_VALUES_APPLIED)
        log_message(inst, fmi2OK, "logAll", "parameter start values read from %s", path);
    restart_data(inst);
    log_message(inst, fmi2OK, "logAll", "instantiated (native C bridge)");
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    if (inst->model_valid) bridge_free(&inst->model);
    free(inst->name);
    free(inst);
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
    if (!isfinite(startTime)) return error(inst, "startTime must be finite, got %g s", startTime);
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
        return error(inst, "%s", text);
    }
    inst->model_valid = 1;
    inst->d.phase = PHASE_STEP;
    if (inst->model.n_spans < TB_N_SPANS_MONITORED)
        log_message(inst, fmi2OK, "logAll", "n_spans=%d < %d monitored spans: span[%d..%d].mid.* "
                    "stay 0", inst->model.n_spans, TB_N_SPANS_MONITORED, inst->model.n_spans + 1,
                    TB_N_SPANS_MONITORED);
    log_message(inst, fmi2OK, "logAll", "bridge: %d spans, %d coordinates per span (%s), "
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

/* ---- values ------------------------------------------------------------------------------- */

/* 0 if every reference exists and is of the type (integer or not); else fmi2Error logged. */
static int bad_references(Instance *inst, const fmi2ValueReference vr[], size_t nvr, int integer) {
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= TB_N_VARS) {
            error(inst, "value reference %u does not exist (0..%d)", (unsigned)vr[i], TB_N_VARS - 1);
            return 1;
        }
        if (TB_VAR_INTEGER[vr[i]] != integer) {
            const char *other = integer ? "Real" : "Integer";
            error(inst, "%s is %s %s variable, not %s (value reference %u)", TB_VAR_NAMES[vr[i]],
                  integer ? "a" : "an", other, integer ? "Integer" : "Real", (unsigned)vr[i]);
            return 1;
        }
    }
    return 0;
}

/* 0 if every reference may be set now; else fmi2Error logged (RealTable._settable_indices). */
static int not_settable(Instance *inst, const fmi2ValueReference vr[], size_t nvr) {
    const int parameters = inst->d.phase == PHASE_INSTANTIATED || inst->d.phase == PHASE_INIT;
    size_t i;
    for (i = 0; i < nvr; i++)
        if (TB_VAR_KIND[vr[i]] == KIND_OUTPUT) {
            error(inst, "%s is an output and cannot be set", TB_VAR_NAMES[vr[i]]);
            return 1;
        }
    if (!parameters)
        for (i = 0; i < nvr; i++)
            if (TB_VAR_KIND[vr[i]] == KIND_PARAMETER) {
                error(inst, "%s is a fixed parameter and cannot be set after initialization",
                      TB_VAR_NAMES[vr[i]]);
                return 1;
            }
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return error(inst, "fmi2GetReal: vr and value must not be NULL");
    if (bad_references(inst, vr, nvr, 0)) return fmi2Error;
    if (inst->d.dirty && inst->model_valid) place_contacts(inst);
    for (i = 0; i < nvr; i++) value[i] = inst->d.r[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return error(inst, "fmi2SetReal: vr and value must not be NULL");
    if (bad_references(inst, vr, nvr, 0) || not_settable(inst, vr, nvr)) return fmi2Error;
    for (i = 0; i < nvr; i++) /* a refused call changes nothing */
        if (!isfinite(value[i]))
            return error(inst, "%s must be finite, got %g", TB_VAR_NAMES[vr[i]], value[i]);
    for (i = 0; i < nvr; i++) {
        inst->d.r[vr[i]] = value[i];
        if (TB_VAR_IS_X[vr[i]]) inst->d.dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return error(inst, "fmi2GetInteger: vr and value must not be NULL");
    if (bad_references(inst, vr, nvr, 1)) return fmi2Error;
    for (i = 0; i < nvr; i++) value[i] = (fmi2Integer)inst->d.r[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return error(inst, "fmi2SetInteger: vr and value must not be NULL");
    if (bad_references(inst, vr, nvr, 1) || not_settable(inst, vr, nvr)) return fmi2Error;
    for (i = 0; i < nvr; i++) inst->d.r[vr[i]] = (double)value[i];
    return fmi2OK;
}

static fmi2Status no_such_type(Instance *inst, const char *kind, size_t nvr,
                               const fmi2ValueReference vr[]) {
    if (nvr == 0) return fmi2OK;
    return error(inst, "this FMU has no %s variables (value reference %u)", kind,
                 vr ? (unsigned)vr[0] : 0u);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "Boolean", nvr, vr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "String", nvr, vr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "Boolean", nvr, vr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "String", nvr, vr);
}

/* ---- state -------------------------------------------------------------------------------- */

static size_t saved_size(int n_state) { return sizeof(Saved) + sizeof(double) * (size_t)n_state; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Saved *copy;
    int n_state;
    CHECK_INSTANCE(c);
    if (!FMUstate) return error(inst, "fmi2GetFMUstate: FMUstate must not be NULL");
    n_state = inst->model_valid ? 3 * inst->model.n_dof : 0;
    if (*FMUstate && ((Saved *)*FMUstate)->n_state != n_state) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    copy = (Saved *)(*FMUstate ? *FMUstate : malloc(saved_size(n_state)));
    if (!copy) return error(inst, "fmi2GetFMUstate: out of memory");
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
    if (!s) return error(inst, "fmi2SetFMUstate: FMUstate must not be NULL");
    if (s->model_valid && (!inst->model_valid || s->n_state != 3 * inst->model.n_dof))
        return error(inst, "fmi2SetFMUstate: the state belongs to an initialized bridge of %d "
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

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c);
    if (!FMUstate) return fmi2OK;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_INSTANCE(c);
    if (!FMUstate || !size) return error(inst, "fmi2SerializedFMUstateSize: NULL argument");
    *size = 2 * sizeof(unsigned long long) + saved_size(((Saved *)FMUstate)->n_state);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    const Saved *s = (const Saved *)FMUstate;
    unsigned long long header[2];
    CHECK_INSTANCE(c);
    if (!s || !serializedState) return error(inst, "fmi2SerializeFMUstate: NULL argument");
    header[0] = STATE_MAGIC;
    header[1] = saved_size(s->n_state);
    if (size < sizeof(header) + header[1])
        return error(inst, "fmi2SerializeFMUstate: size %lu is too small (need %lu)",
                     (unsigned long)size, (unsigned long)(sizeof(header) + header[1]));
    memcpy(serializedState, header, sizeof(header));
    memcpy(serializedState + sizeof(header), s, (size_t)header[1]);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    unsigned long long header[2];
    Saved probe;
    Saved *copy;
    CHECK_INSTANCE(c);
    if (!serializedState || !FMUstate)
        return error(inst, "fmi2DeSerializeFMUstate: NULL argument");
    if (size < sizeof(header) + sizeof(Saved))
        return error(inst, "fmi2DeSerializeFMUstate: size %lu is not a state of this FMU",
                     (unsigned long)size);
    memcpy(header, serializedState, sizeof(header));
    memcpy(&probe, serializedState + sizeof(header), sizeof(Saved));
    if (header[0] != STATE_MAGIC || probe.n_state < 0 || probe.n_state > (1 << 26) ||
        header[1] != saved_size(probe.n_state) || size != sizeof(header) + header[1])
        return error(inst, "fmi2DeSerializeFMUstate: the bytes are not a state of this FMU");
    if (*FMUstate) free(*FMUstate);
    copy = (Saved *)malloc((size_t)header[1]);
    if (!copy) return error(inst, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState + sizeof(header), (size_t)header[1]);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    CHECK_INSTANCE(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return error(inst, "fmi2GetDirectionalDerivative is not provided "
                 "(providesDirectionalDerivative is false)");
}

/* ---- co-simulation ------------------------------------------------------------------------ */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return error(inst, "fmi2SetRealInputDerivatives: the FMU does not interpolate inputs "
                 "(canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return error(inst, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    const double h = communicationStepSize, t = currentCommunicationPoint;
    char text[512];
    int q, k;
    CHECK_INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (refused(inst, "fmi2DoStep", IN(PHASE_STEP))) return fmi2Error;
    if (!(isfinite(h) && h > 0.0))
        return error(inst, "communicationStepSize must be positive and finite, got %g s", h);
    if (!(fabs(t - inst->d.time) <= TIME_REL_TOL * fmax(1.0, fabs(inst->d.time))))
        return error(inst, "currentCommunicationPoint %.17g s is not the FMU's time %.17g s "
                     "(FMI 2.0 4.2.2: it must equal the end of the previous step)", t, inst->d.time);
    if (h != inst->model.h) {
        if (bridge_set_step_size(&inst->model, h, text, sizeof(text))) {
            inst->d.phase = PHASE_ERROR;
            return error(inst, "%s", text);
        }
        log_message(inst, fmi2OK, "logAll", "Newmark constants rebuilt for h = %g s", h);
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
        return error(inst, "%s", text);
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

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_INSTANCE(c);
    return error(inst, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending here");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CHECK_INSTANCE(c);
    (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE(c);
    (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK_INSTANCE(c);
    (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE(c);
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    CHECK_INSTANCE(c);
    (void)s; (void)value;
    return fmi2Discard;
}
