/*
 * alloc_hooks.h - counts every heap allocation of the process (glibc targets; `make check`).
 *
 * Linking alloc_hooks.c into a program replaces malloc, calloc, realloc, free, posix_memalign,
 * aligned_alloc and memalign for the whole process - the controller, HPIPM, BLASFEO and the C library
 * itself - with counting wrappers around glibc's own allocator. Take a snapshot before and after a call
 * to see what it allocated. Not for the car: a test harness for the allocation contract of
 * wmpc_controller.h (the step allocates nothing) and for sizing the memory the controller needs.
 */
#ifndef WMPC_ALLOC_HOOKS_H
#define WMPC_ALLOC_HOOKS_H

#include <stddef.h>

typedef struct {
    long n_alloc; /* malloc/calloc/realloc/posix_memalign/aligned_alloc/memalign calls */
    long n_free;  /* free calls with a non-NULL pointer */
    size_t bytes; /* bytes requested by those allocations */
} wmpc_alloc_stats;

/* The counts since the program started. */
wmpc_alloc_stats wmpc_alloc_snapshot(void);
/* b - a, field by field. */
wmpc_alloc_stats wmpc_alloc_diff(wmpc_alloc_stats a, wmpc_alloc_stats b);

#endif
