/*
 * fmu_platform.h: the platform layer of the C test hosts (fmu_host.c, state_driver.c and the
 * call-sequence host of tests/platforms; their FMI function table is fmi2_api.h): loading the
 * FMU's library and its functions, paths. dlopen/dlsym
 * on POSIX; LoadLibrary/GetProcAddress under _WIN32 (MinGW-w64, run on Windows or under Wine).
 * Define _XOPEN_SOURCE 700 before the first include (POSIX: realpath, strdup, strtok_r).
 */
#ifndef FMU_PLATFORM_H
#define FMU_PLATFORM_H

#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#define FMI2_PLATFORM "win64"
#define LIBRARY_SUFFIX ".dll"
typedef HMODULE Library;
static inline Library library_open(const char *path) {
    char native[4096]; /* LoadLibrary wants backslashes */
    snprintf(native, sizeof native, "%s", path);
    for (char *p = native; *p; p++)
        if (*p == '/') *p = '\\';
    return LoadLibraryA(native);
}
static inline void *library_symbol(Library lib, const char *name) {
    /* GetProcAddress returns a FARPROC; the caller converts it to the FMI function type. */
    FARPROC f = GetProcAddress(lib, name);
    void *p;
    memcpy(&p, &f, sizeof p);
    return p;
}
static inline void library_close(Library lib) { FreeLibrary(lib); }
static inline const char *library_error(void) {
    static char text[64];
    snprintf(text, sizeof text, "LoadLibrary error %lu", (unsigned long)GetLastError());
    return text;
}
static inline int absolute_path(const char *path, char *out, size_t size) {
    DWORD n = GetFullPathNameA(path, (DWORD)size, out, NULL);
    return n > 0 && n < size && GetFileAttributesA(out) != INVALID_FILE_ATTRIBUTES;
}
static inline char *tokenize(char *text, const char *sep, char **save) {
    return strtok_s(text, sep, save);
}
static inline char *duplicate(const char *text) { return _strdup(text); }
/* file:///C:/dir/resources: forward slashes, three slashes before the drive letter */
static inline void resource_uri(const char *dir, char *out, size_t size) {
    snprintf(out, size, "file:///%s/resources", dir);
    for (char *p = out; *p; p++)
        if (*p == '\\') *p = '/';
}
#else
#include <dlfcn.h>
#define FMI2_PLATFORM "linux64"
#define LIBRARY_SUFFIX ".so"
typedef void *Library;
static inline Library library_open(const char *path) {
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
}
/* Converting dlsym's data pointer to a function pointer is how dlsym is used (POSIX). */
static inline void *library_symbol(Library lib, const char *name) { return dlsym(lib, name); }
static inline void library_close(Library lib) { dlclose(lib); }
static inline const char *library_error(void) { return dlerror(); }
static inline int absolute_path(const char *path, char *out, size_t size) {
    return size >= PATH_MAX && realpath(path, out) != NULL;
}
static inline char *tokenize(char *text, const char *sep, char **save) {
    return strtok_r(text, sep, save);
}
static inline char *duplicate(const char *text) { return strdup(text); }
static inline void resource_uri(const char *dir, char *out, size_t size) {
    snprintf(out, size, "file://%s/resources", dir);
}
#endif

/* The whole file at `path` (malloc'd, one spare byte; the caller frees it), its length in
 * *size; NULL if it cannot be read. */
static inline unsigned char *read_bytes(const char *path, size_t *size) {
    FILE *f = fopen(path, "rb");
    unsigned char *data = NULL;
    long n;
    if (!f) return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (n = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0) {
        data = malloc((size_t)n + 1);
        if (data && fread(data, 1, (size_t)n, f) != (size_t)n) {
            free(data);
            data = NULL;
        }
        *size = (size_t)n;
    }
    fclose(f);
    return data;
}

#endif /* FMU_PLATFORM_H */
