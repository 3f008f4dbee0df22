/*
 * Parameter start values from <fmuResourceLocation>/start_values.json: the copies that
 * `trainbridge export-ssp` writes carry the study's parameters there, for hosts that set no start
 * values. No FMI types here: tb_fmi2.c logs what it returns. Shared by the native FMUs.
 */
#ifndef TB_START_VALUES_H
#define TB_START_VALUES_H

#include <stddef.h>

/* Functions one native FMU's files share and no other library sees (the FMI functions are the
   binary's only exports, also where the build does not pass -fvisibility=hidden). */
#if defined(__GNUC__) && !defined(_WIN32)
#define TB_INTERNAL __attribute__((visibility("hidden")))
#else
#define TB_INTERNAL
#endif

#define START_VALUES_FILE "start_values.json"

/* The kind of a variable in the generated variable tables (TB_VAR_KIND). */
enum { TB_KIND_PARAMETER = 0, TB_KIND_INPUT = 1, TB_KIND_OUTPUT = 2 };

enum {
    TB_START_VALUES_NONE = 0,      /* no location, or no file there: the defaults apply */
    TB_START_VALUES_APPLIED = 1,   /* the file was read and applied to start[] */
    TB_START_VALUES_NOT_LOCAL = 2, /* the location is no local file URI (a warning in msg) */
    TB_START_VALUES_ERROR = -1     /* malformed location or file: the reason in msg */
};

/* Read the file and apply it to start[] (n_vars values, indexed by value reference) where
   kind[] is TB_KIND_PARAMETER; `path` receives the file's path. One of the codes above. */
TB_INTERNAL int tb_read_start_values(const char *location, int n_vars,
                                     const char *const names[],
                                     const unsigned char kind[], double *start, char *path,
                                     size_t path_size, char *msg, size_t size);

#endif
