/* A plain scalar C port of mav's kernel loop (static scenario, one MAV per episode), for
 * comparing the numba kernel's per-core speed with gcc -O3. Same algorithm, same order of
 * operations: the outcomes must match the numba kernel's exactly (benchmarks/compare_c.py checks).
 *
 * Input (binary, little endian, from compare_c.py): int64 header [P, E, G, n_in, n_rot, n_hid,
 * mem, discrete, pitch, roll, max_steps, repeats], float64 params [sx, sy, sz, diag, radius, speed,
 * maxrot, coupling, tan_db], genomes (P*G), mav_pos (E*3), azimuth (E), target (E*3).
 * Output: int32 steps (P*E), int8 ending (P*E); prints agent-steps/s of the best repeat.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

enum { FLYING = 0, HIT = 1, FIRED_AWAY = 2, LEFT_BOX = 3, OUT_OF_ENERGY = 4 };
enum { MEM_NONE = 0, MEM_JORDAN = 1, MEM_ELMAN = 2 };

typedef struct {
    int64_t n_in, n_rot, n_hid, mem, discrete, pitch, roll, max_steps;
    double sx, sy, sz, diag, radius, speed, maxrot, coupling, tan_db;
} params_t;

static double sign_deadband(double s, double c, double tan_db) {
    if (c > 0.0 && fabs(s) <= tan_db * c) return 0.0;
    if (s > 0.0) return 1.0;
    if (s < 0.0) return -1.0;
    return c < 0.0 ? 1.0 : 0.0;
}

static double atan2_wrapped(double s, double c) {
    double a = atan2(s, c);
    return a <= -M_PI ? M_PI : a;
}

static double sense(const double *p, const double *f, const double *u, const double *r, const double *tg,
                    double *x, const params_t *pr) {
    double dx = tg[0] - p[0], dy = tg[1] - p[1], dz = tg[2] - p[2];
    double th2 = dx * dx + dz * dz;
    double d = sqrt(th2 + dy * dy);
    double fh2 = f[0] * f[0] + f[2] * f[2];
    double th = sqrt(th2), fh = sqrt(fh2);
    double ps, pc;
    if (fh2 < 1e-24 || th2 < 1e-24) { ps = 0.0; pc = 1.0; }
    else { ps = f[0] * dz - f[2] * dx; pc = f[0] * dx + f[2] * dz; }
    double ts = dy * fh - th * f[1], tc = th * fh + dy * f[1];
    double rs = -r[1], rc = u[1];
    if (pr->discrete) {
        x[0] = sign_deadband(ps, pc, pr->tan_db);
        x[1] = sign_deadband(ts, tc, pr->tan_db);
        x[2] = sign_deadband(rs, rc, pr->tan_db);
        x[3] = d <= pr->radius ? 1.0 : 0.0;
    } else {
        x[0] = atan2_wrapped(ps, pc) / M_PI;
        x[1] = atan2_wrapped(ts, tc) / M_PI;
        x[2] = atan2_wrapped(rs, rc) / M_PI;
        x[3] = d / pr->diag;
    }
    return d;
}

static void network(const double *g, const double *x, double *mem, double *h, double *a, const params_t *pr) {
    int64_t n_in = pr->n_in, n_rot = pr->n_rot, n_out = n_rot + 1, H = pr->n_hid;
    if (H > 0) {
        int64_t n_mem = pr->mem == MEM_ELMAN ? H : 0, cols = n_in + n_mem;
        int64_t b1 = H * cols, w2 = b1 + H, b2 = w2 + n_out * H;
        for (int64_t j = 0; j < H; j++) {
            double s = g[b1 + j];
            int64_t row = j * cols;
            for (int64_t i = 0; i < n_in; i++) s += g[row + i] * x[i];
            for (int64_t i = 0; i < n_mem; i++) s += g[row + n_in + i] * mem[i];
            h[j] = tanh(s);
        }
        if (pr->mem == MEM_ELMAN) for (int64_t j = 0; j < H; j++) mem[j] = h[j];
        for (int64_t k = 0; k < n_out; k++) {
            double s = g[b2 + k];
            int64_t row = w2 + k * H;
            for (int64_t j = 0; j < H; j++) s += g[row + j] * h[j];
            a[k] = s;
        }
    } else {
        int64_t n_mem = pr->mem == MEM_JORDAN ? n_rot : 0, cols = n_in + n_mem, b = n_out * cols;
        for (int64_t k = 0; k < n_out; k++) {
            double s = g[b + k];
            int64_t row = k * cols;
            for (int64_t i = 0; i < n_in; i++) s += g[row + i] * x[i];
            for (int64_t i = 0; i < n_mem; i++) s += g[row + n_in + i] * mem[i];
            a[k] = s;
        }
        if (pr->mem == MEM_JORDAN) for (int64_t k = 0; k < n_rot; k++) mem[k] = tanh(a[k]);
    }
}

static void rotate(double *f, double *u, double *r, double yaw, double pitch, double roll) {
    if (yaw != 0.0) {
        double c = cos(yaw), s = sin(yaw);
        for (int i = 0; i < 3; i++) { double fi = f[i], ri = r[i]; f[i] = c * fi + s * ri; r[i] = c * ri - s * fi; }
    }
    if (pitch != 0.0) {
        double c = cos(pitch), s = sin(pitch);
        for (int i = 0; i < 3; i++) { double fi = f[i], ui = u[i]; f[i] = c * fi + s * ui; u[i] = c * ui - s * fi; }
    }
    if (roll != 0.0) {
        double c = cos(roll), s = sin(roll);
        for (int i = 0; i < 3; i++) { double ri = r[i], ui = u[i]; r[i] = c * ri - s * ui; u[i] = c * ui + s * ri; }
    }
    double n = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (int i = 0; i < 3; i++) f[i] /= n;
    double dot = u[0] * f[0] + u[1] * f[1] + u[2] * f[2];
    for (int i = 0; i < 3; i++) u[i] -= dot * f[i];
    n = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int i = 0; i < 3; i++) u[i] /= n;
    r[0] = f[1] * u[2] - f[2] * u[1];
    r[1] = f[2] * u[0] - f[0] * u[2];
    r[2] = f[0] * u[1] - f[1] * u[0];
}

static int32_t episode(const double *g, const double *p0, double az, const double *tg, const params_t *pr, int8_t *ending) {
    double p[3] = {p0[0], p0[1], p0[2]};
    double f[3] = {sin(az), 0.0, cos(az)}, u[3] = {0.0, 1.0, 0.0}, r[3] = {-f[2], 0.0, f[0]};
    double x[8] = {0}, mem[16] = {0}, h[16] = {0}, a[8] = {0};
    int64_t energy = pr->max_steps;
    int64_t n_rot = pr->n_rot;
    for (int64_t t = 0; t < pr->max_steps; t++) {
        double d = sense(p, f, u, r, tg, x, pr);
        network(g, x, mem, h, a, pr);
        if (a[n_rot] > 0.0) { *ending = d <= pr->radius ? HIT : FIRED_AWAY; return (int32_t)t; }
        double yaw = tanh(a[0]) * pr->maxrot, pitch = 0.0, roll = 0.0;
        if (pr->pitch) pitch = tanh(a[1]) * pr->maxrot;
        if (pr->roll) roll = tanh(a[2]) * pr->maxrot + pr->coupling * yaw;
        rotate(f, u, r, yaw, pitch, roll);
        for (int i = 0; i < 3; i++) p[i] += pr->speed * f[i];
        energy -= 1;
        if (p[0] < 0.0 || p[0] > pr->sx || p[1] < 0.0 || p[1] > pr->sy || p[2] < 0.0 || p[2] > pr->sz) { *ending = LEFT_BOX; return (int32_t)(t + 1); }
        if (energy <= 0) { *ending = OUT_OF_ENERGY; return (int32_t)(t + 1); }
    }
    *ending = OUT_OF_ENERGY;
    return (int32_t)pr->max_steps;
}

static void *read_n(FILE *fh, size_t n) {
    void *buf = malloc(n ? n : 1);
    if (fread(buf, 1, n, fh) != n) { fprintf(stderr, "short input\n"); exit(2); }
    return buf;
}

int main(int argc, char **argv) {
    if (argc != 3) { fprintf(stderr, "usage: %s INPUT OUTPUT\n", argv[0]); return 2; }
    FILE *fh = fopen(argv[1], "rb");
    if (!fh) { perror(argv[1]); return 2; }
    int64_t *hd = read_n(fh, 12 * sizeof(int64_t));
    double *fp = read_n(fh, 9 * sizeof(double));
    int64_t P = hd[0], E = hd[1], G = hd[2], repeats = hd[11];
    params_t pr = {hd[3], hd[4], hd[5], hd[6], hd[7], hd[8], hd[9], hd[10],
                   fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6], fp[7], fp[8]};
    double *genomes = read_n(fh, P * G * sizeof(double));
    double *pos = read_n(fh, E * 3 * sizeof(double));
    double *az = read_n(fh, E * sizeof(double));
    double *tg = read_n(fh, E * 3 * sizeof(double));
    fclose(fh);
    int32_t *steps = calloc(P * E, sizeof(int32_t));
    int8_t *ending = calloc(P * E, 1);
    double best = 1e300;
    int64_t total = 0;
    for (int64_t rep = 0; rep < repeats; rep++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
        total = 0;
        for (int64_t k = 0; k < P * E; k++) {
            int64_t p = k / E, e = k % E;
            steps[k] = episode(genomes + p * G, pos + e * 3, az[e], tg + e * 3, &pr, ending + k);
            total += steps[k];
        }
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
        double s = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        if (s < best) best = s;
    }
    FILE *out = fopen(argv[2], "wb");
    fwrite(steps, sizeof(int32_t), P * E, out);
    fwrite(ending, 1, P * E, out);
    fclose(out);
    printf("%lld %.9f %.1f\n", (long long)total, best, total / best);
    return 0;
}
