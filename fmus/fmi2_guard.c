/*
 * FMI 2.0 co-simulation guard in front of pythonfmu's binary (built into every FMU by fmus/build.py).
 *
 * pythonfmu 0.7's binary (renamed <model>_pythonfmu.so in the FMU) turns every Python exception
 * into fmi2Fatal, and a host without libpython in its process crashes at the first call. This
 * library is the FMU's binary <model>.so; it forwards every FMI function to pythonfmu's and
 *
 *   - loads libpython (RTLD_GLOBAL) when the host process has none: $TRAINBRIDGE_LIBPYTHON, then
 *     the library of the Python the FMU was built with, then its soname; if none loads,
 *     fmi2Instantiate logs what to do and returns NULL instead of crashing;
 *   - returns fmi2Error, not fmi2Fatal, when the Python slave raised FmiInputError (a value,
 *     argument or call the FMU refuses: recoverable), logging the message with fmi2Error;
 *   - always passes error, fatal and warning messages to the host's logger (pythonfmu drops them
 *     unless debug logging is on), the others when the host turned logging on;
 *   - releases pythonfmu's interpreter state before pythonfmu's own exit handlers run. pythonfmu
 *     0.7 keeps it in a static std::shared_ptr and also resets that pointer from an ELF destructor
 *     (onLibraryUnload -> finalizePythonInterpreter). When the host exits with the library still
 *     loaded (it freed the instances without dlclose, as libcosim, ecos and the project's master
 *     do), exit() first runs the shared_ptr's static destructor and then the ELF destructor, which
 *     resets the destroyed pointer again: a read of freed memory (valgrind: "Invalid read of size
 *     4 in finalizePythonInterpreter ... block free'd by __run_exit_handlers") and, about once in
 *     ten exits, heap corruption ("corrupted double-linked list", exit code 134). An atexit handler
 *     registered after pythonfmu's binary is loaded runs before its static destructors (exit
 *     handlers run last-in first-out) and calls finalizePythonInterpreter while the pointer is
 *     alive; the later resets then find it empty.
 *
 * The FMI 2.0 types and signatures are declared here from the standard (FMI 2.0.4, section 2.1).
 * Compile: cc -shared -fPIC -O2 -DTB_LIBPYTHON='"..."' -DTB_LIBPYTHON_SONAME='"..."' fmi2_guard.c -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef TB_LIBPYTHON
#define TB_LIBPYTHON ""
#endif
#ifndef TB_LIBPYTHON_SONAME
#define TB_LIBPYTHON_SONAME ""
#endif
#ifndef TB_PYTHON_VERSION
#define TB_PYTHON_VERSION "3"
#endif

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))
/* The marker of a recoverable error in pythonfmu's message: the repr of the Python exception. */
#define RECOVERABLE_MARKER "FmiInputError("

/* One instance: pythonfmu's component, the host's callbacks, and what the logger saw. */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    int logging_on;
    int recoverable; /* set by the logger when the current call raised FmiInputError */
    char name[256];
} Guard;

/* pythonfmu's binary, loaded once per process for this FMU. */
static void *backend;

#define BACKEND_FUNCTIONS(X) \
    X(fmi2SetDebugLogging) X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) \
    X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate) \
    X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) \
    X(fmi2DeSerializeFMUstate) X(fmi2DoStep) X(fmi2GetRealStatus) X(fmi2GetBooleanStatus)

#define DECLARE_POINTER(f) static void *p_##f;
BACKEND_FUNCTIONS(DECLARE_POINTER)

/* The text goes as the format itself, '%' doubled: printf-style hosts print it, and hosts that
 * read the format without its arguments (FMPy's ctypes callback) see the text, not "%s". */
static void log_text(const fmi2CallbackFunctions *f, fmi2String name, fmi2Status status,
                     const char *category, const char *text)
{
    char escaped[8192];
    size_t i = 0;
    for (; *text != '\0' && i + 2 < sizeof escaped; ++text) {
        if (*text == '%')
            escaped[i++] = '%';
        escaped[i++] = *text;
    }
    escaped[i] = '\0';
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
    char text[4096];
    va_list args;
    (void)instance;
    va_start(args, message);
    vsnprintf(text, sizeof text, message != NULL ? message : "", args);
    va_end(args);
    if (status == fmi2Fatal && strstr(text, RECOVERABLE_MARKER) != NULL) {
        g->recoverable = 1;
        status = fmi2Error;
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

/* Load libpython into the global namespace unless the host already has one; 0 on success. */
static int ensure_libpython(char *tried, size_t size)
{
    const char *candidates[3];
    int i;
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL)
        return 0;
    candidates[0] = getenv("TRAINBRIDGE_LIBPYTHON");
    candidates[1] = TB_LIBPYTHON;
    candidates[2] = TB_LIBPYTHON_SONAME;
    tried[0] = '\0';
    for (i = 0; i < 3; ++i) {
        if (candidates[i] == NULL || candidates[i][0] == '\0')
            continue;
        if (dlopen(candidates[i], RTLD_NOW | RTLD_GLOBAL) != NULL)
            return 0;
        strncat(tried, candidates[i], size - strlen(tried) - 1);
        strncat(tried, "; ", size - strlen(tried) - 1);
    }
    return -1;
}

/* pythonfmu's finalizePythonInterpreter: resets its static interpreter state. */
static void (*p_finalize)(void);

static void release_interpreter_state(void)
{
    if (p_finalize != NULL)
        p_finalize();
}

/* Load pythonfmu's binary from this library's folder; 0 on success, else a message in err. */
static int ensure_backend(char *err, size_t size)
{
    Dl_info info;
    char path[4096];
    size_t n;
    if (backend != NULL)
        return 0;
    if (dladdr((void *)&ensure_backend, &info) == 0 || info.dli_fname == NULL) {
        snprintf(err, size, "cannot find the FMU's binary folder");
        return -1;
    }
    snprintf(path, sizeof path, "%s", info.dli_fname);
    n = strlen(path);
    if (n > 3 && strcmp(path + n - 3, ".so") == 0)
        path[n - 3] = '\0';
    strncat(path, "_pythonfmu.so", sizeof path - strlen(path) - 1);
    backend = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (backend == NULL) {
        snprintf(err, size, "cannot load %s: %s", path, dlerror());
        return -1;
    }
#define RESOLVE(f) p_##f = dlsym(backend, #f); if (p_##f == NULL) { snprintf(err, size, "%s lacks " #f, path); return -1; }
    BACKEND_FUNCTIONS(RESOLVE)
    p_finalize = (void (*)(void))dlsym(backend, "finalizePythonInterpreter");
    if (p_finalize != NULL)
        atexit(release_interpreter_state);
    return 0;
}

static void early_log(const fmi2CallbackFunctions *functions, fmi2String name, const char *text)
{
    if (functions != NULL && functions->logger != NULL)
        log_text(functions, name, fmi2Error, "logStatusError", text);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char tried[2048], err[4096], text[8192];
    Guard *g;
    typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                         const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    if (ensure_libpython(tried, sizeof tried) != 0) {
        snprintf(text, sizeof text,
                 "this FMU runs Python " TB_PYTHON_VERSION " through pythonfmu, and the host process "
                 "has no libpython (tried: %s). Start the host with LD_PRELOAD=<path to libpython> "
                 "or set TRAINBRIDGE_LIBPYTHON=<path to libpython>; the Python's site-packages with "
                 "NumPy must be on PYTHONPATH.", tried);
        early_log(functions, instanceName, text);
        return NULL;
    }
    if (ensure_backend(err, sizeof err) != 0) {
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
    g->inner = ((Instantiate)p_fmi2Instantiate)(instanceName, fmuType, guid, resources, &g->mine,
                                               visible, 1);
    if (g->inner == NULL) {
        free(g);
        return NULL;
    }
    return g;
}

#define GUARD(c) Guard *g = (Guard *)(c); if (g == NULL) return fmi2Error; g->recoverable = 0;

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Guard *g = (Guard *)c;
    if (g == NULL)
        return;
    ((void (*)(fmi2Component))p_fmi2FreeInstance)(g->inner);
    free(g);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    GUARD(c)
    (void)n; (void)cats;
    g->logging_on = on;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                                      fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real))
                      p_fmi2SetupExperiment)(g->inner, tolDefined, tol, start, stopDefined, stop));
}

#define NO_ARGUMENT(name) \
    EXPORT fmi2Status name(fmi2Component c) \
    { GUARD(c) return judged(g, ((fmi2Status(*)(fmi2Component))p_##name)(g->inner)); }
NO_ARGUMENT(fmi2EnterInitializationMode)
NO_ARGUMENT(fmi2ExitInitializationMode)
NO_ARGUMENT(fmi2Terminate)
NO_ARGUMENT(fmi2Reset)

#define VALUES(name, type) \
    EXPORT fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type value[]) \
    { GUARD(c) return judged(g, ((fmi2Status(*)(fmi2Component, const fmi2ValueReference *, size_t, type *)) \
                                 p_##name)(g->inner, vr, n, value)); }
VALUES(fmi2GetReal, fmi2Real)
VALUES(fmi2GetInteger, fmi2Integer)
VALUES(fmi2GetBoolean, fmi2Boolean)
VALUES(fmi2GetString, fmi2String)
VALUES(fmi2SetReal, const fmi2Real)
VALUES(fmi2SetInteger, const fmi2Integer)
VALUES(fmi2SetBoolean, const fmi2Boolean)
VALUES(fmi2SetString, const fmi2String)

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2FMUstate *))p_fmi2GetFMUstate)(g->inner, state));
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2FMUstate))p_fmi2SetFMUstate)(g->inner, state));
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2FMUstate *))p_fmi2FreeFMUstate)(g->inner, state));
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2FMUstate, size_t *))p_fmi2SerializedFMUstateSize)(
                         g->inner, state, size));
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2FMUstate, fmi2Byte *, size_t))p_fmi2SerializeFMUstate)(
                         g->inner, state, bytes, size));
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, const fmi2Byte *, size_t, fmi2FMUstate *))
                      p_fmi2DeSerializeFMUstate)(g->inner, bytes, size, state));
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))p_fmi2DoStep)(
                         g->inner, t, h, noSetPrior));
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2StatusKind, fmi2Real *))p_fmi2GetRealStatus)(
                         g->inner, s, value));
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    GUARD(c)
    return judged(g, ((fmi2Status(*)(fmi2Component, fmi2StatusKind, fmi2Boolean *))p_fmi2GetBooleanStatus)(
                         g->inner, s, value));
}

static fmi2Status unsupported(fmi2Component c, const char *what)
{
    GUARD(c)
    host_log(g, fmi2Error, "logStatusError", what);
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus is not supported (steps are synchronous)");
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus is not supported");
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus is not supported");
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep is not supported (steps are synchronous)");
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative is false)");
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs is false)");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder is 0)");
}
