/*
 * fmu_alloc_count.c - LD_PRELOAD allocator for the vECU allocation test (glibc): counts the malloc-family
 * calls made from code inside the FMU binary or the solver libraries it links (the caller's object, by
 * dladdr on the return address), so the Python and fmpy around it do not count.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stddef.h>
#include <string.h>

extern void *__libc_malloc(size_t size);
extern void *__libc_calloc(size_t n, size_t size);
extern void *__libc_realloc(void *p, size_t size);
extern void __libc_free(void *p);

static long counted;
static int busy;

long fmu_alloc_count(void) { return counted; }

static void check(void *caller) {
    if (busy) return;
    busy = 1;
    Dl_info info;
    if (dladdr(caller, &info) && info.dli_fname &&
        (strstr(info.dli_fname, "WmpcController") || strstr(info.dli_fname, "VehiclePlantCan") ||
         strstr(info.dli_fname, "libhpipm") || strstr(info.dli_fname, "libblasfeo")))
        counted++;
    busy = 0;
}

void *malloc(size_t size) {
    check(__builtin_return_address(0));
    return __libc_malloc(size);
}

void *calloc(size_t n, size_t size) {
    check(__builtin_return_address(0));
    return __libc_calloc(n, size);
}

void *realloc(void *p, size_t size) {
    check(__builtin_return_address(0));
    return __libc_realloc(p, size);
}

void free(void *p) { __libc_free(p); }
