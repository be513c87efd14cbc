/*
 * wmpc_policy_obs.c - the policy's observation (see wmpc_policy_obs.h).
 *
 * Written to compute what wmpc_fmi.rl.observation computes with numpy, operation for operation, so that
 * the C and the Python agree to rounding: np.interp (the segment with xp[j] <= x < xp[j+1], the end
 * values outside, slope times offset plus the left value), np.cumsum (a running sum), np.mod and
 * Python's float % (the sign of the divisor).
 */
#include "wmpc_policy_obs.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

struct wmpc_obs_reference {
    int n;         /* points of the reference */
    int m;         /* points of the preview tables: n + 1 on a closed lap (the first point again at length) */
    int closed;
    double length; /* path length [m], closing piece included */
    double period; /* t[m - 1] [s] */
    double *x, *y; /* n positions [m] */
    double *s;     /* m arc lengths [m] */
    double *v;     /* m speeds, floored at WMPC_OBS_MIN_SPEED [m/s] */
    double *r;     /* m yaw rates [rad/s] */
    double *t;     /* m times on the speed profile [s] */
};

/* numpy's np.mod / Python's float %: the result takes the sign of b */
static double py_mod(double a, double b) {
    double m = fmod(a, b);
    if (m != 0.0) {
        if ((b < 0.0) != (m < 0.0)) m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

/* np.interp(x, xp, fp) for increasing xp of length m */
static double interp(double x, const double *xp, const double *fp, int m) {
    if (x < xp[0]) return fp[0];
    if (x > xp[m - 1]) return fp[m - 1];
    int lo = 0, hi = m; /* the last j with xp[j] <= x */
    while (hi - lo > 1) {
        int mid = lo + (hi - lo) / 2;
        if (xp[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    int j = lo;
    if (j == m - 1 || xp[j] == x) return fp[j];
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    double y = slope * (x - xp[j]) + fp[j];
    if (isnan(y)) {
        y = slope * (x - xp[j + 1]) + fp[j + 1];
        if (isnan(y) && fp[j] == fp[j + 1]) y = fp[j];
    }
    return y;
}

static int finite_all(const double *a, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(a[i])) return 0;
    return 1;
}

int wmpc_obs_reference_create(int n, const double *s, const double *x, const double *y, const double *v,
                              const double *yaw_rate, double length, int closed, wmpc_obs_reference **out) {
    if (!out) return WMPC_OBS_BAD_ARGUMENT;
    *out = NULL;
    if (n < 2 || !s || !x || !y || !v || !yaw_rate || !isfinite(length)) return WMPC_OBS_BAD_ARGUMENT;
    if (!finite_all(s, n) || !finite_all(x, n) || !finite_all(y, n) || !finite_all(v, n) || !finite_all(yaw_rate, n))
        return WMPC_OBS_BAD_ARGUMENT;
    for (int i = 1; i < n; i++)
        if (!(s[i] > s[i - 1])) return WMPC_OBS_BAD_ARGUMENT;
    if (closed && !(length > s[n - 1])) return WMPC_OBS_BAD_ARGUMENT;
    if (!closed) length = s[n - 1];
    int m = closed ? n + 1 : n;
    wmpc_obs_reference *ref = calloc(1, sizeof *ref);
    double *buf = malloc(sizeof(double) * (size_t)(2 * n + 4 * m));
    if (!ref || !buf) {
        free(ref);
        free(buf);
        return WMPC_OBS_NO_MEMORY;
    }
    ref->n = n;
    ref->m = m;
    ref->closed = closed ? 1 : 0;
    ref->length = length;
    ref->x = buf;
    ref->y = buf + n;
    ref->s = buf + 2 * n;
    ref->v = ref->s + m;
    ref->r = ref->v + m;
    ref->t = ref->r + m;
    memcpy(ref->x, x, sizeof(double) * (size_t)n);
    memcpy(ref->y, y, sizeof(double) * (size_t)n);
    memcpy(ref->s, s, sizeof(double) * (size_t)n);
    memcpy(ref->r, yaw_rate, sizeof(double) * (size_t)n);
    for (int i = 0; i < n; i++) ref->v[i] = v[i] > WMPC_OBS_MIN_SPEED ? v[i] : WMPC_OBS_MIN_SPEED;
    if (closed) {
        ref->s[n] = length;
        ref->v[n] = ref->v[0];
        ref->r[n] = ref->r[0];
    }
    /* t_i: the time a car on the speed profile reaches point i, 2 ds / (v_i + v_{i+1}) a piece */
    ref->t[0] = 0.0;
    double acc = 0.0;
    for (int i = 0; i + 1 < m; i++) {
        double dt = 2.0 * (ref->s[i + 1] - ref->s[i]) / (ref->v[i] + ref->v[i + 1]);
        acc = i == 0 ? dt : acc + dt;
        ref->t[i + 1] = acc;
    }
    ref->period = ref->t[m - 1];
    *out = ref;
    return WMPC_OBS_OK;
}

void wmpc_obs_reference_free(wmpc_obs_reference *ref) {
    if (!ref) return;
    free(ref->x);
    free(ref);
}

int wmpc_obs_reference_points(const wmpc_obs_reference *ref) { return ref->n; }
double wmpc_obs_reference_length(const wmpc_obs_reference *ref) { return ref->length; }
int wmpc_obs_reference_closed(const wmpc_obs_reference *ref) { return ref->closed; }
double wmpc_obs_reference_period(const wmpc_obs_reference *ref) { return ref->period; }

double wmpc_obs_project(const wmpc_obs_reference *ref, double x, double y, double s_hint, double window) {
    const int n = ref->n;
    const double *s = ref->s, *px = ref->x, *py = ref->y;
    /* 1. the nearest point among those within `window` along the path of the hint (all if none is; the
     *    first of equals, as np.argmin) */
    int i = -1;
    double best = INFINITY;
    for (int pass = 0; pass < 2 && i < 0; pass++) {
        for (int k = 0; k < n; k++) {
            if (pass == 0) {
                double d = fabs(s[k] - s_hint);
                if (ref->closed) {
                    double e = ref->length - d;
                    d = e < d ? e : d;
                }
                if (!(d <= window)) continue;
            }
            double dx = px[k] - x, dy = py[k] - y, d2 = dx * dx + dy * dy;
            if (i < 0 || d2 < best) {
                best = d2;
                i = k;
            }
        }
    }
    /* 2. the closer of the projections on the two segments beside it */
    double best_s = s[i], best_d = INFINITY;
    for (int side = 0; side < 2; side++) {
        int j0 = i - 1 + side, j1 = i + side;
        if (!ref->closed && (j0 < 0 || j1 >= n)) continue;
        int a = j0 < 0 ? j0 + n : j0, b = j1 % n;
        double ex = px[b] - px[a], ey = py[b] - py[a];
        double seg2 = ex * ex + ey * ey;
        if (seg2 <= 0.0) continue;
        double u = ((x - px[a]) * ex + (y - py[a]) * ey) / seg2;
        u = 0.0 > u ? 0.0 : u;
        u = u > 1.0 ? 1.0 : u;
        double qx = px[a] + u * ex - x, qy = py[a] + u * ey - y;
        double dist = qx * qx + qy * qy;
        if (dist < best_d) {
            double seg_len = (b == 0 && a == n - 1) ? (ref->length - s[a]) : (s[b] - s[a]);
            best_s = s[a] + u * seg_len;
            best_d = dist;
        }
    }
    return best_s;
}

void wmpc_obs_preview(const wmpc_obs_reference *ref, double s0, double v_ref[WMPC_OBS_N_PREVIEW],
                      double r_ref[WMPC_OBS_N_PREVIEW]) {
    const int m = ref->m;
    if (ref->closed) s0 = py_mod(s0, ref->length);
    double t0 = interp(s0, ref->s, ref->t, m);
    for (int k = 0; k < WMPC_OBS_N_PREVIEW; k++) {
        double tk = t0 + wmpc_obs_offsets[k];
        if (ref->closed) tk = py_mod(tk, ref->period);
        double sk = interp(tk, ref->t, ref->s, m);
        if (ref->closed) sk = py_mod(sk, ref->length);
        v_ref[k] = interp(sk, ref->s, ref->v, m);
        r_ref[k] = interp(sk, ref->s, ref->r, m);
    }
}

void wmpc_obs_raw(double v, double rms_lat, double rms_vel, const double v_ref[WMPC_OBS_N_PREVIEW],
                  const double r_ref[WMPC_OBS_N_PREVIEW], float obs[WMPC_OBS_DIM]) {
    obs[0] = (float)v;
    obs[1] = (float)(isfinite(rms_lat) ? rms_lat : WMPC_OBS_LAT_FALLBACK);
    obs[2] = (float)(isfinite(rms_vel) ? rms_vel : WMPC_OBS_VEL_FALLBACK);
    for (int k = 0; k < WMPC_OBS_N_PREVIEW; k++) {
        obs[3 + k] = (float)v_ref[k];
        obs[3 + WMPC_OBS_N_PREVIEW + k] = (float)r_ref[k];
    }
}

void wmpc_obs_build(const wmpc_obs_reference *ref, double x, double y, double v, int has_hint, double s_hint,
                    double rms_lat, double rms_vel, float obs[WMPC_OBS_DIM], double *s_out) {
    double v_ref[WMPC_OBS_N_PREVIEW], r_ref[WMPC_OBS_N_PREVIEW];
    double s = has_hint ? wmpc_obs_project(ref, x, y, s_hint, WMPC_OBS_PROJECT_WINDOW_M)
                        : wmpc_obs_project(ref, x, y, 0.0, ref->length);
    wmpc_obs_preview(ref, s, v_ref, r_ref);
    wmpc_obs_raw(v, rms_lat, rms_vel, v_ref, r_ref, obs);
    if (s_out) *s_out = s;
}
