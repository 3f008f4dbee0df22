/*
 * FMI 3.0 Co-Simulation interface of a native FMU over its FMI 2.0 plumbing (one translation unit).
 *
 * Included by fmus/vehicle/native/fmi3.c and fmus/bridge/native/fmi3.c after they have included
 * their fmi2.c with FMI2_FUNCTION_PREFIX tb2_ and FMI2_Export static: the FMI 2.0 functions then
 * are static functions tb2_fmi2... of this translation unit (nothing of them is exported), and the
 * FMI 3.0 functions below call them. The model (model.c), its variable table, checks, messages,
 * life cycle, FMU state and the instance registry are therefore the ones of the FMI 2.0 FMU; what
 * this file adds is FMI 3.0's shape:
 *
 *   - fmi3InstantiateCoSimulation takes a resource *path*; it is passed on as a file URI
 *     (file://<path>, percent-encoded), which the FMI 2.0 code decodes back;
 *   - the FMI 2.0 logger (variadic, with the instance name) forwards to fmi3LogMessageCallback;
 *     the FMI 2.0 function names in messages are given their FMI 3.0 names;
 *   - fmi3EnterInitializationMode is fmi2SetupExperiment + fmi2EnterInitializationMode;
 *   - Float64 and Int32 variables are FMI 2.0's Real and Integer; the independent variable `time`
 *     (FMI 3.0 requires one, value reference TB3_VR_TIME, one past the FMI 2.0 table) reads as
 *     the FMU's time and cannot be set;
 *   - every FMI 3.0 function is exported; those of Model Exchange, Scheduled Execution, event
 *     mode, clocks and the other variable types return fmi3Error with a message (recoverable:
 *     the instance stays usable), never fmi3Fatal.
 *
 *   - the live FMI 3.0 instances are registered (in the shared registry of tb_fmi2.c): a call on
 *     a freed or foreign instance, or a second fmi3FreeInstance, returns fmi3Error (or nothing)
 *     without touching memory.
 *
 * Needs from the includer: the FMI 2.0 Instance type (with fields host, a TbHost, and d.time),
 * TB3_N_VARS (size of the FMI 2.0 table), TB3_NAME(i) (name of value reference i), TB3_IS_INT(i)
 * (1 for an Int32 variable) and TB3_WHAT (the FMU in words, for messages).
 */
#ifndef TB_FMI3_OVER_FMI2_H
#define TB_FMI3_OVER_FMI2_H

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"


#define TB3_VR_TIME ((fmi3ValueReference)TB3_N_VARS)

/* The host's FMI 3.0 callback, reached from the FMI 2.0 logger through componentEnvironment. */
typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Fmi3Env;

/* FMI 2.0 names that appear in the FMI 2.0 code's messages and their FMI 3.0 names. */
static const char *const TB3_RENAMES[][2] = {
    {"fmi2SetupExperiment", "fmi3EnterInitializationMode"},
    {"fmi2Instantiate", "fmi3InstantiateCoSimulation"},
    {"fmi2GetReal", "fmi3GetFloat64"},
    {"fmi2SetReal", "fmi3SetFloat64"},
    {"fmi2GetInteger", "fmi3GetInt32"},
    {"fmi2SetInteger", "fmi3SetInt32"},
    {"fmi2GetFMUstate", "fmi3GetFMUState"},
    {"fmi2SetFMUstate", "fmi3SetFMUState"},
    {"fmi2FreeFMUstate", "fmi3FreeFMUState"},
    {"fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize"},
    {"fmi2SerializeFMUstate", "fmi3SerializeFMUState"},
    {"fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState"},
    {"fmuGUID", "instantiationToken"},
    {"fmuResourceLocation", "resourcePath"},
    {"is a Real variable, not Integer", "is a Float64 variable, not Int32"},
    {"is an Integer variable, not Real", "is an Int32 variable, not Float64"},
    {"has Real variables only", "has Float64 variables only"},
    {"FMI 2.0 4.2.2: it must", "FMI 3.0 fmi3DoStep: it must"},
    {"fmi2", "fmi3"},
};

static void tb3_rename(const char *in, char *out, size_t size) {
    size_t i = 0, k;
    while (*in && i + 1 < size) {
        int done = 0;
        for (k = 0; k < sizeof(TB3_RENAMES) / sizeof(TB3_RENAMES[0]) && !done; k++) {
            size_t n = strlen(TB3_RENAMES[k][0]);
            if (strncmp(in, TB3_RENAMES[k][0], n) == 0) {
                size_t m = strlen(TB3_RENAMES[k][1]);
                if (i + m >= size) m = size - 1 - i;
                memcpy(out + i, TB3_RENAMES[k][1], m);
                i += m;
                in += n;
                done = 1;
            }
        }
        if (!done) out[i++] = *in++;
    }
    out[i] = '\0';
}

/* The FMI 2.0 code passes finished text as `message` (no format arguments). */
static void tb3_logger(fmi2ComponentEnvironment environment, fmi2String instanceName,
                       fmi2Status status, fmi2String category, fmi2String message, ...) {
    const Fmi3Env *e = (const Fmi3Env *)environment;
    char text[2048];
    (void)instanceName;
    if (!e || !e->log) return;
    tb3_rename(message ? message : "", text, sizeof(text));
    e->log(e->env, (fmi3Status)status, category, text);
}

/* ---- live instances ---------------------------------------------------------------------- */

/* The FMI 3.0 instances are registered in the shared registry's FMI 3.0 set (tb_fmi2.c): the same
   pointers as the FMI 2.0 components under them, which are also in its FMI 2.0 set. */

/* The live instance behind `instance`, or NULL (NULL, freed or foreign). */
static Instance *tb3_instance(fmi3Instance instance) {
    return tb_live_find(TB_LIVE_FMI3, instance, 0) ? (Instance *)instance : NULL;
}

/* Return fmi3Error from the calling function unless `instance` is live. */
#define TB3_LIVE(instance) \
    if (!tb3_instance(instance)) return fmi3Error

static fmi3Status tb3_error(fmi3Instance instance, const char *fmt, ...) {
    Instance *inst = tb3_instance(instance);
    char text[1024];
    va_list ap;
    if (!inst) return fmi3Error;
    va_start(ap, fmt);
    vsnprintf(text, sizeof(text), fmt, ap);
    va_end(ap);
    tb_log(&inst->host, fmi2Error, "logStatusError", "%s", text);
    return fmi3Error;
}

static fmi3Status tb3_unsupported(fmi3Instance instance, const char *call) {
    return tb3_error(instance, "%s is not supported: " TB3_WHAT " is an FMI 3.0 Co-Simulation FMU "
                     "without event mode, clocks or derivatives", call);
}

static const char *tb3_name(fmi3ValueReference vr) {
    if (vr == TB3_VR_TIME) return "time";
    return vr < (fmi3ValueReference)TB3_N_VARS ? TB3_NAME(vr) : NULL;
}

/* fmi3Error for a Get/Set of a type the FMU has no variable of, naming the first variable. */
static fmi3Status tb3_wrong_type(fmi3Instance instance, const char *call, const char *type,
                                 const fmi3ValueReference vr[], size_t nvr) {
    const char *name;
    if (!tb3_instance(instance)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (!vr) return tb3_error(instance, "%s: valueReferences is NULL", call);
    name = tb3_name(vr[0]);
    if (!name) return tb3_error(instance, "%s: unknown value reference %u", call, (unsigned)vr[0]);
    return tb3_error(instance, "%s: %s is a %s variable, not %s", call, name,
                     vr[0] != TB3_VR_TIME && TB3_IS_INT(vr[0]) ? "Int32" : "Float64", type);
}

/* fmi3Error unless nValues equals nValueReferences (every variable is a scalar). */
static int tb3_counts_differ(fmi3Instance instance, const char *call, size_t nvr, size_t nv) {
    if (nvr == nv) return 0;
    tb3_error(instance, "%s: nValues (%lu) must equal nValueReferences (%lu): every variable is "
              "a scalar", call, (unsigned long)nv, (unsigned long)nvr);
    return 1;
}

/* ---- inquire version, logging, life cycle ---------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2SetDebugLogging((fmi2Component)instance, loggingOn ? fmi2True
                                               : fmi2False, nCategories, categories);
}

/* `path` as a file URI: file:// and the path with every byte but [A-Za-z0-9-._~/] as %XX. */
static int tb3_file_uri(const char *path, char *out, size_t size) {
    static const char hex[] = "0123456789ABCDEF";
    size_t i = 7;
    if (size < 8) return -1;
    memcpy(out, "file://", 7);
    for (; *path; path++) {
        unsigned char c = (unsigned char)*path;
        int plain = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9')
                    || c == '-' || c == '.' || c == '_' || c == '~' || c == '/';
        if (i + (plain ? 1 : 3) >= size) return -1;
        if (plain) {
            out[i++] = (char)c;
        } else {
            out[i++] = '%';
            out[i++] = hex[c >> 4];
            out[i++] = hex[c & 15];
        }
    }
    out[i] = '\0';
    return 0;
}

static void tb3_log_plain(fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                          const char *text) {
    if (log) log(env, fmi3Error, "logStatusError", text);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    fmi2CallbackFunctions cb;
    Fmi3Env *e;
    char *uri = NULL;
    fmi2Component c;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        tb3_log_plain(instanceEnvironment, logMessage, "eventModeUsed must be false: "
                      TB3_WHAT " has no event mode (hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        tb3_log_plain(instanceEnvironment, logMessage, "requiredIntermediateVariables must be "
                      "empty: " TB3_WHAT " provides no intermediate update");
        return NULL;
    }
    e = (Fmi3Env *)calloc(1, sizeof(Fmi3Env));
    if (!e) return NULL;
    e->env = instanceEnvironment;
    e->log = logMessage;
    if (resourcePath && *resourcePath) {
        size_t size = 3 * strlen(resourcePath) + 8;
        uri = (char *)malloc(size);
        if (!uri || tb3_file_uri(resourcePath, uri, size)) {
            free(uri);
            free(e);
            return NULL;
        }
    }
    memset(&cb, 0, sizeof(cb));
    cb.logger = tb3_logger;
    cb.componentEnvironment = e;
    c = tb2_fmi2Instantiate(instanceName, fmi2CoSimulation, instantiationToken, uri, &cb,
                            visible ? fmi2True : fmi2False, loggingOn ? fmi2True : fmi2False);
    free(uri);
    if (c && !tb_live_add(TB_LIVE_FMI3, c)) {
        tb2_fmi2FreeInstance(c);
        c = NULL;
    }
    if (!c) free(e);
    return (fmi3Instance)c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    tb3_log_plain(instanceEnvironment, logMessage,
                  TB3_WHAT " supports co-simulation only (fmi3InstantiateCoSimulation)");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    tb3_log_plain(instanceEnvironment, logMessage,
                  TB3_WHAT " supports co-simulation only (fmi3InstantiateCoSimulation)");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    Fmi3Env *e;
    if (!tb_live_find(TB_LIVE_FMI3, inst, 1)) return; /* NULL, never created here, or freed */
    e = (Fmi3Env *)inst->host.cb.componentEnvironment;
    tb2_fmi2FreeInstance((fmi2Component)inst);
    free(e);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi2Status s;
    TB3_LIVE(instance);
    s = tb2_fmi2SetupExperiment((fmi2Component)instance, toleranceDefined ? fmi2True
                                           : fmi2False, tolerance, startTime, stopTimeDefined
                                           ? fmi2True : fmi2False, stopTime);
    if (s > fmi2Warning) return (fmi3Status)s;
    return (fmi3Status)tb2_fmi2EnterInitializationMode((fmi2Component)instance);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2ExitInitializationMode((fmi2Component)instance);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return tb3_unsupported(instance, "fmi3EnterEventMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2Terminate((fmi2Component)instance);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2Reset((fmi2Component)instance);
}

/* ---- Float64 and Int32: FMI 2.0's Real and Integer, and the independent variable ------------ */

static int tb3_has_time(const fmi3ValueReference vr[], size_t nvr) {
    size_t i;
    for (i = 0; i < nvr; i++)
        if (vr[i] == TB3_VR_TIME) return 1;
    return 0;
}

/* Index of the first value reference in vr that is a Float64 variable (time included), or -1. */
static long tb3_first_float64(const fmi3ValueReference vr[], size_t nvr) {
    size_t i;
    for (i = 0; i < nvr; i++)
        if (vr[i] == TB3_VR_TIME || (vr[i] < (fmi3ValueReference)TB3_N_VARS && !TB3_IS_INT(vr[i])))
            return (long)i;
    return -1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    Instance *inst = tb3_instance(instance);
    size_t i;
    if (!inst) return fmi3Error;
    if (tb3_counts_differ(instance, "fmi3GetFloat64", nValueReferences, nValues))
        return fmi3Error;
    if (nValueReferences > 0 && valueReferences && values
        && tb3_has_time(valueReferences, nValueReferences)) {
        for (i = 0; i < nValueReferences; i++) {
            if (valueReferences[i] == TB3_VR_TIME) {
                values[i] = inst->d.time;
            } else {
                fmi2Status s = tb2_fmi2GetReal((fmi2Component)inst, &valueReferences[i], 1,
                                               &values[i]);
                if (s != fmi2OK) return (fmi3Status)s;
            }
        }
        return fmi3OK;
    }
    return (fmi3Status)tb2_fmi2GetReal((fmi2Component)inst, valueReferences, nValueReferences,
                                       values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    if (!tb3_instance(instance)) return fmi3Error;
    if (tb3_counts_differ(instance, "fmi3SetFloat64", nValueReferences, nValues))
        return fmi3Error;
    if (nValueReferences > 0 && valueReferences && tb3_has_time(valueReferences, nValueReferences))
        return tb3_error(instance, "fmi3SetFloat64: time is the independent variable and cannot "
                         "be set");
    return (fmi3Status)tb2_fmi2SetReal((fmi2Component)instance, valueReferences, nValueReferences,
                                       values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    if (!tb3_instance(instance)) return fmi3Error;
    if (tb3_counts_differ(instance, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences > 0 && valueReferences) {
        long i = tb3_first_float64(valueReferences, nValueReferences);
        if (i >= 0)
            return tb3_wrong_type(instance, "fmi3GetInt32", "Int32", &valueReferences[i], 1);
    }
    return (fmi3Status)tb2_fmi2GetInteger((fmi2Component)instance, valueReferences,
                                          nValueReferences, values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    if (!tb3_instance(instance)) return fmi3Error;
    if (tb3_counts_differ(instance, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences > 0 && valueReferences) {
        long i = tb3_first_float64(valueReferences, nValueReferences);
        if (i >= 0)
            return tb3_wrong_type(instance, "fmi3SetInt32", "Int32", &valueReferences[i], 1);
    }
    return (fmi3Status)tb2_fmi2SetInteger((fmi2Component)instance, valueReferences,
                                          nValueReferences, values);
}

/* The types this FMU has no variable of. */
#define TB3_NO_TYPE(T, CT)                                                                       \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],     \
                          size_t nValueReferences, CT values[], size_t nValues) {                \
        (void)values; (void)nValues;                                                             \
        return tb3_wrong_type(instance, "fmi3Get" #T, #T, valueReferences, nValueReferences);    \
    }                                                                                            \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],     \
                          size_t nValueReferences, const CT values[], size_t nValues) {          \
        (void)values; (void)nValues;                                                             \
        return tb3_wrong_type(instance, "fmi3Set" #T, #T, valueReferences, nValueReferences);    \
    }

TB3_NO_TYPE(Float32, fmi3Float32)
TB3_NO_TYPE(Int8, fmi3Int8)
TB3_NO_TYPE(UInt8, fmi3UInt8)
TB3_NO_TYPE(Int16, fmi3Int16)
TB3_NO_TYPE(UInt16, fmi3UInt16)
TB3_NO_TYPE(UInt32, fmi3UInt32)
TB3_NO_TYPE(Int64, fmi3Int64)
TB3_NO_TYPE(UInt64, fmi3UInt64)
TB3_NO_TYPE(Boolean, fmi3Boolean)
TB3_NO_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return tb3_wrong_type(instance, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return tb3_wrong_type(instance, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    (void)values;
    return tb3_wrong_type(instance, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    (void)values;
    return tb3_wrong_type(instance, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

/* ---- dependencies, FMU state ------------------------------------------------------------------ */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return tb3_unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return tb3_unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2GetFMUstate((fmi2Component)instance, (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2SetFMUstate((fmi2Component)instance, (fmi2FMUstate)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2FreeFMUstate((fmi2Component)instance, (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2SerializedFMUstateSize((fmi2Component)instance,
                                                      (fmi2FMUstate)FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2SerializeFMUstate((fmi2Component)instance, (fmi2FMUstate)FMUState,
                                                 (fmi2Byte *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    TB3_LIVE(instance);
    return (fmi3Status)tb2_fmi2DeSerializeFMUstate((fmi2Component)instance,
                                                   (const fmi2Byte *)serializedState, size,
                                                   (fmi2FMUstate *)FMUState);
}

/* ---- what this FMU does not provide ---------------------------------------------------------- */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return tb3_unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return tb3_unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return tb3_unsupported(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return tb3_unsupported(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)intervals; (void)qualifiers;
    return tb3_wrong_type(instance, "fmi3GetIntervalDecimal", "Clock", vr, nvr);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)counters; (void)resolutions; (void)qualifiers;
    return tb3_wrong_type(instance, "fmi3GetIntervalFraction", "Clock", vr, nvr);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)shifts;
    return tb3_wrong_type(instance, "fmi3GetShiftDecimal", "Clock", vr, nvr);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)counters; (void)resolutions;
    return tb3_wrong_type(instance, "fmi3GetShiftFraction", "Clock", vr, nvr);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)intervals;
    return tb3_wrong_type(instance, "fmi3SetIntervalDecimal", "Clock", vr, nvr);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)counters; (void)resolutions;
    return tb3_wrong_type(instance, "fmi3SetIntervalFraction", "Clock", vr, nvr);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)shifts;
    return tb3_wrong_type(instance, "fmi3SetShiftDecimal", "Clock", vr, nvr);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)counters; (void)resolutions;
    return tb3_wrong_type(instance, "fmi3SetShiftFraction", "Clock", vr, nvr);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return tb3_unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return tb3_unsupported(instance, "fmi3UpdateDiscreteStates");
}

/* Model Exchange: no instance of this FMU is a Model Exchange one. */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return tb3_unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return tb3_unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return tb3_unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return tb3_unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return tb3_unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return tb3_unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return tb3_unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return tb3_unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return tb3_unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return tb3_unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

/* ---- co-simulation ------------------------------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return tb3_unsupported(instance, "fmi3EnterStepMode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (!tb3_instance(instance)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    return tb3_error(instance, "fmi3GetOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *inst = tb3_instance(instance);
    fmi2Status s;
    if (!inst) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return tb3_error(instance, "fmi3DoStep: eventHandlingNeeded, terminateSimulation, "
                         "earlyReturn and lastSuccessfulTime must not be NULL");
    s = tb2_fmi2DoStep((fmi2Component)inst, currentCommunicationPoint, communicationStepSize,
                       noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->d.time;
    return (fmi3Status)s;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return tb3_unsupported(instance, "fmi3ActivateModelPartition");
}

#endif
