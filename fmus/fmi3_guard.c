/*
 * FMI 3.0 co-simulation guard in front of pythonfmu3's binary (built into every FMI 3.0 FMU by
 * fmus/build.py; its FMI 2.0 twin is fmi2_guard.c, the shared part fmi_guard.h).
 *
 * pythonfmu3 0.3's binary (renamed <model>_pythonfmu.so in the FMU) has the exit-time
 * use-after-free of pythonfmu 0.7 (see fmi_guard.h), turns every Python exception into fmi3Fatal,
 * accepts any instantiation token, and crashes on a missing resources folder and on calls after a
 * free. This library is the FMU's binary <model>.so; it forwards every FMI 3.0 function to
 * pythonfmu3's and adds what fmi_guard.h lists; FMI 3.0 specifics:
 *
 *   - fmi3Error, not fmi3Fatal, when the Python slave raised FmiInputError (recoverable), logged
 *     with fmi3Error and the slave's message;
 *   - error, fatal and warning messages always go to the host's logger, the others when the host
 *     turned logging on;
 *   - a NULL value-reference or value array with a count > 0 is an fmi3Error;
 *   - Model Exchange and Scheduled Execution instances are refused (the FMU is Co-Simulation only);
 *   - the first fmi3DoStep must start at the startTime of fmi3EnterInitializationMode, which
 *     pythonfmu3 0.3 does not pass to the slave (the slave checks every later step itself).
 *
 * The FMI 3.0 types and signatures come from the standard's headers (fmi_headers/).
 * Compile: cc -shared -fPIC -O2 -fvisibility=hidden -I fmi_headers -DTB_GUID='"{...}"'
 *          -DTB_LIBPYTHON_SONAME='"libpython3.11.so.1.0"' -DTB_PYTHON_VERSION='"3.11"' fmi3_guard.c -ldl -lpthread
 */
#include "fmi_guard.h"

#include <math.h>

#include "fmi3Functions.h"

typedef struct {
    fmi3Instance inner;
    fmi3InstanceEnvironment host_env;
    fmi3LogMessageCallback host_log;
    int logging_on;
    int recoverable; /* set by the logger when the current call raised FmiInputError */
    double start;    /* startTime of fmi3EnterInitializationMode, checked at the first step */
    int stepped;     /* a step succeeded (or a state was restored) since instantiation or reset */
} Guard;

#define VALUE_TYPES(X) \
    X(Float32) X(Float64) X(Int8) X(UInt8) X(Int16) X(UInt16) X(Int32) X(UInt32) X(Int64) \
    X(UInt64) X(Boolean) X(String)

#define GET_SET(T) X(fmi3Get##T) X(fmi3Set##T)
#define BACKEND_FUNCTIONS(X) \
    X(fmi3SetDebugLogging) X(fmi3InstantiateCoSimulation) X(fmi3FreeInstance) \
    X(fmi3EnterInitializationMode) X(fmi3ExitInitializationMode) X(fmi3EnterEventMode) \
    X(fmi3Terminate) X(fmi3Reset) \
    X(fmi3GetFloat32) X(fmi3SetFloat32) X(fmi3GetFloat64) X(fmi3SetFloat64) \
    X(fmi3GetInt8) X(fmi3SetInt8) X(fmi3GetUInt8) X(fmi3SetUInt8) X(fmi3GetInt16) X(fmi3SetInt16) \
    X(fmi3GetUInt16) X(fmi3SetUInt16) X(fmi3GetInt32) X(fmi3SetInt32) X(fmi3GetUInt32) \
    X(fmi3SetUInt32) X(fmi3GetInt64) X(fmi3SetInt64) X(fmi3GetUInt64) X(fmi3SetUInt64) \
    X(fmi3GetBoolean) X(fmi3SetBoolean) X(fmi3GetString) X(fmi3SetString) \
    X(fmi3GetBinary) X(fmi3SetBinary) X(fmi3GetClock) X(fmi3SetClock) \
    X(fmi3GetNumberOfVariableDependencies) X(fmi3GetVariableDependencies) \
    X(fmi3GetFMUState) X(fmi3SetFMUState) X(fmi3FreeFMUState) X(fmi3SerializedFMUStateSize) \
    X(fmi3SerializeFMUState) X(fmi3DeserializeFMUState) \
    X(fmi3GetDirectionalDerivative) X(fmi3GetAdjointDerivative) \
    X(fmi3EnterConfigurationMode) X(fmi3ExitConfigurationMode) \
    X(fmi3GetIntervalDecimal) X(fmi3GetIntervalFraction) X(fmi3GetShiftDecimal) \
    X(fmi3GetShiftFraction) X(fmi3SetIntervalDecimal) X(fmi3SetIntervalFraction) \
    X(fmi3SetShiftDecimal) X(fmi3SetShiftFraction) X(fmi3EvaluateDiscreteStates) \
    X(fmi3UpdateDiscreteStates) X(fmi3EnterContinuousTimeMode) X(fmi3CompletedIntegratorStep) \
    X(fmi3SetTime) X(fmi3SetContinuousStates) X(fmi3GetContinuousStateDerivatives) \
    X(fmi3GetEventIndicators) X(fmi3GetContinuousStates) X(fmi3GetNominalsOfContinuousStates) \
    X(fmi3GetNumberOfEventIndicators) X(fmi3GetNumberOfContinuousStates) X(fmi3EnterStepMode) \
    X(fmi3GetOutputDerivatives) X(fmi3DoStep) X(fmi3ActivateModelPartition)

#define DECLARE_POINTER(f) static f##TYPE *p_##f;
BACKEND_FUNCTIONS(DECLARE_POINTER)
#define NAME(f) #f,
static const char *const backend_names[] = {BACKEND_FUNCTIONS(NAME)};
#define SLOT(f) (void **)&p_##f,
static void **backend_slots[] = {BACKEND_FUNCTIONS(SLOT)};

static void host_log(const Guard *g, fmi3Status status, const char *category, const char *text)
{
    if (g->host_log != NULL && (status >= fmi3Warning || g->logging_on))
        g->host_log(g->host_env, status, category, text);
}

static const char *status_category(fmi3Status status)
{
    static const char *names[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                  "logStatusFatal"};
    return status >= fmi3OK && status <= fmi3Fatal ? names[status] : "logAll";
}

/* pythonfmu3's messages come here first. */
static void guard_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                         fmi3String message)
{
    Guard *g = (Guard *)env;
    char own[4096];
    if (message == NULL)
        message = "";
    if (status == fmi3Fatal && recoverable_text(message, own, sizeof own)) {
        g->recoverable = 1;
        host_log(g, fmi3Error, "logStatusError", own);
        return;
    }
    host_log(g, status, category != NULL && category[0] != '\0' ? category : status_category(status),
             message);
}

static fmi3Status judged(Guard *g, fmi3Status status)
{
    if (status == fmi3Fatal && g->recoverable)
        status = fmi3Error;
    g->recoverable = 0;
    return status;
}

static void early_log(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const char *text)
{
    if (log != NULL)
        log(env, fmi3Error, "logStatusError", text);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    char tried[2048], err[4096], text[8192], uri[PATH_MAX + 16];
    Guard *g;
    if (!guid_matches(instantiationToken, err, sizeof err, "instantiationToken")
        || resources_uri(resourcePath, uri, sizeof uri, err, sizeof err) != 0) {
        snprintf(text, sizeof text, "fmi3InstantiateCoSimulation: %s", err);
        early_log(logMessage, instanceEnvironment, text);
        return NULL;
    }
    if (eventModeUsed) {
        early_log(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: eventModeUsed is "
                  "not supported (the FMU has no event mode: hasEventMode is false)");
        return NULL;
    }
    if (ensure_libpython(tried, sizeof tried) != 0) {
        snprintf(text, sizeof text, LIBPYTHON_HELP, tried);
        early_log(logMessage, instanceEnvironment, text);
        return NULL;
    }
    if (ensure_backend(backend_names, backend_slots, sizeof backend_names / sizeof *backend_names,
                       err, sizeof err) != 0) {
        early_log(logMessage, instanceEnvironment, err);
        return NULL;
    }
    g = (Guard *)calloc(1, sizeof *g);
    if (g == NULL)
        return NULL;
    g->host_env = instanceEnvironment;
    g->host_log = logMessage;
    g->logging_on = loggingOn;
    /* pythonfmu3 logs debug messages only with logging on: keep it on and filter in host_log. */
    g->inner = p_fmi3InstantiateCoSimulation(
        instanceName, instantiationToken, uri, visible, fmi3True, eventModeUsed, earlyReturnAllowed,
        requiredIntermediateVariables, nRequiredIntermediateVariables, g, guard_logger,
        intermediateUpdate);
    if (g->inner == NULL || !registry_add(g)) {
        if (g->inner != NULL)
            p_fmi3FreeInstance(g->inner);
        free(g);
        return NULL;
    }
    return g;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    early_log(logMessage, env, "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    early_log(logMessage, env, "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

/* A call on an instance this library did not create, or has freed, returns fmi3Error (the
 * instance's logger is gone with it, so nothing can be logged). */
#define GUARD(c) Guard *g = (Guard *)(c); if (!registry_has(g)) return fmi3Error; g->recoverable = 0;

static fmi3Status refuse(Guard *g, const char *text)
{
    host_log(g, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

#define ARRAYS(call, vr, nvr, value, nvalue) \
    if (((nvr) > 0 && (vr) == NULL) || ((nvalue) > 0 && (value) == NULL)) \
        return refuse(g, call ": the value-reference or value array is NULL with a count > 0");

void fmi3FreeInstance(fmi3Instance c)
{
    Guard *g = (Guard *)c;
    if (!registry_remove(g))
        return; /* NULL, never created here, or freed already */
    p_fmi3FreeInstance(g->inner);
    free(g);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[])
{
    GUARD(c)
    ARRAYS("fmi3SetDebugLogging", cats, n, cats, n)
    g->logging_on = on;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDefined, fmi3Float64 stop)
{
    fmi3Status status;
    char text[200];
    GUARD(c)
    if (!isfinite(start)) {
        snprintf(text, sizeof text, "fmi3EnterInitializationMode: startTime must be finite, got %g s",
                 start);
        return refuse(g, text);
    }
    status = judged(g, p_fmi3EnterInitializationMode(g->inner, tolDefined, tol, start, stopDefined, stop));
    if (status <= fmi3Warning)
        g->start = start;
    return status;
}

#define NO_ARGUMENT(name) \
    fmi3Status name(fmi3Instance c) { GUARD(c) return judged(g, p_##name(g->inner)); }
NO_ARGUMENT(fmi3ExitInitializationMode)
NO_ARGUMENT(fmi3EnterEventMode)
NO_ARGUMENT(fmi3Terminate)

fmi3Status fmi3Reset(fmi3Instance c)
{
    fmi3Status status;
    GUARD(c)
    status = judged(g, p_fmi3Reset(g->inner));
    g->start = 0.0;
    g->stepped = 0;
    return status;
}
NO_ARGUMENT(fmi3EnterConfigurationMode)
NO_ARGUMENT(fmi3ExitConfigurationMode)
NO_ARGUMENT(fmi3EvaluateDiscreteStates)
NO_ARGUMENT(fmi3EnterContinuousTimeMode)
NO_ARGUMENT(fmi3EnterStepMode)

#define VALUES(T) \
    fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, \
                          fmi3##T values[], size_t nValues) \
    { GUARD(c) ARRAYS("fmi3Get" #T, vr, nvr, values, nValues) \
      return judged(g, p_fmi3Get##T(g->inner, vr, nvr, values, nValues)); } \
    fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, \
                          const fmi3##T values[], size_t nValues) \
    { GUARD(c) ARRAYS("fmi3Set" #T, vr, nvr, values, nValues) \
      return judged(g, p_fmi3Set##T(g->inner, vr, nvr, values, nValues)); }
VALUE_TYPES(VALUES)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t sizes[], fmi3Binary values[], size_t nValues)
{
    GUARD(c)
    ARRAYS("fmi3GetBinary", vr, nvr, values, nValues)
    ARRAYS("fmi3GetBinary", sizes, nValues, sizes, nValues)
    return judged(g, p_fmi3GetBinary(g->inner, vr, nvr, sizes, values, nValues));
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t sizes[], const fmi3Binary values[], size_t nValues)
{
    GUARD(c)
    ARRAYS("fmi3SetBinary", vr, nvr, values, nValues)
    ARRAYS("fmi3SetBinary", sizes, nValues, sizes, nValues)
    return judged(g, p_fmi3SetBinary(g->inner, vr, nvr, sizes, values, nValues));
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    GUARD(c)
    ARRAYS("fmi3GetClock", vr, nvr, values, nvr)
    return judged(g, p_fmi3GetClock(g->inner, vr, nvr, values));
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    GUARD(c)
    ARRAYS("fmi3SetClock", vr, nvr, values, nvr)
    return judged(g, p_fmi3SetClock(g->inner, vr, nvr, values));
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{
    GUARD(c)
    if (n == NULL)
        return refuse(g, "fmi3GetNumberOfVariableDependencies: nDependencies is NULL");
    return judged(g, p_fmi3GetNumberOfVariableDependencies(g->inner, vr, n));
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t n)
{
    GUARD(c)
    return judged(g, p_fmi3GetVariableDependencies(g->inner, dependent, elementIndicesOfDependent,
                                                   independents, elementIndicesOfIndependents,
                                                   dependencyKinds, n));
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state)
{
    GUARD(c)
    if (state == NULL)
        return refuse(g, "fmi3GetFMUState: FMUState is NULL");
    return judged(g, p_fmi3GetFMUState(g->inner, state));
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state)
{
    fmi3Status status;
    GUARD(c)
    if (state == NULL)
        return refuse(g, "fmi3SetFMUState: FMUState is NULL");
    status = judged(g, p_fmi3SetFMUState(g->inner, state));
    if (status <= fmi3Warning)
        g->stepped = 1; /* the restored state carries its own time */
    return status;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state)
{
    GUARD(c)
    if (state == NULL || *state == NULL)
        return fmi3OK; /* nothing to free (a NULL state is ignored) */
    return judged(g, p_fmi3FreeFMUState(g->inner, state));
}

/* Serialized states carry the envelope of fmi_guard.h in front of pythonfmu3's bytes. */
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size)
{
    fmi3Status status;
    GUARD(c)
    if (state == NULL || size == NULL)
        return refuse(g, "fmi3SerializedFMUStateSize: FMUState or size is NULL");
    status = judged(g, p_fmi3SerializedFMUStateSize(g->inner, state, size));
    if (status <= fmi3Warning)
        *size += ENVELOPE_SIZE;
    return status;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size)
{
    fmi3Status status;
    GUARD(c)
    if (state == NULL || bytes == NULL)
        return refuse(g, "fmi3SerializeFMUState: FMUState or serializedState is NULL");
    if (size < ENVELOPE_SIZE)
        return refuse(g, "fmi3SerializeFMUState: size is smaller than fmi3SerializedFMUStateSize");
    status = judged(g, p_fmi3SerializeFMUState(g->inner, state, bytes + ENVELOPE_SIZE,
                                               size - ENVELOPE_SIZE));
    if (status <= fmi3Warning)
        envelope_write((char *)bytes, (const char *)bytes + ENVELOPE_SIZE, size - ENVELOPE_SIZE);
    return status;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size,
                                   fmi3FMUState *state)
{
    char err[512], text[600];
    GUARD(c)
    if (state == NULL)
        return refuse(g, "fmi3DeserializeFMUState: FMUState is NULL");
    if (envelope_check((const char *)bytes, size, err, sizeof err) != 0) {
        snprintf(text, sizeof text, "fmi3DeserializeFMUState: %s", err);
        return refuse(g, text);
    }
    return judged(g, p_fmi3DeserializeFMUState(g->inner, bytes + ENVELOPE_SIZE,
                                               size - ENVELOPE_SIZE, state));
}

#define DERIVATIVE(name) \
    fmi3Status name(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns, \
                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], \
                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) \
    { GUARD(c) return judged(g, p_##name(g->inner, unknowns, nUnknowns, knowns, nKnowns, seed, \
                                         nSeed, sensitivity, nSensitivity)); }
DERIVATIVE(fmi3GetDirectionalDerivative)
DERIVATIVE(fmi3GetAdjointDerivative)

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    GUARD(c)
    return judged(g, p_fmi3GetIntervalDecimal(g->inner, vr, n, intervals, qualifiers));
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    GUARD(c)
    return judged(g, p_fmi3GetIntervalFraction(g->inner, vr, n, counters, resolutions, qualifiers));
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 shifts[])
{
    GUARD(c)
    return judged(g, p_fmi3GetShiftDecimal(g->inner, vr, n, shifts));
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    GUARD(c)
    return judged(g, p_fmi3GetShiftFraction(g->inner, vr, n, counters, resolutions));
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 intervals[])
{
    GUARD(c)
    return judged(g, p_fmi3SetIntervalDecimal(g->inner, vr, n, intervals));
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    GUARD(c)
    return judged(g, p_fmi3SetIntervalFraction(g->inner, vr, n, counters, resolutions));
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 shifts[])
{
    GUARD(c)
    return judged(g, p_fmi3SetShiftDecimal(g->inner, vr, n, shifts));
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    GUARD(c)
    return judged(g, p_fmi3SetShiftFraction(g->inner, vr, n, counters, resolutions));
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    GUARD(c)
    return judged(g, p_fmi3UpdateDiscreteStates(g->inner, discreteStatesNeedUpdate,
                                                terminateSimulation,
                                                nominalsOfContinuousStatesChanged,
                                                valuesOfContinuousStatesChanged,
                                                nextEventTimeDefined, nextEventTime));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetPrior,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    GUARD(c)
    return judged(g, p_fmi3CompletedIntegratorStep(g->inner, noSetPrior, enterEventMode,
                                                   terminateSimulation));
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    GUARD(c)
    return judged(g, p_fmi3SetTime(g->inner, time));
}

#define STATES_IN(name, type) \
    fmi3Status name(fmi3Instance c, type x[], size_t n) \
    { GUARD(c) ARRAYS(#name, x, n, x, n) return judged(g, p_##name(g->inner, x, n)); }
STATES_IN(fmi3SetContinuousStates, const fmi3Float64)
STATES_IN(fmi3GetContinuousStateDerivatives, fmi3Float64)
STATES_IN(fmi3GetEventIndicators, fmi3Float64)
STATES_IN(fmi3GetContinuousStates, fmi3Float64)
STATES_IN(fmi3GetNominalsOfContinuousStates, fmi3Float64)

#define COUNT(name) \
    fmi3Status name(fmi3Instance c, size_t *n) \
    { GUARD(c) if (n == NULL) return refuse(g, #name ": the count pointer is NULL"); \
      return judged(g, p_##name(g->inner, n)); }
COUNT(fmi3GetNumberOfEventIndicators)
COUNT(fmi3GetNumberOfContinuousStates)

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    GUARD(c)
    ARRAYS("fmi3GetOutputDerivatives", vr, nvr, values, nValues)
    return judged(g, p_fmi3GetOutputDerivatives(g->inner, vr, nvr, orders, values, nValues));
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    fmi3Status status;
    GUARD(c)
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL
        || lastSuccessfulTime == NULL)
        return refuse(g, "fmi3DoStep: an output argument (eventHandlingNeeded, terminateSimulation, "
                         "earlyReturn, lastSuccessfulTime) is NULL");
    if (!g->stepped && !(fabs(t - g->start) <= 1e-9 * fmax(1.0, fabs(g->start)))) {
        char text[300];
        snprintf(text, sizeof text, "fmi3DoStep: currentCommunicationPoint %.17g s is not the FMU's "
                 "time %.17g s (the first step starts at the startTime of "
                 "fmi3EnterInitializationMode)", t, g->start);
        return refuse(g, text);
    }
    status = judged(g, p_fmi3DoStep(g->inner, t, h, noSetPrior, eventHandlingNeeded,
                                    terminateSimulation, earlyReturn, lastSuccessfulTime));
    if (status <= fmi3Warning)
        g->stepped = 1;
    return status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    GUARD(c)
    return judged(g, p_fmi3ActivateModelPartition(g->inner, clockReference, activationTime));
}
