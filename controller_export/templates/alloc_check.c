/*
 * alloc_check.c - checks that the control period allocates nothing (`make check`, glibc only).
 *
 * The program defines malloc/calloc/realloc/free itself (forwarding to glibc's __libc_* entry points),
 * so every allocation of the process - the driver, HPIPM, BLASFEO - is counted. It creates a
 * controller, gives it a circular reference, runs steps with set switches, and fails if any allocation
 * happened between the first and the last step.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "wmpc_controller.h"

extern void *__libc_malloc(size_t size);
extern void *__libc_calloc(size_t n, size_t size);
extern void *__libc_realloc(void *p, size_t size);
extern void __libc_free(void *p);

static long n_alloc = 0;

void *malloc(size_t size) { n_alloc++; return __libc_malloc(size); }
void *calloc(size_t n, size_t size) { n_alloc++; return __libc_calloc(n, size); }
void *realloc(void *p, size_t size) { n_alloc++; return __libc_realloc(p, size); }
void free(void *p) { __libc_free(p); }

#define N_REF 629
#define N_STEPS 300

int main(void) {
    static double s[N_REF], x[N_REF], y[N_REF], psi[N_REF], v[N_REF];
    const double radius = 100.0, speed = 15.0, dt = 0.02;
    for (int i = 0; i < N_REF; i++) {
        double th = (double)i / N_REF * 6.283185307179586;
        s[i] = radius * th;
        x[i] = radius * cos(th);
        y[i] = radius * sin(th);
        psi[i] = th + 1.5707963267948966;
        v[i] = speed;
    }
    wmpc_controller *c = wmpc_controller_create();
    if (!c) return 2;
    if (wmpc_controller_set_reference(c, N_REF, s, x, y, psi, v, 6.283185307179586 * radius, 1) != WMPC_OK) return 1;
    long before = n_alloc;
    int worst = 0;
    for (int k = 0; k < N_STEPS; k++) {
        double th = speed * dt * k / radius, cmd[2];
        double x0[WMPC_NX] = {radius * cos(th), radius * sin(th), th + 1.5707963267948966, speed, 0.0,
                              speed / radius, 0.0, 0.0};
        if (k % 80 == 0) wmpc_controller_select(c, (k / 80) % wmpc_catalog_n_sets());
        if (k == 150) wmpc_controller_select(c, -1); /* rejected */
        int st = wmpc_controller_step(c, x0, cmd);
        if (st > worst) worst = st;
    }
    long during = n_alloc - before;
    wmpc_controller_free(c);
    printf("alloc_check: %ld allocations while setting up, %ld during %d steps (worst status %d)\n", before, during,
           N_STEPS, worst);
    return during == 0 ? 0 : 1;
}
