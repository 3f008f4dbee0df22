/*
 * The FMI 2.0 plumbing both native FMUs share (tb_fmi2.h says what each function does). The
 * messages are those the pythonfmu FMUs give for the same misuse (fmus/slave_support.py), so a
 * test can ask any of the four builds the same question.
 */
#include "tb_fmi2.h"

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

#define PATH_BYTES 4096

/* ---- live instances ------------------------------------------------------------------------- */

#ifdef _WIN32
static SRWLOCK live_lock = SRWLOCK_INIT;
#define LOCK() AcquireSRWLockExclusive(&live_lock)
#define UNLOCK() ReleaseSRWLockExclusive(&live_lock)
#else
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
#define LOCK() pthread_mutex_lock(&live_lock)
#define UNLOCK() pthread_mutex_unlock(&live_lock)
#endif

typedef struct {
    const void **items;
    size_t used, size;
} LiveSet;

static LiveSet live[2];

int tb_live_add(int set, const void *p) {
    LiveSet *s = &live[set];
    int ok = 0;
    LOCK();
    if (s->used == s->size) {
        size_t size = s->size ? 2 * s->size : 16;
        const void **grown = (const void **)realloc((void *)s->items, size * sizeof(*grown));
        if (grown) {
            s->items = grown;
            s->size = size;
        }
    }
    if (s->used < s->size) {
        s->items[s->used++] = p;
        ok = 1;
    }
    UNLOCK();
    return ok;
}

int tb_live_find(int set, const void *p, int remove) {
    LiveSet *s = &live[set];
    size_t i;
    int found = 0;
    if (!p) return 0;
    LOCK();
    for (i = 0; i < s->used; i++) {
        if (s->items[i] == p) {
            if (remove) s->items[i] = s->items[--s->used];
            found = 1;
            break;
        }
    }
    UNLOCK();
    return found;
}

/* ---- logging and status --------------------------------------------------------------------- */

void tb_log(TbHost *host, fmi2Status status, const char *category, const char *fmt, ...) {
    va_list ap;
    if (!host || !host->cb.logger) return;
    if (status == fmi2OK && !host->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(host->message, sizeof(host->message), fmt, ap);
    va_end(ap);
    host->cb.logger(host->cb.componentEnvironment, host->name ? host->name : "", status, category,
                    host->message);
}

fmi2Status tb_error(TbHost *host, const char *fmt, ...) {
    char text[sizeof(host->message)];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof(text), fmt, ap);
    va_end(ap);
    tb_log(host, fmi2Error, "logStatusError", "%s", text);
    return fmi2Error;
}

/* ---- instances ------------------------------------------------------------------------------ */

void *tb_instance_new(size_t size, fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                      const char *guid, const fmi2CallbackFunctions *functions,
                      fmi2Boolean loggingOn) {
    TbHost *host;
    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                          fmi2Error, "logStatusError", "this FMU supports co-simulation only "
                          "(fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, guid) != 0) {
        char text[256];
        snprintf(text, sizeof(text), "fmuGUID does not match the GUID of this binary (%s)", guid);
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                          fmi2Error, "logStatusError", text);
        return NULL;
    }
    host = (TbHost *)calloc(1, size);
    if (!host) return NULL;
    host->cb = *functions;
    host->logging_on = loggingOn ? 1 : 0;
    if (instanceName) {
        host->name = (char *)malloc(strlen(instanceName) + 1);
        if (!host->name) {
            free(host);
            return NULL;
        }
        strcpy(host->name, instanceName);
    }
    return host;
}

int tb_instance_start_values(TbHost *host, const char *location, const TbTable *table,
                             double *start) {
    char path[PATH_BYTES], text[PATH_BYTES + 256];
    int found = tb_read_start_values(location, table->n, table->names, table->kind, start, path,
                                     sizeof(path), text, sizeof(text));
    if (found == TB_START_VALUES_ERROR) {
        tb_error(host, "%s", text);
        return -1;
    }
    if (found == TB_START_VALUES_NOT_LOCAL)
        tb_log(host, fmi2Warning, "logStatusWarning", "%s", text);
    if (found == TB_START_VALUES_APPLIED) {
        tb_log(host, fmi2OK, "logAll", "parameter start values read from %s", path);
        return 1;
    }
    return 0;
}

void *tb_instance_open(void *instance, const char *what) {
    if (!tb_live_add(TB_LIVE_FMI2, instance)) {
        tb_instance_free(instance);
        return NULL;
    }
    tb_log((TbHost *)instance, fmi2OK, "logAll", "instantiated (%s)", what);
    return instance;
}

void tb_instance_free(void *instance) {
    TbHost *host = (TbHost *)instance;
    if (!host) return;
    free(host->name);
    free(host);
}

/* ---- values --------------------------------------------------------------------------------- */

int tb_refused_get(TbHost *host, const TbTable *table, const char *call,
                   const fmi2ValueReference vr[], size_t nvr, const void *value, int integer) {
    size_t i;
    if (!vr || !value) {
        tb_error(host, "%s: vr and value must not be NULL", call);
        return 1;
    }
    if (integer && !table->integer) {
        tb_error(host, "%s: value reference %u does not exist (the FMU has Real variables only)",
                 call, (unsigned)vr[0]);
        return 1;
    }
    for (i = 0; i < nvr; i++) {
        int is_integer;
        if (vr[i] >= (fmi2ValueReference)table->n) {
            tb_error(host, "value reference %u does not exist (0..%d)", (unsigned)vr[i],
                     table->n - 1);
            return 1;
        }
        is_integer = table->integer ? table->integer[vr[i]] : 0;
        if (is_integer != integer) {
            tb_error(host, "%s is %s %s variable, not %s (value reference %u)",
                     table->names[vr[i]], integer ? "a" : "an", integer ? "Real" : "Integer",
                     integer ? "Integer" : "Real", (unsigned)vr[i]);
            return 1;
        }
    }
    return 0;
}

int tb_refused_set(TbHost *host, const TbTable *table, const char *call,
                   const fmi2ValueReference vr[], size_t nvr, const void *value, int integer,
                   int parameters) {
    size_t i;
    if (tb_refused_get(host, table, call, vr, nvr, value, integer)) return 1;
    for (i = 0; i < nvr; i++)
        if (table->kind[vr[i]] == TB_KIND_OUTPUT) {
            tb_error(host, "%s is an output and cannot be set", table->names[vr[i]]);
            return 1;
        }
    if (!parameters)
        for (i = 0; i < nvr; i++)
            if (table->kind[vr[i]] == TB_KIND_PARAMETER) {
                tb_error(host, "%s is a fixed parameter and cannot be set after initialization",
                         table->names[vr[i]]);
                return 1;
            }
    if (!integer)
        for (i = 0; i < nvr; i++)
            if (!isfinite(((const double *)value)[i])) {
                tb_error(host, "%s must be finite, got %g", table->names[vr[i]],
                         ((const double *)value)[i]);
                return 1;
            }
    return 0;
}

int tb_refused_step(TbHost *host, double t, double h, double time) {
    if (!(isfinite(h) && h > 0.0)) {
        tb_error(host, "communicationStepSize must be positive and finite, got %g s", h);
        return 1;
    }
    if (!isfinite(t)) {
        tb_error(host, "currentCommunicationPoint must be finite, got %g s", t);
        return 1;
    }
    if (!(fabs(t - time) <= TB_TIME_REL_TOL * fmax(1.0, fabs(time)))) {
        tb_error(host, "currentCommunicationPoint %.17g s is not the FMU's time %.17g s "
                 "(FMI 2.0 4.2.2: it must equal the end of the previous step)", t, time);
        return 1;
    }
    return 0;
}

/* ---- serialized states ---------------------------------------------------------------------- */

size_t tb_state_serialized_size(size_t payload) { return TB_STATE_HEADER + payload; }

fmi2Status tb_state_serialize(TbHost *host, unsigned long long magic, const void *payload,
                              size_t payload_size, fmi2Byte out[], size_t size) {
    unsigned long long header[2];
    header[0] = magic;
    header[1] = payload_size;
    if (size < TB_STATE_HEADER + payload_size)
        return tb_error(host, "fmi2SerializeFMUstate: size %lu is too small (need %lu)",
                        (unsigned long)size, (unsigned long)(TB_STATE_HEADER + payload_size));
    memcpy(out, header, sizeof(header));
    memcpy(out + TB_STATE_HEADER, payload, payload_size);
    return fmi2OK;
}

size_t tb_state_payload(TbHost *host, unsigned long long magic, const fmi2Byte in[], size_t size,
                        size_t least) {
    unsigned long long header[2];
    if (size < TB_STATE_HEADER + least) {
        tb_error(host, "fmi2DeSerializeFMUstate: size %lu is not a state of this FMU",
                 (unsigned long)size);
        return 0;
    }
    memcpy(header, in, sizeof(header));
    if (header[0] != magic || header[1] != size - TB_STATE_HEADER) {
        tb_error(host, "fmi2DeSerializeFMUstate: the bytes are not a state of this FMU");
        return 0;
    }
    return (size_t)header[1];
}
