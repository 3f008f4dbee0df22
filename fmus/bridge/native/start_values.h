/*
 * Parameter start values from <fmuResourceLocation>/start_values.json: the copies that
 * `trainbridge export-ssp` writes carry the study's parameters there, for hosts that set no start
 * values. No FMI types here; fmi2.c and fmi3.c log what it returns.
 */
#ifndef TB_START_VALUES_H
#define TB_START_VALUES_H

#include <stddef.h>

#define START_VALUES_FILE "start_values.json"

enum {
    TB_START_VALUES_NONE = 0,      /* no location, or no file there: the defaults apply */
    TB_START_VALUES_APPLIED = 1,   /* the file was read and applied to start[] */
    TB_START_VALUES_NOT_LOCAL = 2, /* the location is no local file URI (a warning in msg) */
    TB_START_VALUES_ERROR = -1     /* malformed location or file: the reason in msg */
};

/* Read the file and apply it to start[] (n_vars values, indexed by value reference) where
   is_parameter[] is set; `path` receives the file's path. One of the codes above. */
int tb_read_start_values(const char *location, int n_vars, const char *const names[],
                         const unsigned char is_parameter[], double *start, char *path,
                         size_t path_size, char *msg, size_t size);

#endif
