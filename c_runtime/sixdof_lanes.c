/* sixdof_lanes.c: the nonlinear 6-DOF R-50 of cdmgen.plant.sixdof over many lanes.
 *
 * The compiled twin of cdmgen.verify.mission_vehicle.SixDofPlant's numpy path (the batch
 * mission's plant): one controller period of every lane (the servos' exact sub-steps with
 * their rate limits, classical RK4 sub-steps of cdmgen.plant.sixdof.rates with the inputs
 * sampled at every half sub-step, the quaternion renormalised), and the ZYX Euler angles of
 * the attitude. Every expression is the Python one, operand for operand and in the same
 * order; the file is compiled with -ffp-contract=off (every product and sum rounded on its
 * own) and calls the C library's sqrt, atan2 and asin, as Python's math module does, so a
 * lane here equals the numpy lane and the single run of Python floats bit for bit (a test
 * compares them). Arrays are lanes-last (row i of lane l at [i * n + l]).
 *
 * Built once per process by cdmgen.verify.sixdof_c into its own cffi module, with the
 * generated C's strict flags and -DCDMGEN_NAME=cdmgen: the functions are
 * cdmgen_sixdof_period and cdmgen_sixdof_attitude.
 */
#include <float.h>
#include <math.h>
#include <stddef.h>

#define CDMGEN_CAT2(a, b) a##b
#define CDMGEN_CAT(a, b) CDMGEN_CAT2(a, b)
#define CDMGEN_FN(suffix) CDMGEN_CAT(CDMGEN_NAME, suffix)

/* The parameter rows of par[] (cdmgen.verify.mission_vehicle.SIXDOF_PARAMETERS). */
enum {
    P_G, P_LU, P_LV, P_LB, P_LW, P_MU, P_MV, P_MA, P_MW, P_MCOL, P_NV, P_NP, P_NW, P_NR,
    P_NRFB, P_NPED, P_NCOL, P_TAUF, P_TAUS, P_XU, P_XA, P_YV, P_YB, P_YPED, P_ZA, P_ZB, P_ZW,
    P_ZR, P_ZCOL, P_AB, P_AC, P_ALAT, P_ALON, P_BA, P_BD, P_BLAT, P_BLON, P_CLON, P_DLAT, P_KR,
    P_KRFB, P_COUNT
};

#define NX 18
#define NIN 4
/* at most this many servo sub-steps per period (cdmgen: 10) */
#define MAX_SUB 64

void CDMGEN_FN(_sixdof_period)(size_t n, const double *par, const double *gyro, int sub,
                               int rk_sub, double h_rk, int ns, const int *servo_in,
                               const double *servo_coef, double h_servo, double *sy,
                               double *sv, const double *cmd, const double *wind, double *x);
void CDMGEN_FN(_sixdof_attitude)(size_t n, const double *x, double *phi, double *theta,
                                 double *psi);

/* Lanes are stepped CH at a time, each expression a loop over them (vectorised; no lane's
 * operations are reordered). */
#define CH 16
#define FOR_Q for (q = 0; q < CH; ++q)

typedef double lanes_t[CH];

/* cdmgen.plant.sixdof.rates of CH lanes: s the 18 states, u the 4 inputs, wind or NULL. */
static void rates(const lanes_t *p, const double *gyro, const lanes_t *s, const lanes_t *u,
                  const lanes_t *wind, lanes_t *out)
{
    lanes_t ua, va, wa, r31, r32, r33, pd, qd, rd;
    int q;
    FOR_Q {
        ua[q] = s[7][q];
        va[q] = s[8][q];
        wa[q] = s[9][q];
    }
    if (wind != NULL) {
        FOR_Q {
            ua[q] = s[7][q] - wind[0][q];
            va[q] = s[8][q] - wind[1][q];
            wa[q] = s[9][q] - wind[2][q];
        }
    }
    FOR_Q {
        const double q0 = s[3][q], q1 = s[4][q], q2 = s[5][q], q3 = s[6][q];
        const double uu = s[7][q], vv = s[8][q], ww = s[9][q];
        const double r11 = 1.0 - 2.0 * (q2 * q2 + q3 * q3);
        const double r12 = 2.0 * (q1 * q2 - q0 * q3);
        const double r13 = 2.0 * (q1 * q3 + q0 * q2);
        const double r21 = 2.0 * (q1 * q2 + q0 * q3);
        const double r22 = 1.0 - 2.0 * (q1 * q1 + q3 * q3);
        const double r23 = 2.0 * (q2 * q3 - q0 * q1);
        r31[q] = 2.0 * (q1 * q3 - q0 * q2);
        r32[q] = 2.0 * (q2 * q3 + q0 * q1);
        r33[q] = 1.0 - 2.0 * (q1 * q1 + q2 * q2);
        out[0][q] = r11 * uu + r12 * vv + r13 * ww;
        out[1][q] = r21 * uu + r22 * vv + r23 * ww;
        out[2][q] = r31[q] * uu + r32[q] * vv + r33[q] * ww;
    }
    FOR_Q {
        const double q0 = s[3][q], q1 = s[4][q], q2 = s[5][q], q3 = s[6][q];
        const double pp = s[10][q], qq = s[11][q], rr = s[12][q];
        out[3][q] = 0.5 * (-q1 * pp - q2 * qq - q3 * rr);
        out[4][q] = 0.5 * (q0 * pp + q2 * rr - q3 * qq);
        out[5][q] = 0.5 * (q0 * qq + q3 * pp - q1 * rr);
        out[6][q] = 0.5 * (q0 * rr + q1 * qq - q2 * pp);
    }
    FOR_Q {
        const double pp = s[10][q], rr = s[12][q], a = s[13][q], b = s[14][q];
        pd[q] = p[P_LU][q] * ua[q] + p[P_LV][q] * va[q] + p[P_LB][q] * b + p[P_LW][q] * wa[q];
        qd[q] = p[P_MU][q] * ua[q] + p[P_MV][q] * va[q] + p[P_MA][q] * a + p[P_MW][q] * wa[q]
                + p[P_MCOL][q] * u[3][q];
        rd[q] = p[P_NV][q] * va[q] + p[P_NP][q] * pp + p[P_NW][q] * wa[q] + p[P_NR][q] * rr
                + p[P_NRFB][q] * s[17][q] + p[P_NPED][q] * u[2][q] + p[P_NCOL][q] * u[3][q];
    }
    if (gyro != NULL) {
        FOR_Q {
            const double pp = s[10][q], qq = s[11][q], rr = s[12][q];
            pd[q] = pd[q] - gyro[0] * qq * rr;
            qd[q] = qd[q] - gyro[1] * pp * rr;
            rd[q] = rd[q] - gyro[2] * pp * qq;
        }
    }
    FOR_Q {
        const double g = p[P_G][q];
        const double uu = s[7][q], vv = s[8][q], ww = s[9][q];
        const double pp = s[10][q], qq = s[11][q], rr = s[12][q];
        const double a = s[13][q], b = s[14][q];
        out[7][q] = (rr * vv - qq * ww) + g * r31[q] + p[P_XU][q] * ua[q] + p[P_XA][q] * a;
        out[8][q] = (pp * ww - rr * uu) + g * r32[q] + p[P_YV][q] * va[q] + p[P_YB][q] * b
                    + p[P_YPED][q] * u[2][q];
        out[9][q] = (qq * uu - pp * vv) + g * (r33[q] - 1.0) + p[P_ZA][q] * a
                    + p[P_ZB][q] * b + p[P_ZW][q] * wa[q] + p[P_ZR][q] * rr
                    + p[P_ZCOL][q] * u[3][q];
        out[10][q] = pd[q];
        out[11][q] = qd[q];
        out[12][q] = rd[q];
    }
    FOR_Q {
        const double pp = s[10][q], qq = s[11][q];
        const double a = s[13][q], b = s[14][q], c = s[15][q], d = s[16][q];
        const double dlat = u[0][q], dlon = u[1][q];
        out[13][q] = (-a + p[P_AB][q] * b + p[P_AC][q] * c + p[P_ALAT][q] * dlat
                      + p[P_ALON][q] * dlon) / p[P_TAUF][q] - qq;
        out[14][q] = (-b + p[P_BA][q] * a + p[P_BD][q] * d + p[P_BLAT][q] * dlat
                      + p[P_BLON][q] * dlon) / p[P_TAUF][q] - pp;
        out[15][q] = (-c + p[P_CLON][q] * dlon) / p[P_TAUS][q] - qq;
        out[16][q] = (-d + p[P_DLAT][q] * dlat) / p[P_TAUS][q] - pp;
        out[17][q] = p[P_KR][q] * s[12][q] + p[P_KRFB][q] * s[17][q];
    }
}

/* One period of every lane (cdmgen.verify.mission_vehicle.SixDofPlant.advance):
 * par (P_COUNT, n) parameters; gyro NULL or the 3 omega x I omega coefficients;
 * sub servo sub-steps and rk_sub RK4 sub-steps of h_rk (sub == 2 rk_sub); ns servos on the
 * inputs servo_in[], each with servo_coef[7 i ..] = p00, p01, p10, p11, g0, g1, rate
 * (rate = +inf: not limited) over sub-steps h_servo, their outputs sy and rates sv (ns, n);
 * cmd (4, n) the commands held over the period; wind NULL or (3, n); x (18, n) in place.
 * The last chunk's missing lanes are copies of lane n - 1, never written back. */
void CDMGEN_FN(_sixdof_period)(size_t n, const double *par, const double *gyro, int sub,
                               int rk_sub, double h_rk, int ns, const int *servo_in,
                               const double *servo_coef, double h_servo, double *sy,
                               double *sv, const double *cmd, const double *wind, double *x)
{
    lanes_t samples[MAX_SUB + 1][NIN];
    lanes_t s[NX], t[NX], k1[NX], k2[NX], k3[NX], k4[NX], p[P_COUNT], w[3], u[NIN];
    lanes_t ys[NIN], vs[NIN];
    const double half = 0.5 * h_rk;
    const double sixth = h_rk / 6.0;
    size_t l0, src[CH];
    int i, j, r, q;
    if (sub > MAX_SUB || sub < 2 * rk_sub || ns > NIN || n == 0u) {
        return;
    }
    for (l0 = 0u; l0 < n; l0 += CH) {
        FOR_Q {
            src[q] = (l0 + (size_t)q < n) ? l0 + (size_t)q : n - 1u;
        }
        for (j = 0; j < P_COUNT; ++j) {
            FOR_Q {
                p[j][q] = par[(size_t)j * n + src[q]];
            }
        }
        for (j = 0; j < NIN; ++j) {
            FOR_Q {
                u[j][q] = cmd[(size_t)j * n + src[q]];
                samples[0][j][q] = u[j][q];
            }
        }
        for (i = 0; i < ns; ++i) {
            FOR_Q {
                ys[i][q] = sy[(size_t)i * n + src[q]];
                vs[i][q] = sv[(size_t)i * n + src[q]];
                samples[0][servo_in[i]][q] = ys[i][q];
            }
        }
        for (r = 1; r <= sub; ++r) {
            for (j = 0; j < NIN; ++j) {
                FOR_Q {
                    samples[r][j][q] = samples[r - 1][j][q];
                }
            }
            for (i = 0; i < ns; ++i) {
                const double *cf = servo_coef + 7 * i;
                const double rate = cf[6];
                const double rh = rate * h_servo;
                const int in = servo_in[i];
                FOR_Q {
                    const double y0 = ys[i][q], v0 = vs[i][q], c = u[in][q];
                    ys[i][q] = cf[0] * y0 + cf[1] * v0 + cf[4] * c;
                    vs[i][q] = cf[2] * y0 + cf[3] * v0 + cf[5] * c;
                }
                if (!(rate > DBL_MAX)) {   /* Python's rate != inf */
                    FOR_Q {
                        /* min(max(v, -rate), rate), as Python's and numpy's */
                        const double y0 = samples[r - 1][in][q];
                        double v = vs[i][q], dy = ys[i][q] - y0;
                        v = (-rate > v) ? -rate : v;
                        v = (rate < v) ? rate : v;
                        dy = (-rh > dy) ? -rh : dy;
                        dy = (rh < dy) ? rh : dy;
                        vs[i][q] = v;
                        ys[i][q] = y0 + dy;
                    }
                }
                FOR_Q {
                    samples[r][in][q] = ys[i][q];
                }
            }
        }
        for (i = 0; i < ns; ++i) {
            FOR_Q {
                if (l0 + (size_t)q < n) {
                    sy[(size_t)i * n + l0 + (size_t)q] = ys[i][q];
                    sv[(size_t)i * n + l0 + (size_t)q] = vs[i][q];
                }
            }
        }
        for (j = 0; j < NX; ++j) {
            FOR_Q {
                s[j][q] = x[(size_t)j * n + src[q]];
            }
        }
        if (wind != NULL) {
            for (j = 0; j < 3; ++j) {
                FOR_Q {
                    w[j][q] = wind[(size_t)j * n + src[q]];
                }
            }
        }
        for (i = 0; i < rk_sub; ++i) {
            const lanes_t *ua = (const lanes_t *)samples[2 * i];
            const lanes_t *um = (const lanes_t *)samples[2 * i + 1];
            const lanes_t *ue = (const lanes_t *)samples[2 * i + 2];
            const lanes_t *wp = (wind != NULL) ? (const lanes_t *)w : NULL;
            rates((const lanes_t *)p, gyro, (const lanes_t *)s, ua, wp, k1);
            for (j = 0; j < NX; ++j) {
                FOR_Q {
                    t[j][q] = s[j][q] + half * k1[j][q];
                }
            }
            rates((const lanes_t *)p, gyro, (const lanes_t *)t, um, wp, k2);
            for (j = 0; j < NX; ++j) {
                FOR_Q {
                    t[j][q] = s[j][q] + half * k2[j][q];
                }
            }
            rates((const lanes_t *)p, gyro, (const lanes_t *)t, um, wp, k3);
            for (j = 0; j < NX; ++j) {
                FOR_Q {
                    t[j][q] = s[j][q] + h_rk * k3[j][q];
                }
            }
            rates((const lanes_t *)p, gyro, (const lanes_t *)t, ue, wp, k4);
            for (j = 0; j < NX; ++j) {
                FOR_Q {
                    s[j][q] = s[j][q] + sixth * (k1[j][q] + 2.0 * k2[j][q] + 2.0 * k3[j][q]
                                                 + k4[j][q]);
                }
            }
        }
        FOR_Q {
            const double qn = sqrt(s[3][q] * s[3][q] + s[4][q] * s[4][q] + s[5][q] * s[5][q]
                                   + s[6][q] * s[6][q]);
            for (j = 3; j < 7; ++j) {
                s[j][q] = s[j][q] / qn;
            }
        }
        for (j = 0; j < NX; ++j) {
            FOR_Q {
                if (l0 + (size_t)q < n) {
                    x[(size_t)j * n + l0 + (size_t)q] = s[j][q];
                }
            }
        }
    }
}

/* cdmgen.plant.sixdof.attitude of every lane: the ZYX Euler angles of the quaternion rows
 * 3..6 of x (18, n), with the C library's atan2 and asin (as Python's math module). */
void CDMGEN_FN(_sixdof_attitude)(size_t n, const double *x, double *phi, double *theta,
                                 double *psi)
{
    size_t l;
    for (l = 0u; l < n; ++l) {
        const double a = x[3u * n + l], b = x[4u * n + l];
        const double c = x[5u * n + l], d = x[6u * n + l];
        double sn = 2.0 * (a * c - d * b);
        /* min(max(sn, -1.0), 1.0), as Python's */
        sn = (-1.0 > sn) ? -1.0 : sn;
        sn = (1.0 < sn) ? 1.0 : sn;
        phi[l] = atan2(2.0 * (a * b + c * d), 1.0 - 2.0 * (b * b + c * c));
        theta[l] = asin(sn);
        psi[l] = atan2(2.0 * (a * d + b * c), 1.0 - 2.0 * (c * c + d * d));
    }
}
