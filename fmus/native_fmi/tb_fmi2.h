/*
 * The FMI 2.0 plumbing both native FMUs share (tb_fmi2.c): the live-instance registry, the host's
 * callbacks and the logging of statuses, fmi2Instantiate's checks, start_values.json, the checks
 * of every get, set and step. Each FMU's fmi2.c keeps what is its own (life cycle, model, state)
 * and includes tb_fmi2_calls.h for the FMI functions that are the same in both.
 *
 * An FMU's instance struct begins with a TbHost (so a pointer to the instance is one to its
 * host). Its variables are one table indexed by value reference (the generated vehicle_vars.h or
 * bridge_vars.h), described to these functions by a TbTable.
 */
#ifndef TB_FMI2_H
#define TB_FMI2_H

#include <stddef.h>

#include "fmi2FunctionTypes.h"
#include "start_values.h"

/* The registries of live instances: FMI 2.0 components, and FMI 3.0 instances in the FMI 3.0
   build (fmi3_over_fmi2.h; the same pointers, registered in both). */
enum { TB_LIVE_FMI2 = 0, TB_LIVE_FMI3 = 1 };

/* 1 if p was added to the registry `set` (0: out of memory). */
TB_INTERNAL int tb_live_add(int set, const void *p);
/* 1 if p is live in `set`; with `remove`, it is unregistered. NULL is never live. */
TB_INTERNAL int tb_live_find(int set, const void *p, int remove);

/* What an instance keeps of its host. */
typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    char message[1024];
} TbHost;

/* The variable table of an FMU: n values indexed by value reference. */
typedef struct {
    int n;
    const char *const *names;
    const unsigned char *kind;    /* TB_KIND_PARAMETER, TB_KIND_INPUT or TB_KIND_OUTPUT */
    const unsigned char *integer; /* 1 for an Integer variable; NULL: every variable is Real */
} TbTable;

/* Call the host's logger (an fmi2OK message only when the host turned logging on). */
TB_INTERNAL void tb_log(TbHost *host, fmi2Status status, const char *category, const char *fmt,
                        ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* Log fmt as an error; returns fmi2Error. */
TB_INTERNAL fmi2Status tb_error(TbHost *host, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* fmi2Instantiate's part that is the same in both FMUs: check the callbacks, the type and the
 * GUID (against `guid`, the binary's), allocate `size` zeroed bytes (a struct beginning with a
 * TbHost) and keep the callbacks and the name. NULL (logged where a logger exists) on failure. */
TB_INTERNAL void *tb_instance_new(size_t size, fmi2String instanceName, fmi2Type fmuType,
                                  fmi2String fmuGUID, const char *guid,
                                  const fmi2CallbackFunctions *functions, fmi2Boolean loggingOn);
/* Take parameter start values from <fmuResourceLocation>/start_values.json into start[] (the
 * table's size) when the file exists, logging what was done: 1 applied, 0 no file (or a location
 * that is no local file, with a warning), -1 the file cannot be used (an error logged). */
TB_INTERNAL int tb_instance_start_values(TbHost *host, const char *location, const TbTable *table,
                                         double *start);
/* Register the instance made by tb_instance_new as live (then `what` is logged), or free it
   and return NULL when that fails. */
TB_INTERNAL void *tb_instance_open(void *instance, const char *what);
/* Free what tb_instance_new allocated (the instance must be unregistered or never registered). */
TB_INTERNAL void tb_instance_free(void *instance);

/* 1 (an fmi2Error logged) unless vr[0..nvr) may be read: vr and value are not NULL, every
 * reference exists and is of the type (integer: 1 Integer, 0 Real; an Integer call on a table
 * without Integer variables is refused as such). `call` names the function. */
TB_INTERNAL int tb_refused_get(TbHost *host, const TbTable *table, const char *call,
                               const fmi2ValueReference vr[], size_t nvr, const void *value,
                               int integer);
/* 1 (an fmi2Error logged) unless vr[0..nvr) may be set to value[] now: tb_refused_get's checks,
 * no output, no parameter unless `parameters` is set, and (Real) every value finite. A refused
 * call changes nothing: the checks run before anything is written. */
TB_INTERNAL int tb_refused_set(TbHost *host, const TbTable *table, const char *call,
                               const fmi2ValueReference vr[], size_t nvr, const void *value,
                               int integer, int parameters);
/* 1 (an fmi2Error logged) unless a step from t of size h may start at the FMU's time `time`: h
 * positive and finite, t finite and equal to `time` within a relative TB_TIME_REL_TOL. */
TB_INTERNAL int tb_refused_step(TbHost *host, double t, double h, double time);
/* The relative tolerance of tb_refused_step, times max(1 s, |time|). */
#define TB_TIME_REL_TOL 1e-9

/* Serialized FMU states: a header (magic, payload size) and the payload. */
TB_INTERNAL size_t tb_state_serialized_size(size_t payload);
/* Write the header and `payload` (`payload_size` bytes) into out[size]; fmi2Error if too small. */
TB_INTERNAL fmi2Status tb_state_serialize(TbHost *host, unsigned long long magic,
                                          const void *payload, size_t payload_size,
                                          fmi2Byte out[], size_t size);
/* The payload size of the serialized bytes in[size] if they are at least `least` bytes of
 * payload behind a header with `magic` that gives their size, else 0 after logging an fmi2Error
 * ("size N is not a state of this FMU" when too short). The payload starts at in +
 * TB_STATE_HEADER; the caller checks it further. */
TB_INTERNAL size_t tb_state_payload(TbHost *host, unsigned long long magic, const fmi2Byte in[],
                                    size_t size, size_t least);
#define TB_STATE_HEADER (2 * sizeof(unsigned long long))

/* Declare `inst` (Type *) from the component c; return fmi2Error unless it is a live instance of
   this library (a freed or foreign one has no logger to tell). */
#define TB_CHECK_INSTANCE(Type, c) \
    Type *inst = (Type *)(c);      \
    if (!tb_live_find(TB_LIVE_FMI2, inst, 0)) return fmi2Error

#endif
