/* A plain scalar C port of mav's kernel loop (static, evasive and team scenarios, one episode at a
 * time), for comparing the numba kernel's per-core speed with gcc -O3. Same algorithm, same order
 * of operations, the same own sin/cos/tanh/atan2 (a line-by-line copy of
 * src/mav/shared/kernel/fmath.py): the outcomes must match the numba kernel's exactly
 * (benchmarks/compare_c.py checks). Default readings only, no city (compare_c.py refuses others).
 *
 * Compile: gcc -O3 -ffp-contract=off reference_kernel.c -lm (libm for floor and sqrt only).
 * -DLIBM takes libm's sin, cos, tanh and atan2 instead of the fmath copies, to check the port
 * against a kernel from before its switch to fmath.
 *
 * Input (binary, little endian, from compare_c.py): int64 header [kind, P, E, M, G, K, n_in, n_rot,
 * n_hid, mem, discrete, pitch, roll, max_steps, damage_steps, repeats], float64 params [sx, sy,
 * sz, diag, radius, speed, maxrot, coupling, tan_db, angle_div, dist_div, target_speed,
 * detection_radius, detection_probability, teammate_radius], genomes (P*G), flee directions
 * (K*3), mav_pos (E*M*3), azimuth (E*M), target (E*3), uint64 target seeds (E).
 * Output: float64 final distances to the target (P*E*M), int32 steps (P*E*M), int8 ending (P*E*M),
 * int8 outcome (P*E); prints the agent-steps, the CPU seconds of the best repeat and agent-steps/s.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

enum { KIND_STATIC = 0, KIND_EVASIVE = 1, KIND_TEAM = 2 };
enum { FLYING = 0, HIT = 1, FIRED_AWAY = 2, LEFT_BOX = 3, OUT_OF_ENERGY = 4 };
enum { FAIL = 0, HALF_SUCCESS = 1, SUCCESS = 2 };
enum { MEM_NONE = 0, MEM_JORDAN = 1, MEM_ELMAN = 2 };
enum { MAX_M = 64, MAX_K = 64 };

typedef struct {
    int64_t kind, M, K, n_in, n_rot, n_hid, mem, discrete, pitch, roll, max_steps, damage_steps;
    double sx, sy, sz, diag, radius, speed, maxrot, coupling, tan_db, angle_div, dist_div;
    double target_speed, det_radius, det_prob, team_r;
    const double *flee_dirs; /* K x 3 */
} params_t;

/* ---- fmath.py, line by line ---- */
#ifndef LIBM
static const double TWO_OVER_PI = 6.36619772367581382433e-01;
static const double PIO2_1 = 1.57079632673412561417e00;
static const double PIO2_2 = 6.07710050630396597660e-11;
static const double PIO2_3 = 2.02226624871116645580e-21;
static const double S1 = -1.66666666666666324348e-01;
static const double S2 = 8.33333333332248946124e-03;
static const double S3 = -1.98412698298579493134e-04;
static const double S4 = 2.75573137070700676789e-06;
static const double S5 = -2.50507602534068634195e-08;
static const double S6 = 1.58969099521155010221e-10;
static const double C1 = 4.16666666666666019037e-02;
static const double C2 = -1.38888888888741095749e-03;
static const double C3 = 2.48015872894767294178e-05;
static const double C4 = -2.75573143513906633035e-07;
static const double C5 = 2.08757232129817482790e-09;
static const double C6 = -1.13596475577881948265e-11;

static inline void k_sincos(double x, double *sin_out, double *cos_out) {
    double q = floor(x * TWO_OVER_PI + 0.5);
    double r = ((x - q * PIO2_1) - q * PIO2_2) - q * PIO2_3;
    double z = r * r;
    double s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    double hz = 0.5 * z;
    double w = 1.0 - hz;
    double c = w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    double n = q - 4.0 * floor(q * 0.25);
    int odd = n == 1.0 || n == 3.0;
    double sv = odd ? c : s;
    double cv = odd ? s : c;
    sv = n >= 2.0 ? -sv : sv;
    cv = n == 1.0 || n == 2.0 ? -cv : cv;
    *sin_out = sv;
    *cos_out = cv;
}

static const double LN2_HI = 6.93147180369123816490e-01;
static const double LN2_LO = 1.90821492927058770002e-10;
static const double INV_LN2 = 1.44269504088896338700e00;

static inline double pow2(double k) {
    double p = 1.0;
    double b = 2.0;
    for (int i = 0; i < 6; i++) {
        double h = floor(k * 0.5);
        p = k - 2.0 * h == 1.0 ? p * b : p;
        b = b * b;
        k = h;
    }
    return p;
}

static inline double exp_small(double y) {
    double k = floor(y * INV_LN2 + 0.5);
    double r = (y - k * LN2_HI) - k * LN2_LO;
    double e = 1.0 / 6227020800.0;
    e = e * r + 1.0 / 479001600.0;
    e = e * r + 1.0 / 39916800.0;
    e = e * r + 1.0 / 3628800.0;
    e = e * r + 1.0 / 362880.0;
    e = e * r + 1.0 / 40320.0;
    e = e * r + 1.0 / 5040.0;
    e = e * r + 1.0 / 720.0;
    e = e * r + 1.0 / 120.0;
    e = e * r + 1.0 / 24.0;
    e = e * r + 1.0 / 6.0;
    e = e * r + 0.5;
    e = e * r + 1.0;
    e = e * r + 1.0;
    return e * pow2(k);
}

static const double TP0 = -9.64399179425052238628e-01;
static const double TP1 = -9.92877231001918586564e01;
static const double TP2 = -1.61468768441708447952e03;
static const double TQ0 = 1.12811678491632931402e02;
static const double TQ1 = 2.23548839060100448583e03;
static const double TQ2 = 4.84406305325125486048e03;

static inline double k_tanh(double x) {
    double a = fabs(x);
    double s = x * x;
    double small = x + x * s * ((TP0 * s + TP1) * s + TP2) / (((s + TQ0) * s + TQ1) * s + TQ2);
    double y = 2.0 * a;
    double big = 1.0 - 2.0 / (exp_small(y < 40.0 ? y : 40.0) + 1.0); /* min(2a, 40) */
    big = x < 0.0 ? -big : big;
    return a < 0.625 ? small : big;
}

static const double AP0 = -8.750608600031904122785e-01;
static const double AP1 = -1.615753718733365076637e01;
static const double AP2 = -7.500855792314704667340e01;
static const double AP3 = -1.228866684490136173410e02;
static const double AP4 = -6.485021904942025371773e01;
static const double AQ0 = 2.485846490142306297962e01;
static const double AQ1 = 1.650270098316988542046e02;
static const double AQ2 = 4.328810604912902668951e02;
static const double AQ3 = 4.853903996359136964868e02;
static const double AQ4 = 1.945506571482613964425e02;
static const double PIO4 = 7.85398163397448309616e-01;
static const double PIO2 = 1.57079632679489661923e00;
static const double PI = 3.14159265358979323846e00;
static const double MOREBITS = 6.123233995736765886130e-17;

/* The angle of (x, y) in (-pi, pi]: -pi taken to pi, 0 at the origin. */
static inline double k_atan2(double y, double x) {
    double ax = fabs(x);
    double ay = fabs(y);
    double hi = ax > ay ? ax : ay; /* max(ax, ay) */
    double lo = ax < ay ? ax : ay; /* min(ax, ay) */
    double t = hi > 0.0 ? lo / hi : 0.0;
    int upper = t > 0.66;
    double v = upper ? (t - 1.0) / (t + 1.0) : t;
    double z = v * v;
    double p = (((AP0 * z + AP1) * z + AP2) * z + AP3) * z + AP4;
    double q = ((((z + AQ0) * z + AQ1) * z + AQ2) * z + AQ3) * z + AQ4;
    double a = v + v * (z * p / q);
    a = upper ? (PIO4 + (a + 0.5 * MOREBITS)) : a;
    a = ay > ax ? (PIO2 - a) + MOREBITS : a;
    a = x < 0.0 ? (PI - a) + 2.0 * MOREBITS : a;
    a = y < 0.0 ? -a : a;
    return a <= -PI ? PI : a;  /* a y just below the negative x axis rounds to -pi: take it to +pi */
}
#else /* libm's, as the kernel had them before fmath */
static inline void k_sincos(double x, double *s, double *c) { *s = sin(x); *c = cos(x); }
static inline double k_tanh(double x) { return tanh(x); }
static inline double k_atan2(double y, double x) { double a = atan2(y, x); return a <= -M_PI ? M_PI : a; }
#endif

/* ---- step.py ---- */
static uint64_t const GOLDEN = 0x9E3779B97F4A7C15ull, MIX1 = 0xBF58476D1CE4E5B9ull, MIX2 = 0x94D049BB133111EBull;

/* Uniform [0, 1) for step of an epoch's own target stream (splitmix64 of seed and step). */
static double epoch_uniform(uint64_t seed, int64_t step) {
    uint64_t z = seed + ((uint64_t)step + 1u) * GOLDEN;
    z = (z ^ (z >> 30)) * MIX1;
    z = (z ^ (z >> 27)) * MIX2;
    z = z ^ (z >> 31);
    return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}

static double sign_deadband(double s, double c, double tan_db) {
    if (c > 0.0 && fabs(s) <= tan_db * c) return 0.0;
    if (s > 0.0) return 1.0;
    if (s < 0.0) return -1.0;
    return c < 0.0 ? 1.0 : 0.0;
}

/* The four inputs into x[0..3]; returns the distance. */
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
        x[0] = k_atan2(ps, pc) / pr->angle_div;
        x[1] = k_atan2(ts, tc) / pr->angle_div;
        x[2] = k_atan2(rs, rc) / pr->angle_div;
        x[3] = d / pr->dist_div;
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
            h[j] = k_tanh(s);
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
        if (pr->mem == MEM_JORDAN) for (int64_t k = 0; k < n_rot; k++) mem[k] = k_tanh(a[k]);
    }
}

/* Yaw about u, pitch about the new r, roll about the new f, each applied when the architecture
 * has it (yaw always); then Gram-Schmidt. */
static void rotate(double *f, double *u, double *r, double yaw, double pitch, double roll, const params_t *pr) {
    double s, c;
    k_sincos(yaw, &s, &c);
    for (int i = 0; i < 3; i++) { double fi = f[i], ri = r[i]; f[i] = c * fi + s * ri; r[i] = c * ri - s * fi; }
    if (pr->pitch) {
        k_sincos(pitch, &s, &c);
        for (int i = 0; i < 3; i++) { double fi = f[i], ui = u[i]; f[i] = c * fi + s * ui; u[i] = c * ui - s * fi; }
    }
    if (pr->roll) {
        k_sincos(roll, &s, &c);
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

/* Rotate by the activations a[0..n_rot-1] and move one step. */
static void fly(const double *a, double *p, double *f, double *u, double *r, const params_t *pr) {
    double yaw_out = k_tanh(a[0]), pitch_out = 0.0, roll_out = 0.0;
    if (pr->pitch) pitch_out = k_tanh(a[1]);
    if (pr->roll) roll_out = k_tanh(a[2]);
    double yaw = yaw_out * pr->maxrot, pitch = 0.0, roll = 0.0;
    if (pr->pitch) pitch = pitch_out * pr->maxrot;
    if (pr->roll) roll = roll_out * pr->maxrot + pr->coupling * yaw;
    rotate(f, u, r, yaw, pitch, roll, pr);
    for (int i = 0; i < 3; i++) p[i] += pr->speed * f[i];
}

static int outside_box(const double *p, const params_t *pr) {
    return p[0] < 0.0 || p[0] > pr->sx || p[1] < 0.0 || p[1] > pr->sy || p[2] < 0.0 || p[2] > pr->sz;
}

/* The initial frame for heading azimuth az: f = (sin az, 0, cos az), u = +Y, r = f x u. */
static void heading(double az, double *f, double *u, double *r) {
    double s, c;
    k_sincos(az, &s, &c);
    f[0] = s; f[1] = 0.0; f[2] = c;
    u[0] = 0.0; u[1] = 1.0; u[2] = 0.0;
    r[0] = -c; r[1] = 0.0; r[2] = s;
}

/* step.dist: |a - b|, summed x, y, z. */
static double dist3(const double *a, const double *b) {
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return sqrt(dx * dx + dy * dy + dz * dz);
}

/* step.flee: the target moves by its speed to the candidate farthest from the MAV at m; candidates
 * outside the box are skipped; none left: it stays. */
static void flee(double *tg, const double *m, const params_t *pr) {
    double ts = pr->target_speed, best = -1.0, bx = tg[0], by = tg[1], bz = tg[2];
    for (int64_t k = 0; k < pr->K; k++) {
        const double *fd = pr->flee_dirs + 3 * k;
        double cand[3] = {tg[0] + ts * fd[0], tg[1] + ts * fd[1], tg[2] + ts * fd[2]};
        if (outside_box(cand, pr)) continue;
        double dx = cand[0] - m[0], dy = cand[1] - m[1], dz = cand[2] - m[2];
        double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 > best) { best = d2; bx = cand[0]; by = cand[1]; bz = cand[2]; }
    }
    tg[0] = bx; tg[1] = by; tg[2] = bz;
}

/* ---- episode.py ---- */

/* run_single_episode (static and evasive): one MAV; returns its steps, sets ending, outcome and the
 * final distance to the target. */
static int32_t single_episode(const double *g, const double *p0, double az, const double *tg0, uint64_t seed,
                              const params_t *pr, int8_t *ending, int8_t *outcome, double *d_end) {
    double p[3] = {p0[0], p0[1], p0[2]}, tg[3] = {tg0[0], tg0[1], tg0[2]}, f[3], u[3], r[3];
    double x[8] = {0}, mem[16] = {0}, h[16] = {0}, a[8] = {0};
    int64_t n_rot = pr->n_rot, max_steps = pr->max_steps, n_moves = 0;
    int detected = 0;
    heading(az, f, u, r);
    *ending = FLYING;
    *outcome = FAIL;
    for (int64_t t = 0; t < max_steps; t++) {
        if (pr->kind == KIND_EVASIVE) { /* the target's turn, before the MAV */
            if (detected) flee(tg, p, pr);
            double ex = p[0] - tg[0], ey = p[1] - tg[1], ez = p[2] - tg[2];
            if (sqrt(ex * ex + ey * ey + ez * ez) > pr->det_radius) detected = 0;
            else if (!detected) detected = epoch_uniform(seed, t) < pr->det_prob;
        }
        double d = sense(p, f, u, r, tg, x, pr);
        network(g, x, mem, h, a, pr);
        if (a[n_rot] > 0.0) { /* the end unit: the epoch ends here, without moving */
            *ending = d <= pr->radius ? HIT : FIRED_AWAY;
            if (*ending == HIT) *outcome = SUCCESS;
            n_moves = t;
            break;
        }
        fly(a, p, f, u, r, pr);
        n_moves = t + 1;
        if (outside_box(p, pr)) { *ending = LEFT_BOX; break; }
        if (t + 1 >= max_steps) { *ending = OUT_OF_ENERGY; break; }
    }
    double ex = p[0] - tg[0], ey = p[1] - tg[1], ez = p[2] - tg[2];
    *d_end = sqrt(ex * ex + ey * ey + ez * ez);
    return (int32_t)n_moves;
}

/* run_team_episode (team): M MAVs; fills steps, ending and d_end (M,), returns the episode's outcome.
 * (The driver's evasive branch is not ported: the batch runs evasive episodes as single ones.) */
static int8_t team_episode(const double *g, const double *p0, const double *az, const double *tg0,
                           const params_t *pr, int32_t *steps, int8_t *ending, double *d_end) {
    int64_t M = pr->M, n_rot = pr->n_rot, max_steps = pr->max_steps;
    double pos[MAX_M][3], f[MAX_M][3], u[MAX_M][3], r[MAX_M][3], tg[3] = {tg0[0], tg0[1], tg0[2]};
    double x[MAX_M][8], mem[MAX_M][16], h[MAX_M][16], a[MAX_M][8];
    int64_t energy[MAX_M];
    int flying[MAX_M];
    for (int64_t m = 0; m < M; m++) {
        for (int i = 0; i < 3; i++) pos[m][i] = p0[3 * m + i];
        heading(az[m], f[m], u[m], r[m]);
        energy[m] = max_steps;
        flying[m] = 1;
        ending[m] = FLYING;
        steps[m] = 0;
        memset(x[m], 0, sizeof x[m]); memset(mem[m], 0, sizeof mem[m]);
        memset(h[m], 0, sizeof h[m]); memset(a[m], 0, sizeof a[m]);
    }
    int damaged = 0;
    int64_t damaged_at = 0, n_flying = M, t = 0;
    int8_t outcome = FAIL;
    while (t < max_steps && n_flying > 0 && outcome != SUCCESS) {
        if (damaged && t - damaged_at >= pr->damage_steps) damaged = 0; /* the target's turn */
        /* 1. sense and 2. think, all MAVs on the state at the start of the step */
        for (int64_t m = 0; m < M; m++) {
            if (!flying[m]) continue;
            sense(pos[m], f[m], u[m], r[m], tg, x[m], pr);
            x[m][4] = damaged ? 1.0 : 0.0;
            double near = 0.0;
            for (int64_t q = 0; q < M; q++) {
                if (q != m && flying[q] && dist3(pos[m], pos[q]) <= pr->team_r) { near = 1.0; break; }
            }
            x[m][5] = near;
            network(g, x[m], mem[m], h[m], a[m], pr);
        }
        /* the end unit, in MAV order; then rotate, move, energy, checks */
        for (int64_t m = 0; m < M; m++) {
            if (!flying[m]) continue;
            if (a[m][n_rot] > 0.0) {
                double d = dist3(pos[m], tg);
                d_end[m] = d;
                flying[m] = 0;
                n_flying -= 1;
                steps[m] = (int32_t)t;
                if (d <= pr->radius) {
                    ending[m] = HIT;
                    if (damaged) outcome = SUCCESS;
                    else { damaged = 1; damaged_at = t; outcome = HALF_SUCCESS; }
                } else {
                    ending[m] = FIRED_AWAY;
                }
                continue;
            }
            fly(a[m], pos[m], f[m], u[m], r[m], pr);
            energy[m] -= 1;
            if (outside_box(pos[m], pr)) ending[m] = LEFT_BOX;
            else if (energy[m] <= 0) ending[m] = OUT_OF_ENERGY;
            else continue;
            flying[m] = 0;
            n_flying -= 1;
            steps[m] = (int32_t)(t + 1);
            d_end[m] = dist3(pos[m], tg);
        }
        t += 1;
    }
    for (int64_t m = 0; m < M; m++) {
        if (flying[m]) { steps[m] = (int32_t)t; d_end[m] = dist3(pos[m], tg); }
    }
    return outcome;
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
    int64_t *hd = read_n(fh, 16 * sizeof(int64_t));
    double *fp = read_n(fh, 15 * sizeof(double));
    int64_t P = hd[1], E = hd[2], M = hd[3], G = hd[4], K = hd[5], repeats = hd[15];
    params_t pr = {hd[0], M, K, hd[6], hd[7], hd[8], hd[9], hd[10], hd[11], hd[12], hd[13], hd[14],
                   fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6], fp[7], fp[8], fp[9], fp[10],
                   fp[11], fp[12], fp[13], fp[14], NULL};
    if (M < 1 || M > MAX_M || K > MAX_K || pr.n_in > 8 || pr.n_rot + 1 > 8 || pr.n_hid > 16 || pr.n_rot > 16 ||
        (pr.kind != KIND_TEAM && M != 1) || (pr.kind == KIND_TEAM && pr.n_in < 6)) {
        fprintf(stderr, "unsupported sizes\n");
        return 2;
    }
    double *genomes = read_n(fh, P * G * sizeof(double));
    double *dirs = read_n(fh, K * 3 * sizeof(double));
    double *pos = read_n(fh, E * M * 3 * sizeof(double));
    double *az = read_n(fh, E * M * sizeof(double));
    double *tg = read_n(fh, E * 3 * sizeof(double));
    uint64_t *seeds = read_n(fh, E * sizeof(uint64_t));
    fclose(fh);
    pr.flee_dirs = dirs;
    int32_t *steps = calloc(P * E * M, sizeof(int32_t));
    int8_t *ending = calloc(P * E * M, 1);
    int8_t *outcome = calloc(P * E, 1);
    double *d_end = calloc(P * E * M, sizeof(double));
    double best = 1e300;
    int64_t total = 0;
    for (int64_t rep = 0; rep < repeats; rep++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
        total = 0;
        for (int64_t k = 0; k < P * E; k++) {
            int64_t i = k / E, e = k % E;
            if (pr.kind == KIND_TEAM) {
                outcome[k] = team_episode(genomes + i * G, pos + e * M * 3, az + e * M, tg + e * 3, &pr,
                                          steps + k * M, ending + k * M, d_end + k * M);
            } else {
                steps[k] = single_episode(genomes + i * G, pos + e * 3, az[e], tg + e * 3, seeds[e], &pr,
                                          ending + k, outcome + k, d_end + k);
            }
            for (int64_t m = 0; m < M; m++) total += steps[k * M + m];
        }
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
        double s = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        if (s < best) best = s;
    }
    FILE *out = fopen(argv[2], "wb");
    fwrite(d_end, sizeof(double), P * E * M, out);
    fwrite(steps, sizeof(int32_t), P * E * M, out);
    fwrite(ending, 1, P * E * M, out);
    fwrite(outcome, 1, P * E, out);
    fclose(out);
    printf("%lld %.9f %.1f\n", (long long)total, best, total / best);
    return 0;
}
