/*
 * libm_check.c - the C library's math functions the controller calls, evaluated bit for bit (`make libm-check`).
 *
 *   libm_check [N]      (default 1000000 arguments per function)
 *
 * Evaluates atan, sin, cos, tanh, sqrt and fmod(x, 2 pi) - the libm calls of the library (`make symbols`;
 * sincos is sin and cos; update this list with it) - at N arguments per function from a fixed pseudo-random sequence (log-uniform
 * magnitudes 1e-4..1e4, both signs) and prints, per function, a 64-bit FNV-1a hash of the results' bit
 * patterns. Two machines that print the same lines computed the same doubles on every argument; a
 * different line means the target's libm rounds differently somewhere, a source of command
 * differences that -ffp-contract=off does not remove.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t state = 0x9e3779b97f4a7c15ULL;

static double uniform(void) { /* xorshift64: the same sequence on every machine */
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return (double)(state >> 11) * (1.0 / 9007199254740992.0);
}

static uint64_t bits(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof(u));
    return u;
}

int main(int argc, char **argv) {
    static const char *names[] = {"atan", "sin", "cos", "tanh", "sqrt", "fmod"};
    long n = argc > 1 ? atol(argv[1]) : 1000000;
    if (n < 1) {
        fprintf(stderr, "usage: libm_check [N > 0]\n");
        return 1;
    }
    for (int f = 0; f < 6; f++) {
        uint64_t h = 0xcbf29ce484222325ULL;
        for (long i = 0; i < n; i++) {
            /* sign * 10^(k-4) * [1, 10) from basic operations only (no libm): the same on every machine */
            int k = (int)(uniform() * 8.0);
            double mag = 1e-4, y;
            for (int j = 0; j < k; j++) mag *= 10.0;
            double x = (uniform() < 0.5 ? -1.0 : 1.0) * mag * (1.0 + 9.0 * uniform());
            switch (f) {
            case 0: y = atan(x); break;
            case 1: y = sin(x); break;
            case 2: y = cos(x); break;
            case 3: y = tanh(x); break;
            case 4: y = sqrt(fabs(x)); break;
            default: y = fmod(x, 6.283185307179586); break;
            }
            h = (h ^ bits(y)) * 0x100000001b3ULL;
        }
        printf("%s: %ld arguments, results FNV-1a %016llx\n", names[f], n, (unsigned long long)h);
    }
    return 0;
}
