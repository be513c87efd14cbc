/*
 * alloc_hooks.c - counting allocator for the allocation checks (see alloc_hooks.h; glibc only).
 *
 * glibc exports its allocator as __libc_malloc & co.; defining malloc & co. in the executable takes
 * precedence over libc's for every shared object of the process (ELF symbol interposition), so
 * allocations inside HPIPM and BLASFEO are counted too. Hand-written because nothing at hand counts
 * calls from inside the program: glibc's mallinfo2() sees bytes in use, not an allocation freed again
 * within the step, and valgrind/heaptrack run around the program, not under qemu-user's ECU binaries.
 */
#include "alloc_hooks.h"

#include <errno.h>
#include <stdlib.h>

extern void *__libc_malloc(size_t size);
extern void *__libc_calloc(size_t n, size_t size);
extern void *__libc_realloc(void *p, size_t size);
extern void *__libc_memalign(size_t alignment, size_t size);
extern void __libc_free(void *p);

/* the C library's own declarations are behind feature macros this C99 build does not set */
int posix_memalign(void **p, size_t alignment, size_t size);
void *aligned_alloc(size_t alignment, size_t size);
void *memalign(size_t alignment, size_t size);

static wmpc_alloc_stats counts;

static void count(size_t bytes) {
    counts.n_alloc++;
    counts.bytes += bytes;
}

void *malloc(size_t size) {
    count(size);
    return __libc_malloc(size);
}

void *calloc(size_t n, size_t size) {
    count(n * size);
    return __libc_calloc(n, size);
}

void *realloc(void *p, size_t size) {
    count(size);
    return __libc_realloc(p, size);
}

void free(void *p) {
    if (p) counts.n_free++;
    __libc_free(p);
}

void *memalign(size_t alignment, size_t size) {
    count(size);
    return __libc_memalign(alignment, size);
}

void *aligned_alloc(size_t alignment, size_t size) {
    count(size);
    return __libc_memalign(alignment, size);
}

int posix_memalign(void **p, size_t alignment, size_t size) {
    if (alignment < sizeof(void *) || (alignment & (alignment - 1)) != 0) return EINVAL;
    count(size);
    *p = __libc_memalign(alignment, size);
    return *p ? 0 : ENOMEM;
}

wmpc_alloc_stats wmpc_alloc_snapshot(void) { return counts; }

wmpc_alloc_stats wmpc_alloc_diff(wmpc_alloc_stats a, wmpc_alloc_stats b) {
    wmpc_alloc_stats d;
    d.n_alloc = b.n_alloc - a.n_alloc;
    d.n_free = b.n_free - a.n_free;
    d.bytes = b.bytes - a.bytes;
    return d;
}
