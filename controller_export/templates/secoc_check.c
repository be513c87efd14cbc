/*
 * secoc_check.c - the package's SecOC checks (`make secoc-check`; docs/sil.md):
 *
 *   secoc_check vectors          RFC 4493's four AES-128 CMAC examples
 *   secoc_check verify FILE      each line "KEY DATA_ID MAC_BITS FV_TX_BITS LATEST FRAME EXPECTED": a receiver with
 *                                the last accepted freshness LATEST verifies FRAME (hex); its status must be EXPECTED
 *                                (0 ok, 1 length, 2 mac, 3 freshness)
 *   secoc_check protect FILE     each line "KEY DATA_ID MAC_BITS FV_TX_BITS LAST_FV PDU": prints the secured frame (hex)
 *   secoc_check alloc [STEPS]    (with the allocation hooks) the controller's period with SecOC - verify a
 *                                WeightSelect, step, authenticate the ActuatorCmd - allocates nothing; CMAC time per
 *                                frame and the step with and without SecOC, alternating blocks
 *
 * KEY is 32 hex digits; the full freshness value is 64 bits (the Python side's default). A test tool, not for the car.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <openssl/crypto.h>
#include <openssl/evp.h>

#include "wmpc_controller.h"
#include "wmpc_secoc.h"
#ifdef WMPC_ALLOC_HOOKS
#include "alloc_hooks.h"
#endif

static int unhex(const char *h, uint8_t *out, size_t max) {
    size_t n = strlen(h);
    if (n % 2 || n / 2 > max) return -1;
    for (size_t i = 0; i < n / 2; i++) {
        unsigned v;
        if (sscanf(h + 2 * i, "%2x", &v) != 1) return -1;
        out[i] = (uint8_t)v;
    }
    return (int)(n / 2);
}

static void print_hex(const uint8_t *d, size_t n) {
    for (size_t i = 0; i < n; i++) printf("%02x", d[i]);
}

static int vectors(void) {
    static const char *key = "2b7e151628aed2a6abf7158809cf4f3c";
    static const char *msg = "6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e5130c81c46a35ce411"
                             "e5fbc1191a0a52eff69f2445df4f9b17ad2b417be66c3710";
    static const char *tags[] = {"bb1d6929e95937287fa37d129b756746", "070a16b46b4d4144f79bdd9dd04a287c",
                                 "dfa66747de9ae63030ca32611497c827", "51f0bebf7e3b9d92fc49741779363cfe"};
    static const size_t lens[] = {0, 16, 40, 64};
    uint8_t k[16], m[64], tag[16], want[16];
    unhex(key, k, 16);
    unhex(msg, m, 64);
    wmpc_secoc_spec spec = wmpc_secoc_profile1(0);
    wmpc_secoc *s = wmpc_secoc_create(&spec, k);
    if (!s) return 2;
    int ok = 0;
    for (int i = 0; i < 4; i++) {
        unhex(tags[i], want, 16);
        int good = wmpc_secoc_cmac(s, m, lens[i], tag) == WMPC_SECOC_OK && memcmp(tag, want, 16) == 0;
        printf("secoc_check: RFC 4493 example %d (%zu bytes): %s\n", i + 1, lens[i], good ? "ok" : "FAILED");
        ok += good;
    }
    wmpc_secoc_free(s);
    printf("secoc_check: %d/4 RFC 4493 vectors pass (%s)\n", ok, OpenSSL_version(OPENSSL_VERSION));
    return ok == 4 ? 0 : 1;
}

static int frames(const char *path, int protect) {
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "secoc_check: cannot open %s\n", path);
        return 2;
    }
    char line[1024], key[64], hex[512];
    unsigned did, mac_bits, fv_bits;
    unsigned long long fv;
    int expected = 0, n = 0, good = 0, lineno = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        if (line[0] == '#' || line[0] == '\n') continue;
        int got = protect ? sscanf(line, "%63s %u %u %u %llu %511s", key, &did, &mac_bits, &fv_bits, &fv, hex)
                          : sscanf(line, "%63s %u %u %u %llu %511s %d", key, &did, &mac_bits, &fv_bits, &fv, hex,
                                   &expected);
        uint8_t k[16], data[256], out[256];
        int len = unhex(hex, data, sizeof data);
        if (got != (protect ? 6 : 7) || unhex(key, k, 16) != 16 || len < 0) {
            fprintf(stderr, "secoc_check: %s:%d: malformed line\n", path, lineno);
            fclose(f);
            return 2;
        }
        wmpc_secoc_spec spec = {(uint16_t)did, (uint8_t)mac_bits, (uint8_t)fv_bits, 8, 64, 1};
        wmpc_secoc *s = wmpc_secoc_create(&spec, k);
        if (!s) {
            fprintf(stderr, "secoc_check: %s:%d: bad stream settings\n", path, lineno);
            fclose(f);
            return 2;
        }
        wmpc_secoc_set_freshness(s, fv);
        if (protect) {
            int st = wmpc_secoc_protect(s, data, out);
            if (st == WMPC_SECOC_OK) print_hex(out, wmpc_secoc_frame_bytes(&spec));
            else printf("status %d", st);
            printf("\n");
        } else {
            int st = wmpc_secoc_verify(s, data, (size_t)len);
            n++;
            if (st == expected) good++;
            else printf("secoc_check: %s:%d: status %d, expected %d\n", path, lineno, st, expected);
        }
        wmpc_secoc_free(s);
    }
    fclose(f);
    if (!protect) printf("secoc_check: %d frames verified, %d with the expected status\n", n, good);
    return protect || good == n ? 0 : 1;
}

static double now_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

#define N_REF 629

static int alloc_and_timing(long n_steps) {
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
    uint8_t kw[16], kc[16];
    for (int i = 0; i < 16; i++) kw[i] = (uint8_t)(i * 7 + 1), kc[i] = (uint8_t)(i * 13 + 5);
    wmpc_secoc_spec ws = wmpc_secoc_profile1(0x130), cs = wmpc_secoc_profile1(0x110);
#ifdef WMPC_ALLOC_HOOKS
    wmpc_alloc_stats t0 = wmpc_alloc_snapshot();
#endif
    wmpc_controller *c = wmpc_controller_create();
    if (!c || wmpc_controller_set_reference(c, N_REF, s, x, y, psi, v, 6.283185307179586 * radius, 1) != WMPC_OK)
        return 2;
    /* the policy's sender (makes the frames the controller receives), the controller's receiver and sender, the
     * plant's receiver: each created once */
    wmpc_secoc *ws_tx = wmpc_secoc_create(&ws, kw), *ws_rx = wmpc_secoc_create(&ws, kw);
    wmpc_secoc *cmd_tx = wmpc_secoc_create(&cs, kc), *cmd_rx = wmpc_secoc_create(&cs, kc);
    if (!ws_tx || !ws_rx || !cmd_tx || !cmd_rx) return 2;
#ifdef WMPC_ALLOC_HOOKS
    wmpc_alloc_stats t1 = wmpc_alloc_snapshot();
#endif
    uint8_t pdu[8] = {0}, frame[16], cmd_pdu[8] = {0}, cmd_frame[16];
    int rejected = 0, worst = 0;
    double t_plain = 0.0, t_sec = 0.0, t_calls = 0.0;
    long n_plain = 0, n_sec = 0, warm = n_steps / 4;
    for (long k = 0; k < n_steps; k++) {
        double th = speed * dt * (double)k / radius, cmd[2];
        double x0[WMPC_NX] = {radius * cos(th), radius * sin(th), th + 1.5707963267948966, speed, 0.0,
                              speed / radius, 0.0, 0.0};
        int secured = (k / 50) % 2 == 1; /* alternate blocks of 50 steps: without, with SecOC */
        pdu[2] = (uint8_t)((k / 20) % wmpc_catalog_n_sets());
        double t_a = now_us(), t_c = 0.0;
        if (secured) {
            /* one WeightSelect verified every step (the policy sends one per 80: this is the upper bound) */
            if (wmpc_secoc_protect(ws_tx, pdu, frame) != WMPC_SECOC_OK) return 1;
            if (wmpc_secoc_verify(ws_rx, frame, 12) == WMPC_SECOC_OK) wmpc_controller_select(c, pdu[2]);
            else rejected++;
            t_c += now_us() - t_a;
        } else if (k % 20 == 0) {
            wmpc_controller_select(c, pdu[2]);
        }
        int st = wmpc_controller_step(c, x0, cmd);
        if (st > worst) worst = st;
        double t_p = now_us();
        if (secured) {
            cmd_pdu[2] = (uint8_t)k;
            if (wmpc_secoc_protect(cmd_tx, cmd_pdu, cmd_frame) != WMPC_SECOC_OK) return 1;
        }
        double t_b = now_us();
        t_c += secured ? t_b - t_p : 0.0;
        if (secured && wmpc_secoc_verify(cmd_rx, cmd_frame, 12) != WMPC_SECOC_OK) rejected++;
        if (k >= warm) { /* after the warm-up */
            if (secured) t_sec += t_b - t_a, t_calls += t_c, n_sec++;
            else t_plain += t_b - t_a, n_plain++;
        }
    }
#ifdef WMPC_ALLOC_HOOKS
    wmpc_alloc_stats t2 = wmpc_alloc_snapshot();
#endif
    /* CMAC per frame: 18 bytes (data ID, authentic PDU, 8-byte freshness) */
    uint8_t buf[18] = {0}, tag[16];
    const int reps = 20000;
    double c0 = now_us();
    for (int i = 0; i < reps; i++) {
        buf[3] = (uint8_t)i;
        wmpc_secoc_cmac(cmd_tx, buf, sizeof buf, tag);
    }
    double cmac_us = (now_us() - c0) / reps;
#ifdef WMPC_ALLOC_HOOKS
    wmpc_alloc_stats setup = wmpc_alloc_diff(t0, t1), loop = wmpc_alloc_diff(t1, t2);
    /* what a per-frame copy of a keyed context would cost instead (the reason for the re-initialisation) */
    EVP_MAC *mac = EVP_MAC_fetch(NULL, "CMAC", NULL);
    EVP_MAC_CTX *tmpl = EVP_MAC_CTX_new(mac);
    wmpc_alloc_stats d0 = wmpc_alloc_snapshot();
    EVP_MAC_CTX *dup = EVP_MAC_CTX_dup(tmpl);
    EVP_MAC_CTX_free(dup);
    wmpc_alloc_stats dup_cost = wmpc_alloc_diff(d0, wmpc_alloc_snapshot());
    EVP_MAC_CTX_free(tmpl);
    EVP_MAC_free(mac);
    printf("secoc_check: alloc: %ld allocations while setting up (controller and 4 SecOC streams), %ld during %ld "
           "steps with SecOC (%ld frees)\n", setup.n_alloc, loop.n_alloc, n_steps, loop.n_free);
    printf("secoc_check: alloc: an EVP_MAC_CTX_dup per frame would allocate %ld times per frame\n", dup_cost.n_alloc);
#endif
    printf("secoc_check: cmac: %.3f us per frame (AES-128 CMAC of 18 bytes, %s)\n", cmac_us,
           OpenSSL_version(OPENSSL_VERSION));
    printf("secoc_check: step: %.2f us without SecOC, %.2f us with (verify WeightSelect every step, authenticate "
           "ActuatorCmd), %ld + %ld steps alternating; the SecOC calls %.3f us of it; rejected %d, worst status %d\n",
           n_plain ? t_plain / n_plain : 0.0, n_sec ? t_sec / n_sec : 0.0, n_plain, n_sec,
           n_sec ? t_calls / n_sec : 0.0, rejected, worst);
    wmpc_secoc_free(ws_tx);
    wmpc_secoc_free(ws_rx);
    wmpc_secoc_free(cmd_tx);
    wmpc_secoc_free(cmd_rx);
    wmpc_controller_free(c);
#ifdef WMPC_ALLOC_HOOKS
    return loop.n_alloc == 0 && loop.n_free == 0 && rejected == 0 ? 0 : 1;
#else
    return rejected == 0 ? 0 : 1;
#endif
}

int main(int argc, char **argv) {
    if (argc >= 2 && strcmp(argv[1], "vectors") == 0) return vectors();
    if (argc == 3 && strcmp(argv[1], "verify") == 0) return frames(argv[2], 0);
    if (argc == 3 && strcmp(argv[1], "protect") == 0) return frames(argv[2], 1);
    if (argc >= 2 && strcmp(argv[1], "alloc") == 0) return alloc_and_timing(argc > 2 ? atol(argv[2]) : 400);
    fprintf(stderr, "usage: secoc_check vectors | verify FILE | protect FILE | alloc [STEPS]\n");
    return 2;
}
