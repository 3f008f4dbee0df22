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
 */
#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <pthread.h>
#endif

#include "fmi2Functions.h"
#include "model.h"
#include "vehicle_vars.h"

#define H_DEFAULT 1e-3
#define H_REL_TOL 1e-9
#define TIME_REL_TOL 1e-9 /* a communication point is the FMU's time within this, times max(1 s, |t|) */
#define STATE_MAGIC 0x54425645484e3031ULL /* "TBVEHN01" */
#define START_VALUES_FILE "start_values.json"
#define START_VALUES_MAX_BYTES 65536 /* the file of a car is about 1 kB */
#define PATH_MAX_BYTES 4096

enum { KIND_PARAMETER = 0, KIND_INPUT = 1, KIND_OUTPUT = 2 };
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
    InstanceData d;
    double start[TB_N_REALS]; /* start values: the model description's, then start_values.json */
    int file_starts;          /* start_values.json was applied */
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    char message[512];
} Instance;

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

/* ---- live instances ------------------------------------------------------------------------- */

#ifdef _WIN32
static SRWLOCK registry_lock = SRWLOCK_INIT;
#define LOCK() AcquireSRWLockExclusive(&registry_lock)
#define UNLOCK() ReleaseSRWLockExclusive(&registry_lock)
#else
static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
#define LOCK() pthread_mutex_lock(&registry_lock)
#define UNLOCK() pthread_mutex_unlock(&registry_lock)
#endif
static Instance **registry;
static size_t registry_used, registry_size;

static int registry_add(Instance *inst) {
    int ok = 0;
    LOCK();
    if (registry_used == registry_size) {
        size_t size = registry_size ? 2 * registry_size : 16;
        Instance **grown = (Instance **)realloc(registry, size * sizeof(*grown));
        if (grown) {
            registry = grown;
            registry_size = size;
        }
    }
    if (registry_used < registry_size) {
        registry[registry_used++] = inst;
        ok = 1;
    }
    UNLOCK();
    return ok;
}

static int registry_has(const Instance *inst) {
    size_t i;
    int found = 0;
    if (!inst) return 0;
    LOCK();
    for (i = 0; i < registry_used && !found; i++) found = registry[i] == inst;
    UNLOCK();
    return found;
}

/* Remove inst; 1 if it was registered. */
static int registry_remove(const Instance *inst) {
    size_t i;
    int found = 0;
    LOCK();
    for (i = 0; i < registry_used; i++) {
        if (registry[i] == inst) {
            registry[i] = registry[--registry_used];
            found = 1;
            break;
        }
    }
    UNLOCK();
    return found;
}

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
    char text[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof(text), fmt, ap);
    va_end(ap);
    log_message(inst, fmi2Error, "logStatusError", "%s", text);
    return fmi2Error;
}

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
        return error(inst, "speed must be non-negative, got %.17g m/s", d->r[VR_speed]);
    if (vehicle_check_delta0(delta0, text, sizeof(text))) return error(inst, "%s", text);
    d->hertz_on = delta0 > 0.0;
    if (d->hertz_on)
        failed = hertz_init(&d->hertz, &p, hertz_constant_of(&p, delta0), h, text, sizeof(text));
    else
        failed = vehicle_init(&d->model, &p, h, text, sizeof(text));
    if (failed) {
        d->model_valid = 0;
        return error(inst, "%s", text);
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

/* ---- start values from resources/start_values.json ---------------------------------------- */

/* The file path of the FMI 2.0 resource URI `uri` (file:///path, file:/path, file://localhost/path;
 * percent-encoded octets decoded; on Windows file:///C:/x gives C:/x) joined with `file`, into
 * `out`. Returns 0, or 1 if `uri` is not a local file URI, or -1 (message in `text`) if it is
 * malformed or too long. */
static int resource_path(const char *uri, const char *file, char *out, size_t size, char *text,
                         size_t text_size) {
    const char *p;
    size_t n = 0, len;
    if (strncmp(uri, "file:", 5) != 0) return 1;
    p = uri + 5;
    if (strncmp(p, "//", 2) == 0) { /* an authority: empty or localhost */
        p += 2;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
        if (*p != '/') return 1;
    }
    if (*p != '/') {
        snprintf(text, text_size, "fmuResourceLocation %s is not an absolute file URI", uri);
        return -1;
    }
#ifdef _WIN32
    if (((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z')) && p[2] == ':')
        p++; /* a drive letter: /C:/x is C:/x */
#endif
    while (*p) {
        int c = (unsigned char)*p;
        if (c == '%') {
            int k, v = 0;
            for (k = 1; k <= 2 && v >= 0; k++) { /* stops at a NUL: never reads past it */
                int h = (unsigned char)p[k];
                v = 16 * v + (h >= '0' && h <= '9'   ? h - '0'
                              : h >= 'a' && h <= 'f' ? h - 'a' + 10
                              : h >= 'A' && h <= 'F' ? h - 'A' + 10
                                                     : -256);
            }
            if (v <= 0) {
                snprintf(text, text_size, "fmuResourceLocation %s: bad percent-encoding", uri);
                return -1;
            }
            c = v;
            p += 3;
        } else {
            p++;
        }
        if (n + 1 >= size) break;
        out[n++] = (char)c;
    }
    len = strlen(file);
    if (*p || n + 1 + len + 1 > size) {
        snprintf(text, text_size, "fmuResourceLocation is longer than %lu bytes",
                 (unsigned long)size);
        return -1;
    }
    if (n == 0 || out[n - 1] != '/') out[n++] = '/';
    memcpy(out + n, file, len + 1);
    return 0;
}

static const char *skip_ws(const char *p) {
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') p++;
    return p;
}

/* A JSON string at p (after the opening quote) into out; returns the end, or NULL. Names of
 * variables are ASCII: the escapes \" \\ \/ are accepted, other escapes and controls are not. */
static const char *json_string(const char *p, char *out, size_t size) {
    size_t n = 0;
    while (*p && *p != '"') {
        char c = *p++;
        if ((unsigned char)c < 0x20) return NULL;
        if (c == '\\') {
            c = *p++;
            if (c != '"' && c != '\\' && c != '/') return NULL;
        }
        if (n + 1 >= size) return NULL;
        out[n++] = c;
    }
    if (*p != '"') return NULL;
    out[n] = '\0';
    return p + 1;
}

/* A JSON number at p into *value; returns its end, or NULL if p is not one (JSON grammar). */
static const char *json_number(const char *p, double *value) {
    const char *q = p;
    char buf[64], *end;
    const char *point = localeconv()->decimal_point; /* strtod follows the host's locale */
    size_t n = 0, k;
    if (*q == '-') q++;
    if (*q == '0') q++;
    else if (*q >= '1' && *q <= '9') while (*q >= '0' && *q <= '9') q++;
    else return NULL;
    if (*q == '.') {
        q++;
        if (!(*q >= '0' && *q <= '9')) return NULL;
        while (*q >= '0' && *q <= '9') q++;
    }
    if (*q == 'e' || *q == 'E') {
        q++;
        if (*q == '+' || *q == '-') q++;
        if (!(*q >= '0' && *q <= '9')) return NULL;
        while (*q >= '0' && *q <= '9') q++;
    }
    for (; p < q; p++) {
        const char *piece = *p == '.' ? point : NULL;
        size_t len = piece ? strlen(piece) : 1;
        if (n + len + 1 > sizeof(buf)) return NULL;
        for (k = 0; k < len; k++) buf[n++] = piece ? piece[k] : *p;
    }
    buf[n] = '\0';
    *value = strtod(buf, &end);
    return *end == '\0' ? q : NULL;
}

/* Apply the flat JSON object `text` (name -> number) to the parameters in `start`; 0, or -1 with
 * a message in `msg`. Nothing is applied unless the whole object is valid. */
static int apply_start_values(const char *text, double *start, char *msg, size_t size) {
    double values[TB_N_REALS];
    int set[TB_N_REALS] = {0};
    const char *p = skip_ws(text), *end;
    char name[128];
    int i;
#define EXPECT(ch) do { if (*p != (ch)) goto syntax; p++; } while (0)
    EXPECT('{');
    p = skip_ws(p);
    if (*p == '}') {
        p++;
    } else {
        for (;;) {
            double value;
            EXPECT('"');
            if (!(end = json_string(p, name, sizeof(name)))) goto syntax;
            p = skip_ws(end);
            EXPECT(':');
            p = skip_ws(p);
            if (!(end = json_number(p, &value))) {
                snprintf(msg, size, START_VALUES_FILE ": the value of %s is not a number", name);
                return -1;
            }
            p = skip_ws(end);
            for (i = 0; i < TB_N_REALS && strcmp(TB_REAL_NAMES[i], name) != 0; i++) continue;
            if (i == TB_N_REALS || TB_REAL_KIND[i] != KIND_PARAMETER) {
                snprintf(msg, size, START_VALUES_FILE ": %s is not a parameter of this FMU", name);
                return -1;
            }
            if (!isfinite(value)) {
                snprintf(msg, size, START_VALUES_FILE ": %s must be finite, got %g", name, value);
                return -1;
            }
            values[i] = value;
            set[i] = 1;
            if (*p != ',') break;
            p = skip_ws(p + 1);
        }
        EXPECT('}');
    }
#undef EXPECT
    p = skip_ws(p);
    if (*p != '\0') goto syntax;
    for (i = 0; i < TB_N_REALS; i++)
        if (set[i]) start[i] = values[i];
    return 0;
syntax:
    snprintf(msg, size, START_VALUES_FILE ": not a flat JSON object of numbers (syntax error at "
             "byte %ld)", (long)(p - text));
    return -1;
}

/* Read <fmuResourceLocation>/start_values.json into inst->start if it exists: 0, or -1 after
 * logging why the file cannot be used. */
static int read_start_values(Instance *inst, const char *location) {
    char path[PATH_MAX_BYTES], text[PATH_MAX_BYTES + 128];
    char *data;
    size_t n;
    FILE *fh;
    int found;
    if (!location || !*location) return 0;
    found = resource_path(location, START_VALUES_FILE, path, sizeof(path), text, sizeof(text));
    if (found < 0) {
        error(inst, "%s", text);
        return -1;
    }
    if (found > 0) {
        log_message(inst, fmi2Warning, "logStatusWarning",
                    "fmuResourceLocation %s is not a local file URI: " START_VALUES_FILE
                    " is not read, the parameters start from the model description's defaults",
                    location);
        return 0;
    }
    errno = 0;
    fh = fopen(path, "rb");
    if (!fh) {
#ifdef ENOENT
        if (errno == ENOENT) return 0;
#endif
        error(inst, "cannot open %s: %s", path, strerror(errno));
        return -1;
    }
    data = (char *)malloc(START_VALUES_MAX_BYTES + 1);
    if (!data) {
        fclose(fh);
        error(inst, "out of memory reading %s", path);
        return -1;
    }
    n = fread(data, 1, START_VALUES_MAX_BYTES + 1, fh);
    if (ferror(fh) || n > START_VALUES_MAX_BYTES || memchr(data, '\0', n)) {
        int failed = ferror(fh);
        fclose(fh);
        free(data);
        if (failed) error(inst, "cannot read %s", path);
        else if (n > START_VALUES_MAX_BYTES)
            error(inst, "%s is larger than %d bytes", path, START_VALUES_MAX_BYTES);
        else error(inst, "%s contains a NUL byte", path);
        return -1;
    }
    fclose(fh);
    data[n] = '\0';
    if (apply_start_values(data, inst->start, text, sizeof(text))) {
        free(data);
        error(inst, "%s (%s)", text, path);
        return -1;
    }
    free(data);
    inst->file_starts = 1;
    log_message(inst, fmi2OK, "logAll", "parameter start values read from %s", path);
    return 0;
}

/* A call on an instance this library did not create, or has freed, returns fmi2Error (its logger
 * went with it: nothing can be logged). */
#define CHECK_INSTANCE(c)                         \
    Instance *inst = (Instance *)(c);             \
    if (!registry_has(inst)) return fmi2Error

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
    memcpy(inst->start, TB_REAL_START, sizeof(inst->start));
    if (read_start_values(inst, fmuResourceLocation)) {
        free(inst->name);
        free(inst);
        return NULL;
    }
    restart_data(inst);
    if (!registry_add(inst)) {
        free(inst->name);
        free(inst);
        return NULL;
    }
    log_message(inst, fmi2OK, "logAll", "instantiated (native C vehicle)");
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!registry_remove(inst)) return; /* NULL, never created here, or freed already */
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
    if (inst->d.phase != PHASE_INSTANTIATED)
        return error(inst, "fmi2SetupExperiment is allowed only after fmi2Instantiate");
    if (!isfinite(startTime)) return error(inst, "startTime must be finite, got %g s", startTime);
    inst->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (inst->d.phase != PHASE_INSTANTIATED)
        return error(inst, "fmi2EnterInitializationMode is allowed only after fmi2Instantiate");
    inst->d.phase = PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fmi2Status status;
    CHECK_INSTANCE(c);
    if (inst->d.phase != PHASE_INIT)
        return error(inst, "fmi2ExitInitializationMode is allowed only in initialization mode");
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

/* ---- values ------------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return error(inst, "fmi2GetReal: vr and value must not be NULL");
    if (inst->d.stale) {
        fmi2Status status;
        inst->d.stale = 0;
        status = start(inst);
        if (status != fmi2OK) return status;
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= TB_N_REALS)
            return error(inst, "value reference %u does not exist (0..%d)", (unsigned)vr[i],
                         TB_N_REALS - 1);
        value[i] = inst->d.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return error(inst, "fmi2SetReal: vr and value must not be NULL");
    for (i = 0; i < nvr; i++) { /* check everything first: a refused call changes nothing */
        fmi2ValueReference r = vr[i];
        if (r >= TB_N_REALS)
            return error(inst, "value reference %u does not exist (0..%d)", (unsigned)r,
                         TB_N_REALS - 1);
        if (TB_REAL_KIND[r] == KIND_OUTPUT)
            return error(inst, "%s is an output and cannot be set", TB_REAL_NAMES[r]);
        if (TB_REAL_KIND[r] == KIND_PARAMETER && inst->d.initialized)
            return error(inst, "%s is a fixed parameter and cannot be set after initialization",
                         TB_REAL_NAMES[r]);
        if (!isfinite(value[i]))
            return error(inst, "%s must be finite, got %g", TB_REAL_NAMES[r], value[i]);
    }
    for (i = 0; i < nvr; i++) inst->d.r[vr[i]] = value[i];
    if (!inst->d.initialized) inst->d.stale = 1;
    return fmi2OK;
}

static fmi2Status no_such_type(Instance *inst, const char *call, size_t nvr,
                               const fmi2ValueReference vr[]) {
    if (nvr == 0) return fmi2OK;
    return error(inst, "%s: value reference %u does not exist (the FMU has Real variables only)",
                 call, vr ? (unsigned)vr[0] : 0u);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "fmi2GetInteger", nvr, vr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "fmi2GetBoolean", nvr, vr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "fmi2GetString", nvr, vr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "fmi2SetInteger", nvr, vr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "fmi2SetBoolean", nvr, vr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)value;
    return no_such_type(inst, "fmi2SetString", nvr, vr);
}

/* ---- state -------------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    InstanceData *copy;
    CHECK_INSTANCE(c);
    if (!FMUstate) return error(inst, "fmi2GetFMUstate: FMUstate must not be NULL");
    copy = (InstanceData *)(*FMUstate ? *FMUstate : malloc(sizeof(InstanceData)));
    if (!copy) return error(inst, "fmi2GetFMUstate: out of memory");
    memcpy(copy, &inst->d, sizeof(InstanceData));
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK_INSTANCE(c);
    if (!FMUstate) return error(inst, "fmi2SetFMUstate: FMUstate must not be NULL");
    memcpy(&inst->d, FMUstate, sizeof(InstanceData));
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
    (void)FMUstate;
    if (!size) return error(inst, "fmi2SerializedFMUstateSize: size must not be NULL");
    *size = 2 * sizeof(unsigned long long) + sizeof(InstanceData);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    unsigned long long header[2] = {STATE_MAGIC, sizeof(InstanceData)};
    CHECK_INSTANCE(c);
    if (!FMUstate || !serializedState) return error(inst, "fmi2SerializeFMUstate: NULL argument");
    if (size < sizeof(header) + sizeof(InstanceData))
        return error(inst, "fmi2SerializeFMUstate: size %lu is too small (need %lu)",
                     (unsigned long)size, (unsigned long)(sizeof(header) + sizeof(InstanceData)));
    memcpy(serializedState, header, sizeof(header));
    memcpy(serializedState + sizeof(header), FMUstate, sizeof(InstanceData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    unsigned long long header[2];
    InstanceData *copy;
    CHECK_INSTANCE(c);
    if (!serializedState || !FMUstate)
        return error(inst, "fmi2DeSerializeFMUstate: NULL argument");
    if (size != sizeof(header) + sizeof(InstanceData))
        return error(inst, "fmi2DeSerializeFMUstate: size %lu is not a state of this FMU",
                     (unsigned long)size);
    memcpy(header, serializedState, sizeof(header));
    if (header[0] != STATE_MAGIC || header[1] != sizeof(InstanceData))
        return error(inst, "fmi2DeSerializeFMUstate: the bytes are not a state of this FMU");
    copy = (InstanceData *)(*FMUstate ? *FMUstate : malloc(sizeof(InstanceData)));
    if (!copy) return error(inst, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState + sizeof(header), sizeof(InstanceData));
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
        return error(inst, "communicationStepSize %g s needs more than 10^6 Hertz sub-steps", h);
    n_sub = n_real > 1.0 ? (int)n_real : 1;
    hs = h / n_sub;
    if (fabs(hs - m->h) > H_REL_TOL * m->h) {
        if (hertz_set_step_size(m, hs, text, sizeof(text))) return error(inst, "%s", text);
        log_message(inst, fmi2OK, "logAll", "Newmark constants rebuilt for h = %g s "
                    "(%d sub-steps)", hs, n_sub);
    }
    gather(d, IN_U, end, TB_N_WHEELSET);
    gather(d, IN_V, end + TB_N_WHEELSET, TB_N_WHEELSET);
    gather(d, IN_A, end + 2 * TB_N_WHEELSET, TB_N_WHEELSET);
    if (n_sub == 1) {
        if (hertz_step(m, end, end + 12, end + 24, text, sizeof(text)))
            return error(inst, "%s", text);
        return fmi2OK;
    }
    memcpy(start, m->u, sizeof(m->u));
    memcpy(start + 12, m->ud, sizeof(m->ud));
    memcpy(start + 24, m->udd, sizeof(m->udd));
    for (i = 1; i <= n_sub; i++) {
        double w = (double)i / n_sub;
        for (j = 0; j < 3 * TB_N_WHEELSET; j++) mid[j] = (1.0 - w) * start[j] + w * end[j];
        if (hertz_step(m, mid, mid + 12, mid + 24, text, sizeof(text)))
            return error(inst, "%s", text);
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
        return error(inst, "fmi2DoStep is allowed only after fmi2ExitInitializationMode");
    if (!(isfinite(h) && h > 0.0))
        return error(inst, "communicationStepSize must be positive and finite, got %g s", h);
    if (!isfinite(currentCommunicationPoint))
        return error(inst, "currentCommunicationPoint must be finite, got %g s",
                     currentCommunicationPoint);
    if (!(fabs(currentCommunicationPoint - d->time) <= TIME_REL_TOL * fmax(1.0, fabs(d->time))))
        return error(inst, "currentCommunicationPoint %.17g s is not the FMU's time %.17g s "
                     "(FMI 2.0 4.2.2: it must equal the end of the previous step)",
                     currentCommunicationPoint, d->time);
    if (d->hertz_on) {
        fmi2Status status = hertz_do_step(inst, h);
        if (status != fmi2OK) return status;
    } else {
        if (fabs(h - d->model.h) > H_REL_TOL * d->model.h) {
            char text[400];
            if (vehicle_set_step_size(&d->model, h, text, sizeof(text)))
                return error(inst, "%s", text);
            log_message(inst, fmi2OK, "logAll", "Newmark constants rebuilt for h = %g s", h);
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
