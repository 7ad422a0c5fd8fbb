/* batch_driver.c: run a generated controller over many independent lanes per call.
 *
 * Built by cdmgen.verify.compile into the verification module, with the strict flags, from
 * -DCDMGEN_NAME=<name> -DCDMGEN_HEADER='"<name>.h"' -DCDMGEN_NR=<NR> -DCDMGEN_NY=<NY>
 * -DCDMGEN_NU=<NU>. Lane l owns s[l]; the signal arrays are lane-minor ("structure of
 * arrays"): ref[i * n + l] is reference i of lane l, likewise meas[] and cmd[] (and hold[]
 * of the reset), so numpy arrays of shape (signals, lanes) pass without a copy. Each lane
 * is exactly one call of the generated function: the batch adds no arithmetic.
 * name_batch_run runs whole blocks of closed-loop steps (the float64 plant included, in the
 * order of name_batch_affine) and records what the reference needs to replay them.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include CDMGEN_HEADER

#define CDMGEN_CAT2(a, b) a##b
#define CDMGEN_CAT(a, b) CDMGEN_CAT2(a, b)
#define CDMGEN_FN(suffix) CDMGEN_CAT(CDMGEN_NAME, suffix)

typedef CDMGEN_FN(_real_t) cdmgen_batch_real_t;
typedef CDMGEN_FN(_state_t) cdmgen_batch_state_t;

#define CDMGEN_BUF(n) (((n) > 0) ? (n) : 1)

void CDMGEN_FN(_batch_init)(cdmgen_batch_state_t *s, size_t n);
void CDMGEN_FN(_batch_step)(cdmgen_batch_state_t *s, size_t n, const cdmgen_batch_real_t *ref,
                            const cdmgen_batch_real_t *meas, cdmgen_batch_real_t *cmd);
void CDMGEN_FN(_batch_reset)(cdmgen_batch_state_t *s, size_t n, const uint8_t *lanes,
                             const cdmgen_batch_real_t *hold, const cdmgen_batch_real_t *ref,
                             const cdmgen_batch_real_t *meas, int *codes);

void CDMGEN_FN(_batch_advance)(cdmgen_batch_state_t *s, size_t n, const cdmgen_batch_real_t *v,
                               cdmgen_batch_real_t *cmd, unsigned char *rec,
                               size_t rec_stride);

void CDMGEN_FN(_batch_init)(cdmgen_batch_state_t *s, size_t n)
{
    size_t l;
    for (l = 0u; l < n; ++l) {
        CDMGEN_FN(_init)(&s[l]);
    }
}

static void cdmgen_batch_gather(cdmgen_batch_real_t *r, cdmgen_batch_real_t *m,
                                const cdmgen_batch_real_t *ref,
                                const cdmgen_batch_real_t *meas, size_t n, size_t l)
{
    int i;
    for (i = 0; i < CDMGEN_NR; ++i) {
        r[i] = ref[(size_t)i * n + l];
    }
    for (i = 0; i < CDMGEN_NY; ++i) {
        m[i] = meas[(size_t)i * n + l];
    }
}

void CDMGEN_FN(_batch_step)(cdmgen_batch_state_t *s, size_t n, const cdmgen_batch_real_t *ref,
                            const cdmgen_batch_real_t *meas, cdmgen_batch_real_t *cmd)
{
    cdmgen_batch_real_t r[CDMGEN_BUF(CDMGEN_NR)];
    cdmgen_batch_real_t m[CDMGEN_BUF(CDMGEN_NY)];
    cdmgen_batch_real_t c[CDMGEN_BUF(CDMGEN_NU)];
    size_t l, j;
    r[0] = m[0] = c[0] = 0;
    for (l = 0u; l < n; ++l) {
        cdmgen_batch_gather(r, m, ref, meas, n, l);
        CDMGEN_FN(_step)(&s[l], r, m, c);
        for (j = 0u; j < (size_t)CDMGEN_NU; ++j) {
            cmd[j * n + l] = c[j];
        }
    }
}

/* One step of every lane, in place, recorded word by word (cdmgen.verify.sup_lanes): s[l]
 * steps on v (nv, n) lanes-last, [ref; meas] as the step reads them (v[i * n + l]); its
 * commands go to cmd (nu, n); then its whole state, read as sizeof(name_state_t) /
 * sizeof(name_real_t) words of sizeof(name_real_t) bytes each, is transposed into rec: word
 * w of lane l at byte (w * rec_stride + l) * sizeof(name_real_t) (rec_stride in words: the
 * records of many steps interleave). The batch reference replays from those words. Each
 * lane is exactly one call of the generated function. */
void CDMGEN_FN(_batch_advance)(cdmgen_batch_state_t *s, size_t n, const cdmgen_batch_real_t *v,
                               cdmgen_batch_real_t *cmd, unsigned char *rec,
                               size_t rec_stride)
{
    cdmgen_batch_real_t r[CDMGEN_BUF(CDMGEN_NR)];
    cdmgen_batch_real_t m[CDMGEN_BUF(CDMGEN_NY)];
    cdmgen_batch_real_t c[CDMGEN_BUF(CDMGEN_NU)];
    const cdmgen_batch_real_t *meas = v + (size_t)CDMGEN_NR * n;
    const size_t ws = sizeof(cdmgen_batch_real_t);
    const size_t nw = sizeof(cdmgen_batch_state_t) / sizeof(cdmgen_batch_real_t);
    size_t l, j, w;
    r[0] = m[0] = c[0] = 0;
    for (l = 0u; l < n; ++l) {
        const unsigned char *b = (const unsigned char *)&s[l];
        cdmgen_batch_gather(r, m, v, meas, n, l);
        CDMGEN_FN(_step)(&s[l], r, m, c);
        for (j = 0u; j < (size_t)CDMGEN_NU; ++j) {
            cmd[j * n + l] = c[j];
        }
        for (w = 0u; w < nw; ++w) {
            (void)memcpy(rec + (w * rec_stride + l) * ws, b + w * ws, ws);
        }
    }
}

void CDMGEN_FN(_batch_reset)(cdmgen_batch_state_t *s, size_t n, const uint8_t *lanes,
                             const cdmgen_batch_real_t *hold, const cdmgen_batch_real_t *ref,
                             const cdmgen_batch_real_t *meas, int *codes)
{
    cdmgen_batch_real_t r[CDMGEN_BUF(CDMGEN_NR)];
    cdmgen_batch_real_t m[CDMGEN_BUF(CDMGEN_NY)];
    cdmgen_batch_real_t h[CDMGEN_BUF(CDMGEN_NU)];
    size_t l, j;
    r[0] = m[0] = h[0] = 0;
    for (l = 0u; l < n; ++l) {
        codes[l] = 0;
        if (lanes[l] == 0u) {
            continue;
        }
        cdmgen_batch_gather(r, m, ref, meas, n, l);
        for (j = 0u; j < (size_t)CDMGEN_NU; ++j) {
            h[j] = hold[j * n + l];
        }
        codes[l] = CDMGEN_FN(_reset)(&s[l], h, r, m);
    }
}

/* Lanes-last plant rows (cdmgen.verify.mission_lanes): out[i * n + l] = sum_j m[i][j][l]
 * z[j * n + l] for rows i and lanes l, each lane's row summed left to right from the j = 0
 * product; m is (rows, k, n) lanes-last (one matrix per lane: m[(i * k + j) * n + l]) or,
 * with per_lane == 0, one (rows, k) row-major matrix shared by every lane. The loops over
 * the lanes are contiguous (vectorised) and reorder no lane's operations; -ffp-contract=off
 * keeps every product and sum separately rounded, as numpy computes them. */
void CDMGEN_FN(_batch_rows)(size_t n, int rows, int k, const double *m, int per_lane,
                            const double *z, double *out);

void CDMGEN_FN(_batch_rows)(size_t n, int rows, int k, const double *m, int per_lane,
                            const double *z, double *out)
{
    int i, j;
    size_t l;
    for (i = 0; i < rows; ++i) {
        double *restrict o = out + (size_t)i * n;
        if (k <= 0) {
            for (l = 0u; l < n; ++l) {
                o[l] = 0.0;
            }
        } else if (per_lane != 0) {
            const double *restrict mi = m + (size_t)i * (size_t)k * n;
            for (l = 0u; l < n; ++l) {
                o[l] = mi[l] * z[l];
            }
            for (j = 1; j < k; ++j) {
                const double *restrict mij = mi + (size_t)j * n;
                const double *restrict zj = z + (size_t)j * n;
                for (l = 0u; l < n; ++l) {
                    o[l] = o[l] + mij[l] * zj[l];
                }
            }
        } else {
            const double *mi = m + (size_t)i * (size_t)k;
            const double m0 = mi[0];
            for (l = 0u; l < n; ++l) {
                o[l] = m0 * z[l];
            }
            for (j = 1; j < k; ++j) {
                const double mj = mi[j];
                const double *restrict zj = z + (size_t)j * n;
                for (l = 0u; l < n; ++l) {
                    o[l] = o[l] + mj * zj[l];
                }
            }
        }
    }
}

/* The interpolated plant step of cdmgen.verify.mission_lanes.FamilyLanes: out[i * n + l] =
 * a + w[l] * b, with a and b the lanes-last row sums of name_batch_rows over base and slope
 * (rows, k, n), each from the j = 0 product left to right; b * w rounded, then added to a
 * (the order of the numpy twin: a; b; b *= w; a += b). k >= 1. */
void CDMGEN_FN(_batch_blend)(size_t n, int rows, int k, const double *base,
                             const double *slope, const double *w, const double *z,
                             double *out);

#define CDMGEN_CHUNK 256u

void CDMGEN_FN(_batch_blend)(size_t n, int rows, int k, const double *base,
                             const double *slope, const double *w, const double *z,
                             double *out)
{
    double acc_a[CDMGEN_CHUNK], acc_b[CDMGEN_CHUNK];
    int i, j;
    size_t l0, q, m;
    for (i = 0; i < rows && k > 0; ++i) {
        const double *bi = base + (size_t)i * (size_t)k * n;
        const double *si = slope + (size_t)i * (size_t)k * n;
        for (l0 = 0u; l0 < n; l0 += CDMGEN_CHUNK) {
            m = (n - l0 < CDMGEN_CHUNK) ? n - l0 : CDMGEN_CHUNK;
            for (q = 0u; q < m; ++q) {
                acc_a[q] = bi[l0 + q] * z[l0 + q];
                acc_b[q] = si[l0 + q] * z[l0 + q];
            }
            for (j = 1; j < k; ++j) {
                const double *restrict bij = bi + (size_t)j * n + l0;
                const double *restrict sij = si + (size_t)j * n + l0;
                const double *restrict zj = z + (size_t)j * n + l0;
                for (q = 0u; q < m; ++q) {
                    acc_a[q] = acc_a[q] + bij[q] * zj[q];
                    acc_b[q] = acc_b[q] + sij[q] * zj[q];
                }
            }
            for (q = 0u; q < m; ++q) {
                out[(size_t)i * n + l0 + q] = acc_a[q] + acc_b[q] * w[l0 + q];
            }
        }
    }
}

/* The servos of cdmgen.verify.mission_envlanes.EnvLanes over one frame, lanes last. s is
 * (2k, n): the k servo outputs y, then their k rates v. Per sub-step j (sub of them) the
 * states are written to hist rows j * 2k .. j * 2k + 2k - 1, then each servo i steps its
 * exact ZOH (coef is 6 x k: a11, a12, b1, a21, a22, b2) from its input u[i]:
 * yn = a11 y; yn += a12 v; yn += b1 u; vn = a21 y; vn += a22 v; vn += b2 u; and, when
 * limited, the rate limit of cdmgen.plant.actuators.limit (acting[l] = 1 where it clips):
 * v = clip(vn, -rate, rate); d = clip(yn - y, -rh, rh); y = y + d (rh = rate * h, infinite
 * rates included). The order of the numpy twin (EnvLanes._servos); -ffp-contract=off. */
void CDMGEN_FN(_batch_servos)(size_t n, int k, int sub, int limited, const double *coef,
                              const double *rate, const double *rh, const double *u,
                              double *s, double *hist, unsigned char *acting);

void CDMGEN_FN(_batch_servos)(size_t n, int k, int sub, int limited, const double *coef,
                              const double *rate, const double *rh, const double *u,
                              double *s, double *hist, unsigned char *acting)
{
    int i, j;
    size_t l;
    const size_t kk = (size_t)k;
    for (j = 0; j < sub; ++j) {
        double *hj = hist + (size_t)j * 2u * kk * n;
        for (i = 0; i < k; ++i) {
            const size_t ii = (size_t)i;
            const double a11 = coef[ii], a12 = coef[kk + ii], b1 = coef[2u * kk + ii];
            const double a21 = coef[3u * kk + ii], a22 = coef[4u * kk + ii];
            const double b2 = coef[5u * kk + ii];
            const double r = rate[ii], q = rh[ii];
            double *restrict y = s + ii * n;
            double *restrict v = s + (kk + ii) * n;
            double *restrict hy = hj + ii * n;
            double *restrict hv = hj + (kk + ii) * n;
            const double *restrict ui = u + ii * n;
            for (l = 0u; l < n; ++l) {
                const double y0 = y[l], v0 = v[l];
                double yn, vn, d;
                hy[l] = y0;
                hv[l] = v0;
                yn = a11 * y0;
                yn = yn + a12 * v0;
                yn = yn + b1 * ui[l];
                vn = a21 * y0;
                vn = vn + a22 * v0;
                vn = vn + b2 * ui[l];
                if (limited != 0) {
                    d = yn - y0;
                    if (vn > r || vn < -r || d > q || d < -q) {
                        acting[l] = 1u;
                    }
                    vn = (vn < -r) ? -r : ((vn > r) ? r : vn);
                    d = (d < -q) ? -q : ((d > q) ? q : d);
                    yn = y0 + d;
                }
                y[l] = yn;
                v[l] = vn;
            }
        }
    }
}

/* The float64 plants of the lanes: out[i * n + l] = sum_j m_l[i][j] z[j * n + l], summed left
 * to right from the j = 0 product (the order of cdmgen.verify.plant.affine), for rows i and
 * lanes l; m_l = m + l * lane_stride is lane l's row-major (rows x k) matrix (lane_stride 0:
 * one matrix shared by every lane). Compiled with -ffp-contract=off: no fused multiply-add. */
void CDMGEN_FN(_batch_affine)(size_t n, int rows, int k, const double *m, size_t lane_stride,
                              const double *z, double *out);

#define CDMGEN_AFFINE_MAX 64

/* One lane: out[i] = sum_j ml[i][j] zl[j] for rows i, each row left to right from the j = 0
 * product; four rows at a time (four independent chains in registers). */
static void cdmgen_affine_lane(int rows, int k, const double *ml, const double *zl,
                               double *out)
{
    int i = 0, j;
    const size_t ks = (k > 0) ? (size_t)k : 0u;
    if (k <= 0) {
        for (i = 0; i < rows; ++i) {
            out[i] = 0.0;
        }
        return;
    }
    for (; i + 4 <= rows; i += 4) {
        const double *r0 = ml + (size_t)i * ks;
        const double *r1 = r0 + ks, *r2 = r1 + ks, *r3 = r2 + ks;
        double a0 = r0[0] * zl[0], a1 = r1[0] * zl[0], a2 = r2[0] * zl[0];
        double a3 = r3[0] * zl[0];
        for (j = 1; j < k; ++j) {
            const double zj = zl[j];
            a0 = a0 + r0[j] * zj;
            a1 = a1 + r1[j] * zj;
            a2 = a2 + r2[j] * zj;
            a3 = a3 + r3[j] * zj;
        }
        out[i] = a0;
        out[i + 1] = a1;
        out[i + 2] = a2;
        out[i + 3] = a3;
    }
    for (; i < rows; ++i) {
        const double *row = ml + (size_t)i * ks;
        double a = row[0] * zl[0];
        for (j = 1; j < k; ++j) {
            a = a + row[j] * zl[j];
        }
        out[i] = a;
    }
}

void CDMGEN_FN(_batch_affine)(size_t n, int rows, int k, const double *m, size_t lane_stride,
                              const double *z, double *out)
{
    double zl[CDMGEN_AFFINE_MAX], acc[CDMGEN_AFFINE_MAX];
    size_t l;
    int i, j;
    for (l = 0u; l < n; ++l) {
        const double *ml = m + l * lane_stride;
        if (k <= CDMGEN_AFFINE_MAX && rows <= CDMGEN_AFFINE_MAX) {
            for (j = 0; j < k; ++j) {
                zl[j] = z[(size_t)j * n + l];
            }
            cdmgen_affine_lane(rows, k, ml, zl, acc);
            for (i = 0; i < rows; ++i) {
                out[(size_t)i * n + l] = acc[i];
            }
        } else if (k <= 0) {
            for (i = 0; i < rows; ++i) {
                out[(size_t)i * n + l] = 0.0;
            }
        } else {
            for (i = 0; i < rows; ++i) {
                const double *row = ml + (size_t)i * (size_t)k;
                double a = row[0] * z[l];
                for (j = 1; j < k; ++j) {
                    a = a + row[j] * z[(size_t)j * n + l];
                }
                out[(size_t)i * n + l] = a;
            }
        }
    }
}

/* Blocks of closed-loop steps, every lane in C: per lane and step, as cdmgen.verify.batch.run
 * does it step by step (and cdmgen.verify.loop.simulate for one run):
 *   y = [C D] [xp; u_held] (rows of the plant's outputs, name_batch_affine's order);
 *   ref[i] = (real) the reference of the lane's group, meas[i] = (real) y[meas_pos[i]];
 *   name_step; applied = (double) cmd, or, with a computation delay, the pending command
 *   (pending becomes cmd);
 *   u = dist (the lane's group), u[u_index[j]] = u[u_index[j]] + applied[j];
 *   xp = [Phi Gamma] [xp; u].
 * The lanes run in tiles of CDMGEN_TILE: a tile's plants and states stay in the cache over the
 * block, and the plant's row sums run across the tile's lanes at once (each lane's sum still
 * left to right from the j = 0 product: lanes are independent, so the loop over lanes is
 * vectorised without reordering any lane's operations; -ffp-contract=off keeps every
 * product and sum separately rounded). The plant matrices are tile-interleaved: with
 * out_tile != 0, out_m[tile * out_tile + (i * k + j) * CDMGEN_TILE + q] is row i, column j of
 * lane tile * CDMGEN_TILE + q (lanes past n padded with zeros); out_tile == 0: one (rows x k)
 * row-major matrix shared by every lane; likewise upd_m (np x k) with upd_tile.
 * z (np + mp, n) is [xp; u_held] of every lane, pending (nu, n) the delayed commands (NULL
 * without delay); both are read and written. ref is (steps, nr, ref_groups), dist (steps, mp,
 * dist_groups): lane l uses group l / (n / groups). Recorded per step k and lane l (arrays
 * (steps, ., n), lanes last): the inputs v_rec = [ref; meas] as the step read them, the
 * commands cmd_rec, the whole state after the step s_rec[k * n + l] and the plant outputs
 * y_rec[rec_pos[r]]. Only lanes l_begin <= l < l_end are run (separate ranges may run in
 * separate threads: they share no data); l_begin is a multiple of CDMGEN_TILE. Returns 0, or
 * -1 (nothing run) when the plant is larger than CDMGEN_AFFINE_MAX, an index or the lane
 * range is out of range or the groups do not divide the lanes. */
int CDMGEN_FN(_batch_run)(cdmgen_batch_state_t *s, size_t n, int steps, int np_, int mp,
                          int rows, const double *out_m, size_t out_tile,
                          const double *upd_m, size_t upd_tile, double *z, double *pending,
                          const int *u_index, const int *meas_pos, int nrec,
                          const int *rec_pos, const double *ref, size_t ref_groups,
                          const double *dist, size_t dist_groups,
                          cdmgen_batch_real_t *v_rec, cdmgen_batch_real_t *cmd_rec,
                          cdmgen_batch_state_t *s_rec, double *y_rec, size_t l_begin,
                          size_t l_end);

#define CDMGEN_TILE 32u
#define CDMGEN_TQ ((int)CDMGEN_TILE)

typedef double cdmgen_tile_t[CDMGEN_TILE];

/* out[i][q] = sum_j m[i][j][q] zt[j][q] (tile-interleaved matrices, one per lane), each lane's
 * row summed left to right from the j = 0 product; k >= 1. */
static void cdmgen_tile_rows(int rows, int k, const double *restrict m,
                             const double *restrict zt, double *restrict out)
{
    int i, j;
    size_t q;
    for (i = 0; i < rows; ++i) {
        const double *restrict mi = m + (size_t)i * (size_t)k * CDMGEN_TILE;
        double acc[CDMGEN_TILE];
        for (q = 0; q < CDMGEN_TILE; ++q) {
            acc[q] = mi[q] * zt[q];
        }
        for (j = 1; j < k; ++j) {
            const double *restrict mij = mi + (size_t)j * CDMGEN_TILE;
            for (q = 0; q < CDMGEN_TILE; ++q) {
                acc[q] = acc[q] + mij[q] * zt[(size_t)j * CDMGEN_TILE + q];
            }
        }
        for (q = 0; q < CDMGEN_TILE; ++q) {
            out[(size_t)i * CDMGEN_TILE + q] = acc[q];
        }
    }
}

/* The same with one (rows x k) row-major matrix shared by every lane. */
static void cdmgen_tile_rows_shared(int rows, int k, const double *restrict m,
                                    const double *restrict zt, double *restrict out)
{
    int i, j;
    size_t q;
    for (i = 0; i < rows; ++i) {
        const double *restrict mi = m + (size_t)i * (size_t)k;
        double acc[CDMGEN_TILE];
        const double m0 = mi[0];
        for (q = 0; q < CDMGEN_TILE; ++q) {
            acc[q] = m0 * zt[q];
        }
        for (j = 1; j < k; ++j) {
            const double mj = mi[j];
            for (q = 0; q < CDMGEN_TILE; ++q) {
                acc[q] = acc[q] + mj * zt[(size_t)j * CDMGEN_TILE + q];
            }
        }
        for (q = 0; q < CDMGEN_TILE; ++q) {
            out[(size_t)i * CDMGEN_TILE + q] = acc[q];
        }
    }
}

static void cdmgen_tile_map(int rows, int k, const double *m, size_t tile_stride, size_t tile,
                            const double *zt, double *out)
{
    int i;
    size_t q;
    if (k <= 0) {
        for (i = 0; i < rows; ++i) {
            for (q = 0; q < CDMGEN_TILE; ++q) {
                out[(size_t)i * CDMGEN_TILE + q] = 0.0;
            }
        }
    } else if (tile_stride == 0u) {
        cdmgen_tile_rows_shared(rows, k, m, zt, out);
    } else {
        cdmgen_tile_rows(rows, k, m + tile * tile_stride, zt, out);
    }
}

int CDMGEN_FN(_batch_run)(cdmgen_batch_state_t *s, size_t n, int steps, int np_, int mp,
                          int rows, const double *out_m, size_t out_tile,
                          const double *upd_m, size_t upd_tile, double *z, double *pending,
                          const int *u_index, const int *meas_pos, int nrec,
                          const int *rec_pos, const double *ref, size_t ref_groups,
                          const double *dist, size_t dist_groups,
                          cdmgen_batch_real_t *v_rec, cdmgen_batch_real_t *cmd_rec,
                          cdmgen_batch_state_t *s_rec, double *y_rec, size_t l_begin,
                          size_t l_end)
{
    const int k = np_ + mp;
    const size_t nv = (size_t)CDMGEN_NR + (size_t)CDMGEN_NY;
    cdmgen_tile_t zt[CDMGEN_AFFINE_MAX], y[CDMGEN_AFFINE_MAX], xn[CDMGEN_AFFINE_MAX];
    cdmgen_tile_t applied[CDMGEN_BUF(CDMGEN_NU)];
    size_t gref[CDMGEN_TILE], gdist[CDMGEN_TILE];
    cdmgen_batch_real_t r[CDMGEN_BUF(CDMGEN_NR)];
    cdmgen_batch_real_t m[CDMGEN_BUF(CDMGEN_NY)];
    cdmgen_batch_real_t c[CDMGEN_BUF(CDMGEN_NU)];
    size_t l0, rg, dg;
    int i, j, t, q;
    if (np_ < 0 || mp < 0 || k > CDMGEN_AFFINE_MAX || rows < 0 || rows > CDMGEN_AFFINE_MAX ||
            steps < 0 || nrec < 0 || ref_groups == 0u || dist_groups == 0u ||
            n % ref_groups != 0u || n % dist_groups != 0u || l_begin > l_end || l_end > n ||
            l_begin % CDMGEN_TILE != 0u) {
        return -1;
    }
    for (j = 0; j < CDMGEN_NU; ++j) {
        if (u_index[j] < 0 || u_index[j] >= mp) {
            return -1;
        }
    }
    for (i = 0; i < CDMGEN_NY; ++i) {
        if (meas_pos[i] < 0 || meas_pos[i] >= rows) {
            return -1;
        }
    }
    for (i = 0; i < nrec; ++i) {
        if (rec_pos[i] < 0 || rec_pos[i] >= rows) {
            return -1;
        }
    }
    rg = n / ref_groups;
    dg = n / dist_groups;
    r[0] = m[0] = c[0] = 0;
    for (l0 = l_begin; l0 < l_end; l0 += CDMGEN_TILE) {
        const size_t tile = l0 / CDMGEN_TILE;
        const int lt = (int)((l_end - l0 < CDMGEN_TILE) ? l_end - l0 : CDMGEN_TILE);
        for (q = 0; q < CDMGEN_TQ; ++q) {      /* lanes past the range: zero, never stored */
            const size_t l = l0 + (size_t)q;
            for (j = 0; j < k; ++j) {
                zt[j][q] = (q < lt) ? z[(size_t)j * n + l] : 0.0;
            }
            for (j = 0; j < CDMGEN_NU; ++j) {
                applied[j][q] = 0.0;
            }
            gref[q] = (q < lt) ? l / rg : 0u;
            gdist[q] = (q < lt) ? l / dg : 0u;
        }
        for (t = 0; t < steps; ++t) {
            const double *rt = ref + (size_t)t * (size_t)CDMGEN_NR * ref_groups;
            const double *dt = dist + (size_t)t * (size_t)mp * dist_groups;
            cdmgen_tile_map(rows, k, out_m, out_tile, tile, zt[0], y[0]);
            for (i = 0; i < nrec; ++i) {
                double *yr = y_rec + ((size_t)t * (size_t)nrec + (size_t)i) * n + l0;
                for (q = 0; q < lt; ++q) {
                    yr[q] = y[rec_pos[i]][q];
                }
            }
            for (q = 0; q < lt; ++q) {
                const size_t l = l0 + (size_t)q;
                const size_t base = (size_t)t * n + l;
                for (i = 0; i < CDMGEN_NR; ++i) {
                    r[i] = (cdmgen_batch_real_t)rt[(size_t)i * ref_groups + gref[q]];
                    v_rec[((size_t)t * nv + (size_t)i) * n + l] = r[i];
                }
                for (i = 0; i < CDMGEN_NY; ++i) {
                    m[i] = (cdmgen_batch_real_t)y[meas_pos[i]][q];
                    v_rec[((size_t)t * nv + (size_t)CDMGEN_NR + (size_t)i) * n + l] = m[i];
                }
                /* the step runs on its record (a copy of the state before it): no wide
                 * reload of the fields it has just stored */
                s_rec[base] = (t == 0) ? s[l] : s_rec[base - n];
                CDMGEN_FN(_step)(&s_rec[base], r, m, c);
                for (j = 0; j < CDMGEN_NU; ++j) {
                    cmd_rec[((size_t)t * (size_t)CDMGEN_NU + (size_t)j) * n + l] = c[j];
                    if (pending != NULL) {
                        applied[j][q] = pending[(size_t)j * n + l];
                        pending[(size_t)j * n + l] = (double)c[j];
                    } else {
                        applied[j][q] = (double)c[j];
                    }
                }
            }
            for (i = 0; i < mp; ++i) {
                const double *di = dt + (size_t)i * dist_groups;
                for (q = 0; q < CDMGEN_TQ; ++q) {
                    zt[np_ + i][q] = di[gdist[q]];
                }
            }
            for (j = 0; j < CDMGEN_NU; ++j) {
                const int p = np_ + u_index[j];
                for (q = 0; q < CDMGEN_TQ; ++q) {
                    zt[p][q] = zt[p][q] + applied[j][q];
                }
            }
            cdmgen_tile_map(np_, k, upd_m, upd_tile, tile, zt[0], xn[0]);
            for (i = 0; i < np_; ++i) {
                for (q = 0; q < CDMGEN_TQ; ++q) {
                    zt[i][q] = xn[i][q];
                }
            }
        }
        for (q = 0; q < lt; ++q) {
            for (j = 0; j < k; ++j) {
                z[(size_t)j * n + l0 + (size_t)q] = zt[j][q];
            }
            if (steps > 0) {
                s[l0 + (size_t)q] = s_rec[(size_t)(steps - 1) * n + l0 + (size_t)q];
            }
        }
    }
    return 0;
}
