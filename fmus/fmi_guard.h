/*
 * The part of the FMI guard that does not depend on the FMI version (included by fmi2_guard.c and
 * fmi3_guard.c, one translation unit each; everything here is static).
 *
 * The guard is the FMU's binary <model>.so. It loads pythonfmu's (or pythonfmu3's) binary, renamed
 * <model>_pythonfmu.so in the same folder, forwards the FMI functions to it and adds what that
 * binary lacks:
 *
 *   - libpython found at run time (ensure_libpython): a Python host already has it; else the
 *     documented search $TRAINBRIDGE_LIBPYTHON, the soname through the dynamic loader, then
 *     <prefix>/lib/<soname> of each pythonX.Y / python3 found on $PATH. Nothing of the build
 *     machine is baked in except the Python version (the soname).
 *   - the exit handler (ensure_backend) that releases pythonfmu's interpreter state before
 *     pythonfmu's own static destructors run. pythonfmu 0.7 and pythonfmu3 0.3 keep it in a static
 *     std::shared_ptr and also reset that pointer from an ELF destructor (onLibraryUnload ->
 *     finalizePythonInterpreter). When the host exits with the library still loaded, exit() first
 *     runs the shared_ptr's static destructor and then the ELF destructor, which resets the
 *     destroyed pointer again: a read of freed memory and, in some exits, heap corruption
 *     ("corrupted double-linked list", exit code 134). An atexit handler registered after
 *     pythonfmu's binary is loaded runs before its static destructors (exit handlers run last-in
 *     first-out) and calls finalizePythonInterpreter while the pointer is alive; the later resets
 *     then find it empty.
 *   - a registry of live instances, so that a call on a freed (or never created) instance, or a
 *     second free, returns an error instead of touching freed memory;
 *   - the resource location in every form FMI allows (file:///abs, file:/abs,
 *     file://localhost/abs, a plain path, percent-encoded), checked to be this FMU's resources
 *     folder before pythonfmu reads it (pythonfmu handles file:/// only and crashes without it);
 *   - the GUID (instantiation token) compared with the FMU's own;
 *   - an envelope around serialized FMU states (magic, length, checksum), so bytes that are not a
 *     state of this FMU are refused with an error before Python parses them (a Python exception in
 *     pythonfmu's deserialization releases the instance: the next call would crash);
 *   - the recoverable errors of the slave (Python FmiInputError) reported as Error, not Fatal, with
 *     the slave's own message instead of pythonfmu's "Fatal py exception encountered" wrapper.
 */
#ifndef TB_FMI_GUARD_H
#define TB_FMI_GUARD_H

#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#ifndef TB_LIBPYTHON_SONAME
#define TB_LIBPYTHON_SONAME ""
#endif
#ifndef TB_PYTHON_VERSION
#define TB_PYTHON_VERSION "3"
#endif
#ifndef TB_GUID
#define TB_GUID ""
#endif

#define EXPORT __attribute__((visibility("default")))
/* The marker of a recoverable error in pythonfmu's message: the repr of the Python exception. */
#define RECOVERABLE_MARKER "FmiInputError("

/* ---- libpython -------------------------------------------------------------------------------- */

static int try_libpython(const char *path, char *tried, size_t size)
{
    if (path == NULL || path[0] == '\0')
        return -1;
    if (dlopen(path, RTLD_NOW | RTLD_GLOBAL) != NULL)
        return 0;
    strncat(tried, path, size - strlen(tried) - 1);
    strncat(tried, "; ", size - strlen(tried) - 1);
    return -1;
}

/* <prefix>/lib/<soname> for the first executable `name` on $PATH (prefix = its folder's parent). */
static int try_path_python(const char *name, char *tried, size_t size)
{
    const char *path = getenv("PATH");
    char dir[PATH_MAX], exe[PATH_MAX + 64], real[PATH_MAX], lib[PATH_MAX + 64];
    while (path != NULL && *path != '\0') {
        const char *end = strchr(path, ':');
        size_t n = end != NULL ? (size_t)(end - path) : strlen(path);
        if (n > 0 && n < sizeof dir) {
            memcpy(dir, path, n);
            dir[n] = '\0';
            snprintf(exe, sizeof exe, "%s/%s", dir, name);
            if (access(exe, X_OK) == 0 && realpath(exe, real) != NULL) {
                char *slash = strrchr(real, '/');
                if (slash != NULL) {
                    *slash = '\0';
                    slash = strrchr(real, '/');
                    if (slash != NULL) {
                        *slash = '\0';
                        snprintf(lib, sizeof lib, "%s/lib/%s", real, TB_LIBPYTHON_SONAME);
                        if (access(lib, R_OK) == 0)
                            return try_libpython(lib, tried, size);
                    }
                }
            }
        }
        path = end != NULL ? end + 1 : NULL;
    }
    return -1;
}

/* Load libpython into the global namespace unless the host already has one; 0 on success. */
static int ensure_libpython(char *tried, size_t size)
{
    tried[0] = '\0';
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL)
        return 0;
    if (try_libpython(getenv("TRAINBRIDGE_LIBPYTHON"), tried, size) == 0)
        return 0;
    if (try_libpython(TB_LIBPYTHON_SONAME, tried, size) == 0)
        return 0;
    if (TB_LIBPYTHON_SONAME[0] != '\0') {
        if (try_path_python("python" TB_PYTHON_VERSION, tried, size) == 0)
            return 0;
        if (try_path_python("python3", tried, size) == 0)
            return 0;
        strncat(tried, "<prefix>/lib/" TB_LIBPYTHON_SONAME " of python" TB_PYTHON_VERSION
                " and python3 on PATH", size - strlen(tried) - 1);
    }
    return -1;
}

#define LIBPYTHON_HELP                                                                           \
    "this FMU runs Python " TB_PYTHON_VERSION " through pythonfmu, and the host process has no "  \
    "libpython (tried: %s). Set TRAINBRIDGE_LIBPYTHON=<path to libpython" TB_PYTHON_VERSION       \
    ".so>, put python" TB_PYTHON_VERSION " on PATH, or start the host with LD_PRELOAD=<path to "  \
    "libpython>; the Python's site-packages with NumPy must be on PYTHONPATH."

/* ---- pythonfmu's binary ----------------------------------------------------------------------- */

static void *backend;
/* pythonfmu's finalizePythonInterpreter: resets its static interpreter state. */
static void (*p_finalize)(void);

static void release_interpreter_state(void)
{
    if (p_finalize != NULL)
        p_finalize();
}

/* Load pythonfmu's binary from this library's folder and resolve `count` functions `names` into
 * `slots`; 0 on success, else a message in err. */
static int ensure_backend(const char *const names[], void **slots[], size_t count, char *err,
                          size_t size)
{
    Dl_info info;
    char path[4096];
    size_t n, i;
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
    void *handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (handle == NULL) {
        snprintf(err, size, "cannot load %s: %s", path, dlerror());
        return -1;
    }
    for (i = 0; i < count; ++i) {
        *slots[i] = dlsym(handle, names[i]);
        if (*slots[i] == NULL) {
            snprintf(err, size, "%s lacks %s", path, names[i]);
            return -1;
        }
    }
    p_finalize = (void (*)(void))dlsym(handle, "finalizePythonInterpreter");
    if (p_finalize != NULL)
        atexit(release_interpreter_state);
    backend = handle;
    return 0;
}

/* ---- live instances --------------------------------------------------------------------------- */

static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
static void **registry;
static size_t registry_used, registry_size;

static int registry_add(void *p)
{
    int ok = 0;
    pthread_mutex_lock(&registry_lock);
    if (registry_used == registry_size) {
        size_t size = registry_size ? 2 * registry_size : 16;
        void **grown = (void **)realloc(registry, size * sizeof *grown);
        if (grown != NULL) {
            registry = grown;
            registry_size = size;
        }
    }
    if (registry_used < registry_size) {
        registry[registry_used++] = p;
        ok = 1;
    }
    pthread_mutex_unlock(&registry_lock);
    return ok;
}

static int registry_has(const void *p)
{
    size_t i;
    int found = 0;
    if (p == NULL)
        return 0;
    pthread_mutex_lock(&registry_lock);
    for (i = 0; i < registry_used && !found; ++i)
        found = registry[i] == p;
    pthread_mutex_unlock(&registry_lock);
    return found;
}

/* Remove p; 1 if it was registered. */
static int registry_remove(const void *p)
{
    size_t i;
    int found = 0;
    pthread_mutex_lock(&registry_lock);
    for (i = 0; i < registry_used; ++i) {
        if (registry[i] == p) {
            registry[i] = registry[--registry_used];
            found = 1;
            break;
        }
    }
    pthread_mutex_unlock(&registry_lock);
    return found;
}

/* ---- resources ---------------------------------------------------------------------------------- */

static int hex_value(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* The resources folder named by `location` (FMI 2.0: a file URI, file:///abs, file:/abs or
 * file://localhost/abs, percent-encoded; FMI 3.0: a path), checked to hold pythonfmu's
 * slavemodule.txt, as "file://" + absolute path (the one form pythonfmu understands) in `out`.
 * 0 on success, else a message in `err`. */
static int resources_uri(const char *location, char *out, size_t out_size, char *err, size_t size)
{
    char path[PATH_MAX];
    const char *p = location;
    size_t i = 0;
    struct stat st;
    if (location == NULL || location[0] == '\0') {
        snprintf(err, size, "no resource location was given (the FMU needs its resources folder)");
        return -1;
    }
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0)
                p += 9;
            else if (*p != '/') {
                snprintf(err, size, "resource location %s names a remote host: only local files "
                         "(file:///path, file:/path, file://localhost/path) are supported", location);
                return -1;
            }
        }
        for (; *p != '\0' && i + 1 < sizeof path; ++p) {
            if (*p == '%' && hex_value(p[1]) >= 0 && hex_value(p[2]) >= 0) {
                path[i++] = (char)(16 * hex_value(p[1]) + hex_value(p[2]));
                p += 2;
            } else {
                path[i++] = *p;
            }
        }
        path[i] = '\0';
    } else if (strstr(p, "://") != NULL) {
        snprintf(err, size, "resource location %s is not a file URI or a path", location);
        return -1;
    } else {
        snprintf(path, sizeof path, "%s", p);
    }
    i = strlen(path);
    while (i > 1 && path[i - 1] == '/')
        path[--i] = '\0';
    if (path[0] != '/') {
        snprintf(err, size, "resource location %s is not an absolute path", location);
        return -1;
    }
    if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode)) {
        snprintf(err, size, "the resources folder %s (from %s) does not exist", path, location);
        return -1;
    }
    {
        char marker[PATH_MAX + 32];
        snprintf(marker, sizeof marker, "%s/slavemodule.txt", path);
        if (access(marker, R_OK) != 0) {
            snprintf(err, size, "%s is not this FMU's resources folder (it has no slavemodule.txt)",
                     path);
            return -1;
        }
    }
    if (strchr(path, '%') != NULL) {
        snprintf(err, size, "the resources path %s contains '%%', which pythonfmu cannot read", path);
        return -1;
    }
    snprintf(out, out_size, "file://%s", path);
    return 0;
}

static int guid_matches(const char *guid, char *err, size_t size, const char *what)
{
    if (TB_GUID[0] == '\0')
        return 1;
    if (guid != NULL && strcmp(guid, TB_GUID) == 0)
        return 1;
    snprintf(err, size, "%s %s is not this FMU's %s " TB_GUID " (the modelDescription.xml the host "
             "read belongs to another FMU or build)", what, guid != NULL ? guid : "(NULL)", what);
    return 0;
}

/* ---- serialized states ------------------------------------------------------------------------ */

#define ENVELOPE_MAGIC "TBSTATE1"
#define ENVELOPE_SIZE 24 /* magic (8), payload length (8), FNV-1a 64 of the payload (8) */

static uint64_t fnv1a(const char *bytes, size_t size)
{
    uint64_t h = 1469598103934665603ULL;
    size_t i;
    for (i = 0; i < size; ++i) {
        h ^= (unsigned char)bytes[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static void put_u64(char *out, uint64_t v)
{
    int i;
    for (i = 0; i < 8; ++i)
        out[i] = (char)((v >> (8 * i)) & 0xff);
}

static uint64_t get_u64(const char *in)
{
    uint64_t v = 0;
    int i;
    for (i = 7; i >= 0; --i)
        v = (v << 8) | (unsigned char)in[i];
    return v;
}

static void envelope_write(char *out, const char *payload, size_t size)
{
    memcpy(out, ENVELOPE_MAGIC, 8);
    put_u64(out + 8, (uint64_t)size);
    put_u64(out + 16, fnv1a(payload, size));
}

/* 0 if `bytes` (size `size`) is an envelope written by envelope_write, else a message in err. */
static int envelope_check(const char *bytes, size_t size, char *err, size_t err_size)
{
    if (bytes == NULL) {
        snprintf(err, err_size, "serializedState is NULL");
        return -1;
    }
    if (size < ENVELOPE_SIZE || memcmp(bytes, ENVELOPE_MAGIC, 8) != 0
        || get_u64(bytes + 8) != size - ENVELOPE_SIZE
        || get_u64(bytes + 16) != fnv1a(bytes + ENVELOPE_SIZE, size - ENVELOPE_SIZE)) {
        snprintf(err, err_size, "size %zu is not a state of this FMU (not serialized by it, "
                 "truncated or altered)", size);
        return -1;
    }
    return 0;
}

/* ---- messages --------------------------------------------------------------------------------- */

/* The text of a Python exception's repr "FmiInputError('...')" found in `text`, unescaped, into
 * out; 1 if found. */
static int recoverable_text(const char *text, char *out, size_t size)
{
    const char *p = strstr(text, RECOVERABLE_MARKER);
    const char *end;
    char quote;
    size_t i = 0;
    if (p == NULL)
        return 0;
    p += strlen(RECOVERABLE_MARKER);
    quote = *p;
    if (quote != '\'' && quote != '"') {
        snprintf(out, size, "%s", p);
        return 1;
    }
    ++p;
    end = strrchr(p, quote);
    if (end == NULL)
        end = p + strlen(p);
    for (; p < end && i + 1 < size; ++p) {
        if (*p == '\\' && p + 1 < end) {
            ++p;
            out[i++] = *p == 'n' ? '\n' : *p;
        } else {
            out[i++] = *p;
        }
    }
    out[i] = '\0';
    return 1;
}

/* The text as printf format: '%' doubled, so printf-style hosts print it, and hosts that read the
 * format without its arguments (FMPy's ctypes callback) see the text, not "%s". */
__attribute__((unused)) static void escape_percent(const char *text, char *out, size_t size)
{
    size_t i = 0;
    for (; *text != '\0' && i + 2 < size; ++text) {
        if (*text == '%')
            out[i++] = '%';
        out[i++] = *text;
    }
    out[i] = '\0';
}

#endif
