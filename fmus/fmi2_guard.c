/*
 * FMI 2.0 co-simulation guard in front of pythonfmu's binary (built into every FMI 2.0 FMU by
 * fmus/build.py; its FMI 3.0 twin is fmi3_guard.c, the shared part fmi_guard.h).
 *
 * pythonfmu 0.7's binary (renamed <model>_pythonfmu.so in the FMU) turns every Python exception
 * into fmi2Fatal, crashes on resource URIs other than file:///, on a missing resources folder and
 * on calls after a free, and a host without libpython in its process crashes at the first call.
 * This library is the FMU's binary <model>.so; it forwards every FMI function to pythonfmu's and
 * adds what fmi_guard.h lists; FMI 2.0 specifics:
 *
 *   - fmi2Error, not fmi2Fatal, when the Python slave raised FmiInputError (a value, argument or
 *     call the FMU refuses: recoverable), logged with fmi2Error and the slave's message;
 *   - error, fatal and warning messages always go to the host's logger (pythonfmu drops them
 *     unless debug logging is on), the others when the host turned logging on;
 *   - a NULL value-reference or value array with n > 0 is an fmi2Error;
 *   - the functions pythonfmu lacks (asynchronous steps, derivatives) return fmi2Error with a
 *     message saying so.
 *
 * The FMI 2.0 types and signatures come from the standard's headers (fmi_headers/).
 * Compile: cc -shared -fPIC -O2 -fvisibility=hidden -I fmi_headers -DTB_GUID='"{...}"'
 *          -DTB_LIBPYTHON_SONAME='"libpython3.11.so.1.0"' -DTB_PYTHON_VERSION='"3.11"' fmi2_guard.c -ldl -lpthread
 */
#include "fmi_guard.h"

#include <stdarg.h>

#include "fmi2Functions.h"

/* One instance: pythonfmu's component, the host's callbacks, and what the logger saw. */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    int logging_on;
    int recoverable; /* set by the logger when the current call raised FmiInputError */
    char name[256];
} Guard;

#define BACKEND_FUNCTIONS(X) \
    X(fmi2SetDebugLogging) X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) \
    X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate) \
    X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) \
    X(fmi2DeSerializeFMUstate) X(fmi2DoStep) X(fmi2GetRealStatus) X(fmi2GetBooleanStatus)

#define DECLARE_POINTER(f) static f##TYPE *p_##f;
BACKEND_FUNCTIONS(DECLARE_POINTER)
#define NAME(f) #f,
static const char *const backend_names[] = {BACKEND_FUNCTIONS(NAME)};
#define SLOT(f) (void **)&p_##f,
static void **backend_slots[] = {BACKEND_FUNCTIONS(SLOT)};

static void log_text(const fmi2CallbackFunctions *f, fmi2String name, fmi2Status status,
                     const char *category, const char *text)
{
    char escaped[8192];
    escape_percent(text, escaped, sizeof escaped);
    f->logger(f->componentEnvironment, name, status, category, escaped);
}

static void host_log(const Guard *g, fmi2Status status, const char *category, const char *text)
{
    if (g->host.logger != NULL && (status >= fmi2Warning || g->logging_on))
        log_text(&g->host, g->name, status, category, text);
}

static const char *status_category(fmi2Status status)
{
    static const char *names[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                  "logStatusFatal", "logAll"};
    return status >= fmi2OK && status <= fmi2Pending ? names[status] : "logAll";
}

/* pythonfmu's messages come here first (it passes its message as the format, without arguments). */
static void guard_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    Guard *g = (Guard *)env;
    char text[4096], own[4096];
    va_list args;
    (void)instance;
    va_start(args, message);
    vsnprintf(text, sizeof text, message != NULL ? message : "", args);
    va_end(args);
    if (status == fmi2Fatal && recoverable_text(text, own, sizeof own)) {
        g->recoverable = 1;
        host_log(g, fmi2Error, "logStatusError", own);
        return;
    }
    host_log(g, status, category != NULL && category[0] != '\0' ? category : status_category(status), text);
}

static fmi2Status judged(Guard *g, fmi2Status status)
{
    if (status == fmi2Fatal && g->recoverable)
        status = fmi2Error;
    g->recoverable = 0;
    return status;
}

static void early_log(const fmi2CallbackFunctions *functions, fmi2String name, const char *text)
{
    if (functions != NULL && functions->logger != NULL)
        log_text(functions, name, fmi2Error, "logStatusError", text);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char tried[2048], err[4096], text[8192], uri[PATH_MAX + 16];
    Guard *g;
    if (fmuType != fmi2CoSimulation) {
        early_log(functions, instanceName, "fmi2Instantiate: this FMU supports Co-Simulation only "
                  "(fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    if (!guid_matches(guid, err, sizeof err, "GUID")
        || resources_uri(resources, uri, sizeof uri, err, sizeof err) != 0) {
        snprintf(text, sizeof text, "fmi2Instantiate: %s", err);
        early_log(functions, instanceName, text);
        return NULL;
    }
    if (ensure_libpython(tried, sizeof tried) != 0) {
        snprintf(text, sizeof text, LIBPYTHON_HELP, tried);
        early_log(functions, instanceName, text);
        return NULL;
    }
    if (ensure_backend(backend_names, backend_slots, sizeof backend_names / sizeof *backend_names,
                       err, sizeof err) != 0) {
        early_log(functions, instanceName, err);
        return NULL;
    }
    g = (Guard *)calloc(1, sizeof *g);
    if (g == NULL)
        return NULL;
    if (functions != NULL)
        g->host = *functions;
    g->mine = g->host;
    g->mine.logger = guard_logger;
    g->mine.componentEnvironment = g;
    g->logging_on = loggingOn;
    snprintf(g->name, sizeof g->name, "%s", instanceName != NULL ? instanceName : "");
    /* pythonfmu logs only with debug logging on: keep it on and filter in host_log. */
    g->inner = p_fmi2Instantiate(instanceName, fmuType, guid, uri, &g->mine, visible, 1);
    if (g->inner == NULL || !registry_add(g)) {
        if (g->inner != NULL)
            p_fmi2FreeInstance(g->inner);
        free(g);
        return NULL;
    }
    return g;
}

/* A call on an instance this library did not create, or has freed, returns fmi2Error (the
 * instance's logger is gone with it, so nothing can be logged). */
#define GUARD(c) Guard *g = (Guard *)(c); if (!registry_has(g)) return fmi2Error; g->recoverable = 0;

static fmi2Status refuse(Guard *g, const char *text)
{
    host_log(g, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

/* n > 0 values through a NULL array: refused before pythonfmu dereferences it. */
#define ARRAYS(call, vr, n, value) \
    if ((n) > 0 && ((vr) == NULL || (value) == NULL)) \
        return refuse(g, call ": the value-reference or value array is NULL with n > 0");

void fmi2FreeInstance(fmi2Component c)
{
    Guard *g = (Guard *)c;
    if (!registry_remove(g))
        return; /* NULL, never created here, or freed already */
    p_fmi2FreeInstance(g->inner);
    free(g);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    GUARD(c)
    ARRAYS("fmi2SetDebugLogging", cats, n, cats)
    g->logging_on = on;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    GUARD(c)
    return judged(g, p_fmi2SetupExperiment(g->inner, tolDefined, tol, start, stopDefined, stop));
}

#define NO_ARGUMENT(name) \
    fmi2Status name(fmi2Component c) { GUARD(c) return judged(g, p_##name(g->inner)); }
NO_ARGUMENT(fmi2EnterInitializationMode)
NO_ARGUMENT(fmi2ExitInitializationMode)
NO_ARGUMENT(fmi2Terminate)
NO_ARGUMENT(fmi2Reset)

#define VALUES(name, type) \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type value[]) \
    { GUARD(c) ARRAYS(#name, vr, n, value) return judged(g, p_##name(g->inner, vr, n, value)); }
VALUES(fmi2GetReal, fmi2Real)
VALUES(fmi2GetInteger, fmi2Integer)
VALUES(fmi2GetBoolean, fmi2Boolean)
VALUES(fmi2GetString, fmi2String)
VALUES(fmi2SetReal, const fmi2Real)
VALUES(fmi2SetInteger, const fmi2Integer)
VALUES(fmi2SetBoolean, const fmi2Boolean)
VALUES(fmi2SetString, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    GUARD(c)
    if (state == NULL)
        return refuse(g, "fmi2GetFMUstate: FMUstate is NULL");
    return judged(g, p_fmi2GetFMUstate(g->inner, state));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    GUARD(c)
    if (state == NULL)
        return refuse(g, "fmi2SetFMUstate: FMUstate is NULL");
    return judged(g, p_fmi2SetFMUstate(g->inner, state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    GUARD(c)
    if (state == NULL || *state == NULL)
        return fmi2OK; /* nothing to free (FMI 2.0 2.1.8: a NULL state is ignored) */
    return judged(g, p_fmi2FreeFMUstate(g->inner, state));
}

/* Serialized states carry the envelope of fmi_guard.h in front of pythonfmu's bytes. */
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    fmi2Status status;
    GUARD(c)
    if (state == NULL || size == NULL)
        return refuse(g, "fmi2SerializedFMUstateSize: FMUstate or size is NULL");
    status = judged(g, p_fmi2SerializedFMUstateSize(g->inner, state, size));
    if (status <= fmi2Warning)
        *size += ENVELOPE_SIZE;
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    fmi2Status status;
    GUARD(c)
    if (state == NULL || bytes == NULL)
        return refuse(g, "fmi2SerializeFMUstate: FMUstate or serializedState is NULL");
    if (size < ENVELOPE_SIZE)
        return refuse(g, "fmi2SerializeFMUstate: size is smaller than fmi2SerializedFMUstateSize");
    status = judged(g, p_fmi2SerializeFMUstate(g->inner, state, bytes + ENVELOPE_SIZE,
                                               size - ENVELOPE_SIZE));
    if (status <= fmi2Warning)
        envelope_write(bytes, bytes + ENVELOPE_SIZE, size - ENVELOPE_SIZE);
    return status;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    char err[512], text[600];
    GUARD(c)
    if (state == NULL)
        return refuse(g, "fmi2DeSerializeFMUstate: FMUstate is NULL");
    if (envelope_check(bytes, size, err, sizeof err) != 0) {
        snprintf(text, sizeof text, "fmi2DeSerializeFMUstate: %s", err);
        return refuse(g, text);
    }
    return judged(g, p_fmi2DeSerializeFMUstate(g->inner, bytes + ENVELOPE_SIZE,
                                               size - ENVELOPE_SIZE, state));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    GUARD(c)
    return judged(g, p_fmi2DoStep(g->inner, t, h, noSetPrior));
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    GUARD(c)
    if (value == NULL)
        return refuse(g, "fmi2GetRealStatus: value is NULL");
    return judged(g, p_fmi2GetRealStatus(g->inner, s, value));
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    GUARD(c)
    if (value == NULL)
        return refuse(g, "fmi2GetBooleanStatus: value is NULL");
    return judged(g, p_fmi2GetBooleanStatus(g->inner, s, value));
}

static fmi2Status unsupported(fmi2Component c, const char *what)
{
    GUARD(c)
    return refuse(g, what);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus is not supported (steps are synchronous)");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus is not supported");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus is not supported");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep is not supported (steps are synchronous)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative is false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder is 0)");
}
