/*
 * Parameter start values from <fmuResourceLocation>/start_values.json (start_values.h).
 *
 * The rules of both native FMUs (fmus/vehicle/native/README.md, "Behaviour at the FMI
 * boundary"): the resource location is decoded as FMI 2.0 says (file:///path, file:/path,
 * file://localhost/path, percent-encoding); the file, at most 64 KiB, is one flat JSON object of
 * finite numbers naming parameters. Nothing is applied unless the whole file is valid.
 */
#include "start_values.h"

#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define START_VALUES_MAX_BYTES 65536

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
static int apply_start_values(const char *text, int n_vars, const char *const names[],
                              const unsigned char kind[], double *start, char *msg,
                              size_t size) {
    double *values = (double *)malloc(sizeof(double) * (size_t)n_vars);
    unsigned char *set = (unsigned char *)calloc((size_t)n_vars, 1);
    const char *p = skip_ws(text), *end;
    char name[128];
    int i, status = -1;
    if (!values || !set) {
        snprintf(msg, size, START_VALUES_FILE ": out of memory");
        goto done;
    }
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
                goto done;
            }
            p = skip_ws(end);
            for (i = 0; i < n_vars && strcmp(names[i], name) != 0; i++) continue;
            if (i == n_vars || kind[i] != TB_KIND_PARAMETER) {
                snprintf(msg, size, START_VALUES_FILE ": %s is not a parameter of this FMU", name);
                goto done;
            }
            if (!isfinite(value)) {
                snprintf(msg, size, START_VALUES_FILE ": %s must be finite, got %g", name, value);
                goto done;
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
    for (i = 0; i < n_vars; i++)
        if (set[i]) start[i] = values[i];
    status = 0;
    goto done;
syntax:
    snprintf(msg, size, START_VALUES_FILE ": not a flat JSON object of numbers (syntax error at "
             "byte %ld)", (long)(p - text));
done:
    free(values);
    free(set);
    return status;
}

int tb_read_start_values(const char *location, int n_vars, const char *const names[],
                         const unsigned char kind[], double *start, char *path,
                         size_t path_size, char *msg, size_t size) {
    char *data;
    size_t n;
    FILE *fh;
    int found;
    if (!location || !*location) return TB_START_VALUES_NONE;
    found = resource_path(location, START_VALUES_FILE, path, path_size, msg, size);
    if (found < 0) return TB_START_VALUES_ERROR;
    if (found > 0) {
        snprintf(msg, size, "fmuResourceLocation %s is not a local file URI: " START_VALUES_FILE
                 " is not read, the parameters start from the model description's defaults",
                 location);
        return TB_START_VALUES_NOT_LOCAL;
    }
    errno = 0;
    fh = fopen(path, "rb");
    if (!fh) {
#ifdef ENOENT
        if (errno == ENOENT) return TB_START_VALUES_NONE;
#endif
        snprintf(msg, size, "cannot open %s: %s", path, strerror(errno));
        return TB_START_VALUES_ERROR;
    }
    data = (char *)malloc(START_VALUES_MAX_BYTES + 1);
    if (!data) {
        fclose(fh);
        snprintf(msg, size, "out of memory reading %s", path);
        return TB_START_VALUES_ERROR;
    }
    n = fread(data, 1, START_VALUES_MAX_BYTES + 1, fh);
    if (ferror(fh) || n > START_VALUES_MAX_BYTES || memchr(data, '\0', n)) {
        int failed = ferror(fh);
        fclose(fh);
        free(data);
        if (failed) snprintf(msg, size, "cannot read %s", path);
        else if (n > START_VALUES_MAX_BYTES)
            snprintf(msg, size, "%s is larger than %d bytes", path, START_VALUES_MAX_BYTES);
        else snprintf(msg, size, "%s contains a NUL byte", path);
        return TB_START_VALUES_ERROR;
    }
    fclose(fh);
    data[n] = '\0';
    if (apply_start_values(data, n_vars, names, kind, start, msg, size)) {
        size_t used = strlen(msg);
        snprintf(msg + used, size - used, " (%s)", path);
        free(data);
        return TB_START_VALUES_ERROR;
    }
    free(data);
    return TB_START_VALUES_APPLIED;
}
