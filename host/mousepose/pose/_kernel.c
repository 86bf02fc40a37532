/* The live estimator's common case in one call: every consistency test of a batch of reads
 * passes, so the single-read fits are the final fits (mousepose/pose/live.py, wls.py).
 *
 * The numpy code in wls.py is the definition; this is the same arithmetic, row by row, for a
 * daemon that runs it every 20 ms on about twenty reads, where numpy's per-call cost (and,
 * on a shared machine, the cache misses of its dispatch code after each sleep) is most of
 * the work. Tests keep both paths equal (tests/test_pose_kernel.py). Inputs are C-contiguous
 * float64 / uint8 / int64 buffers (the caller checks); nothing here allocates.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define MAXN 16

typedef struct {
    double xi[3], ginv[9];
    int solvable;
} Fit;

/* wls.fit_twist for one row: u (n, 2) mm, w (n) weights already masked, nh_w. */
static void fit_row(const double *px, const double *py, int n, double L, const double *u,
                    const double *w, double nh_w, Fit *f, double *res)
{
    double a = 0, c = 0, d = 0, e = 0, r0 = 0, r1 = 0, r2 = 0;
    for (int i = 0; i < n; i++) {
        double wi = w[i], ux = u[2 * i], uy = u[2 * i + 1];
        a += wi;
        c += wi * (px[i] * px[i] + py[i] * py[i]);
        d += wi * py[i];
        e += wi * px[i];
        r0 += wi * ux;
        r1 += wi * uy;
        r2 += wi * (px[i] * uy - py[i] * ux);
    }
    d = -d;
    double b = a + nh_w;
    double det = a * b * c - a * e * e - b * d * d;
    double scale = fmax(a, 1e-300) * fmax(b, 1e-300) * fmax(c + a, 1e-300);
    f->solvable = det > 1e-9 * scale;
    double inv_det = f->solvable ? 1.0 / det : 0.0;
    double i00 = (b * c - e * e) * inv_det, i01 = d * e * inv_det, i02 = -b * d * inv_det;
    double i11 = (a * c - d * d) * inv_det, i12 = -a * e * inv_det, i22 = a * b * inv_det;
    f->xi[0] = i00 * r0 + i01 * r1 + i02 * r2;
    f->xi[1] = i01 * r0 + i11 * r1 + i12 * r2;
    f->xi[2] = (i02 * r0 + i12 * r1 + i22 * r2) / L;
    for (int i = 0; i < n; i++) {
        if (w[i] <= 0) {
            res[2 * i] = res[2 * i + 1] = 0.0;
        } else {
            res[2 * i] = u[2 * i] - (f->xi[0] - f->xi[2] * L * py[i]);
            res[2 * i + 1] = u[2 * i + 1] - (f->xi[1] + f->xi[2] * L * px[i]);
        }
    }
    double *g = f->ginv;
    g[0] = i00; g[1] = i01; g[2] = i02 / L;
    g[3] = i01; g[4] = i11; g[5] = i12 / L;
    g[6] = i02 / L; g[7] = i12 / L; g[8] = i22 / (L * L);
}

/* The mean motion magnitude of the sensors in mask (wls.tolerance_mm's m; over max(cnt, 1))
 * and, in cnt, how many they are. */
static double mean_mag(int n, const double *u, const unsigned char *mask, int *cnt)
{
    double mag = 0;
    int c = 0;
    for (int i = 0; i < n; i++)
        if (mask[i]) {
            mag += sqrt(u[2 * i] * u[2 * i] + u[2 * i + 1] * u[2 * i + 1]);
            c++;
        }
    *cnt = c;
    return mag / (c > 1 ? c : 1);
}

/* wls.inconsistent_rows for one row: whether a residual is over its tolerance (and a test
 * exists: at least two sensors in the mask). */
static int row_bad(int n, const double *u, const unsigned char *mask, const double *res,
                   const double *abs_mm, double rel)
{
    int cnt;
    double m = mean_mag(n, u, mask, &cnt);
    if (cnt < 2)
        return 0;
    for (int i = 0; i < n; i++) {
        double r = sqrt(res[2 * i] * res[2 * i] + res[2 * i + 1] * res[2 * i + 1]);
        if (r > abs_mm[i] + rel * m)
            return 1;
    }
    return 0;
}

/* fit_row with the weights of the sensors outside mask set to 0 (np.where(mask, w, 0)). */
static void masked_fit(const double *px, const double *py, int n, double L, const double *u,
                       const double *w, const unsigned char *mask, double nh_w, Fit *f,
                       double *res)
{
    double wm[MAXN];
    for (int i = 0; i < n; i++)
        wm[i] = mask[i] ? w[i] : 0.0;
    fit_row(px, py, n, L, u, wm, nh_w, f, res);
}

/* pos (n, 2) row-major -> its columns px, py (n,). */
static void split_pos(const double *pos, Py_ssize_t n, double *px, double *py)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        px[i] = pos[2 * i];
        py[i] = pos[2 * i + 1];
    }
}

typedef struct {
    Py_buffer b;
    int held;
} Buf;

static int get(PyObject *o, Buf *x, int writable, Py_ssize_t nbytes, const char *name)
{
    if (PyObject_GetBuffer(o, &x->b, (writable ? PyBUF_WRITABLE : 0) | PyBUF_C_CONTIGUOUS) < 0)
        return -1;
    x->held = 1;
    if (x->b.len != nbytes) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, expected %zd", name, x->b.len, nbytes);
        return -1;
    }
    return 0;
}

/* The shape of o when it has ndim dimensions: dims[0..ndim) set, 0; -1 with an error set
 * when it is not a buffer; dims all -1 (and 0) when it has another number of dimensions. */
static int dims_of(PyObject *o, int ndim, Py_ssize_t *dims)
{
    Py_buffer b;
    if (PyObject_GetBuffer(o, &b, PyBUF_ND) < 0)
        return -1;
    for (int i = 0; i < ndim; i++)
        dims[i] = b.ndim == ndim ? b.shape[i] : -1;
    PyBuffer_Release(&b);
    return 0;
}

/* F, n of o as an (F, n) array with 1 <= n <= MAXN: 0; -1 with an error set. */
static int rows_of(PyObject *o, Py_ssize_t *F, Py_ssize_t *n, const char *fn)
{
    Py_ssize_t d[2];
    if (dims_of(o, 2, d) < 0)
        return -1;
    if (d[0] < 0 || d[1] < 1 || d[1] > MAXN) {
        PyErr_Format(PyExc_ValueError, "%s: bad shapes", fn);
        return -1;
    }
    *F = d[0];
    *n = d[1];
    return 0;
}

typedef struct {
    int w, opt;          /* writable; None allowed (then not held) */
    Py_ssize_t bytes;    /* the size the buffer must have */
    const char *name;
} Spec;

/* The buffers of o[0..k) as spec says; B[i].held tells which to release (also on error). */
static int get_all(PyObject **o, Buf *B, const Spec *spec, int k)
{
    memset(B, 0, sizeof(Buf) * k);
    for (int i = 0; i < k; i++) {
        if (spec[i].opt && o[i] == Py_None)
            continue;
        if (get(o[i], &B[i], spec[i].w, spec[i].bytes, spec[i].name) < 0)
            return -1;
    }
    return 0;
}

static void release(Buf *B, int k)
{
    for (int i = 0; i < k; i++)
        if (B[i].held)
            PyBuffer_Release(&B[i].b);
}

/* consistent_step(U, M, u, w, usable, nh_w, pos_n, L, windows, win_abs, win_rel, abs1, rel1,
 *                 use_nh, unobserved_var, bridged_sd, flags_in, start (3,),
 *                 twists, cov, flags, residual_mm, n_used, xy, yaw) -> bool
 *
 * U (R, n, 2), M (R, n) uint8: the history and this batch's motion (self-calibrated) and
 * usability before the tests, R = H + F; u (F, n, 2), w (F, n), usable (F, n) uint8: the
 * batch's rows as the single-read test and the final fit see them; nh_w (F,); windows (nW,)
 * int64 and their tolerance rows; flags_in (F,) uint8: GAP_BRIDGED / UNOBSERVED as finish
 * sets them; unobserved_var (F, 3); bridged_sd (F,) (0 where none). On False (some test
 * fails: FDE has work) the outputs are unspecified and the caller takes the numpy path. */
static PyObject *consistent_step(PyObject *Py_UNUSED(self), PyObject *args)
{
    PyObject *o[25];
    double L, rel1;
    int use_nh;
    if (!PyArg_ParseTuple(args, "OOOOOOOdOOOOdpOOOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &L, &o[7], &o[8], &o[9], &o[10], &rel1, &use_nh,
                          &o[11], &o[12], &o[13], &o[14], &o[15], &o[16], &o[17], &o[18],
                          &o[19], &o[20], &o[21]))
        return NULL;
    Buf B[22];
    PyObject *ret = NULL;
    /* shapes from the batch's usable (F, n) and the history's M (R, n) */
    Py_ssize_t Fn[2], Rn[2], nW;      /* usable (F, n), M (R, n), windows (nW,) */
    if (dims_of(o[4], 2, Fn) < 0 || dims_of(o[1], 2, Rn) < 0 || dims_of(o[7], 1, &nW) < 0)
        return NULL;
    Py_ssize_t F = Fn[0], n = Fn[1], R = Rn[0];
    if (F < 0 || n < 1 || n > MAXN || R < F || nW < 0) {
        PyErr_SetString(PyExc_ValueError, "consistent_step: bad shapes");
        return NULL;
    }
    const Py_ssize_t d8 = sizeof(double);
    const Spec spec[22] = {
        {0, 0, R * n * 2 * d8, "U"}, {0, 0, R * n, "M"}, {0, 0, F * n * 2 * d8, "u"},
        {0, 0, F * n * d8, "w"}, {0, 0, F * n, "usable"}, {0, 0, F * d8, "nh_w"},
        {0, 0, n * 2 * d8, "pos_n"}, {0, 0, nW * 8, "windows"}, {0, 0, nW * n * d8, "win_abs"},
        {0, 0, nW * d8, "win_rel"}, {0, 0, n * d8, "abs1"}, {0, 0, F * 3 * d8, "unobserved_var"},
        {0, 0, F * d8, "bridged_sd"}, {0, 0, F, "flags_in"}, {0, 0, 3 * d8, "start"},
        {1, 0, F * 3 * d8, "twists"}, {1, 0, F * 9 * d8, "cov"}, {1, 0, F, "flags"},
        {1, 0, F * n * d8, "residual_mm"}, {1, 0, F * 8, "n_used"}, {1, 0, F * 2 * d8, "xy"},
        {1, 0, F * d8, "yaw"}};
    if (get_all(o, B, spec, 22) < 0)
        goto done;
    {
        const double *U = B[0].b.buf, *u = B[2].b.buf, *w = B[3].b.buf, *nh_w = B[5].b.buf;
        const unsigned char *M = B[1].b.buf, *usable = B[4].b.buf, *flags_in = B[13].b.buf;
        const double *pos = B[6].b.buf, *win_abs = B[8].b.buf, *win_rel = B[9].b.buf;
        const double *abs1 = B[10].b.buf, *uvar = B[11].b.buf, *bsd = B[12].b.buf;
        const double *start = B[14].b.buf;
        const long long *windows = B[7].b.buf;
        double *tw = B[15].b.buf, *cov = B[16].b.buf, *res_mm = B[18].b.buf;
        double *xy = B[20].b.buf, *yaw = B[21].b.buf;
        unsigned char *flags = B[17].b.buf;
        long long *n_used = B[19].b.buf;
        double px[MAXN], py[MAXN], s[2 * MAXN], ones[MAXN], wm[MAXN], res[2 * MAXN];
        unsigned char m[MAXN];
        split_pos(pos, n, px, py);
        Py_ssize_t H = R - F;
        Fit fit;
        int consistent = 1;
        /* the window tests: the sum of the usable motion over the W reads ending at each new
         * read, tested where every read of the window had the sensor usable */
        for (Py_ssize_t k = 0; k < nW && consistent; k++) {
            Py_ssize_t W = windows[k];
            if (R < W)
                continue;
            for (Py_ssize_t f = 0; f < F && consistent; f++) {
                Py_ssize_t end = H + f, first = end - (W - 1);
                if (first < 0)
                    continue;
                for (int i = 0; i < n; i++) {
                    double sx = 0, sy = 0;
                    int cnt = 0;
                    for (Py_ssize_t r = first; r <= end; r++)
                        if (M[r * n + i]) {
                            sx += U[(r * n + i) * 2];
                            sy += U[(r * n + i) * 2 + 1];
                            cnt++;
                        }
                    s[2 * i] = sx;
                    s[2 * i + 1] = sy;
                    m[i] = cnt == W;
                    ones[i] = m[i] ? 1.0 : 0.0;
                }
                fit_row(px, py, n, L, s, ones, 0.0, &fit, res);
                if (row_bad(n, s, m, res, win_abs + k * n, win_rel[k]))
                    consistent = 0;
            }
        }
        if (!consistent) {
            ret = Py_NewRef(Py_False);
            goto done;
        }
        /* the single-read test, whose fits are the final ones unless the nonholonomic
         * equation joins them; then finish and integrate (wls.finish, se2.integrate) */
        double sx = 0.0, sy = 0.0, cum = 0.0;    /* se2.integrate's cumulative sums */
        for (Py_ssize_t f = 0; f < F; f++) {
            const double *uf = u + f * n * 2;
            int cnt = 0;
            for (int i = 0; i < n; i++) {
                wm[i] = usable[f * n + i] ? w[f * n + i] : 0.0;
                cnt += usable[f * n + i] != 0;
            }
            fit_row(px, py, n, L, uf, wm, 0.0, &fit, res);
            if (row_bad(n, uf, usable + f * n, res, abs1, rel1)) {
                ret = Py_NewRef(Py_False);
                goto done;
            }
            if (use_nh)
                fit_row(px, py, n, L, uf, wm, nh_w[f], &fit, res);
            double xi0 = fit.solvable ? fit.xi[0] : 0.0, xi1 = fit.solvable ? fit.xi[1] : 0.0;
            double xi2 = fit.solvable ? fit.xi[2] : 0.0;
            tw[3 * f] = xi0;
            tw[3 * f + 1] = xi1;
            tw[3 * f + 2] = xi2;
            n_used[f] = cnt;
            long long dof = 2 * (long long)cnt + (use_nh ? 1 : 0) - 3;
            double rss = 0;
            for (int i = 0; i < n; i++) {
                double r2 = res[2 * i] * res[2 * i] + res[2 * i + 1] * res[2 * i + 1];
                res_mm[f * n + i] = sqrt(r2);
                rss += wm[i] * r2;
            }
            double s2 = dof > 0 ? fmax(1.0, rss / (double)(dof > 1 ? dof : 1)) : 1.0;
            double *cf = cov + 9 * f;
            for (int j = 0; j < 9; j++)
                cf[j] = fit.solvable ? fit.ginv[j] * s2 : INFINITY;
            cf[0] += uvar[3 * f];
            cf[4] += uvar[3 * f + 1];
            cf[8] += uvar[3 * f + 2];
            if (bsd[f] != 0.0) {
                double pv = hypot(xi0, xi1) * bsd[f];
                cf[0] += pv * pv;
                cf[4] += pv * pv;
            }
            unsigned char fl = flags_in[f];
            if (!fit.solvable)
                fl |= 1;        /* HELD */
            if (cnt < n)
                fl |= 8;        /* DEGRADED: some sensor not used */
            if (use_nh && cnt < 2 && fit.solvable)
                fl |= 16;       /* NONHOLONOMIC */
            flags[f] = fl;
            /* se2.integrate: exp of the twist in the frame before it */
            double small = fabs(xi2) < 1e-4, t2 = xi2 * xi2, sn, cs;
            if (small) {
                sn = 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
                cs = xi2 / 2.0 - xi2 * t2 / 24.0;
            } else {
                sn = sin(xi2) / xi2;
                cs = (1.0 - cos(xi2)) / xi2;
            }
            double tx = sn * xi0 - cs * xi1, ty = cs * xi0 + sn * xi1;
            cum += xi2;
            double th = start[2] + cum, before = th - xi2;
            double c = cos(before), si = sin(before);
            sx += c * tx - si * ty;
            sy += si * tx + c * ty;
            xy[2 * f] = sx + start[0];
            xy[2 * f + 1] = sy + start[1];
            yaw[f] = th;
        }
        ret = Py_NewRef(Py_True);
    }
done:
    release(B, 22);
    return ret;
}

/* prepare(dx, dy, ok, overflow, quality, B, sq, quality_good, quality_min, rel_sigma,
 *         nh_weight, use_nh, u, state, w, nh_w) -> None: wls.prepare without an exclusion.
 * dx, dy (F, n) float64 counts; ok, overflow (F, n) uint8 (None: all ok / none); quality
 * (F, n) float64 or None; B (n, 2, 2) counts -> body mm; sq (n,) quantisation variance mm^2.
 * Out: u (F, n, 2), state (F, n) uint8 (USED 0, NOT_OK 1, OVERFLOW 2, REENTRY 3,
 * LOW_QUALITY 6), w (F, n), nh_w (F,). */
static PyObject *prepare(PyObject *Py_UNUSED(self), PyObject *args)
{
    PyObject *o[11];
    double qgood, qmin, rel, nhw;
    int use_nh;
    if (!PyArg_ParseTuple(args, "OOOOOOOddddpOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &qgood, &qmin, &rel, &nhw, &use_nh, &o[7], &o[8], &o[9],
                          &o[10]))
        return NULL;
    Py_ssize_t F, n;                  /* dx (F, n) */
    if (rows_of(o[0], &F, &n, "prepare") < 0)
        return NULL;
    const Py_ssize_t d8 = sizeof(double);
    const Spec spec[11] = {
        {0, 0, F * n * d8, "dx"}, {0, 0, F * n * d8, "dy"}, {0, 1, F * n, "ok"},
        {0, 1, F * n, "overflow"}, {0, 1, F * n * d8, "quality"}, {0, 0, n * 4 * d8, "B"},
        {0, 0, n * d8, "sq"}, {1, 0, F * n * 2 * d8, "u"}, {1, 0, F * n, "state"},
        {1, 0, F * n * d8, "w"}, {1, 0, F * d8, "nh_w"}};
    Buf B[11];
    PyObject *ret = NULL;
    if (get_all(o, B, spec, 11) < 0)
        goto done;
    {
        const double *dx = B[0].b.buf, *dy = B[1].b.buf, *q = B[4].held ? B[4].b.buf : NULL;
        const unsigned char *ok = B[2].held ? B[2].b.buf : NULL;
        const unsigned char *ovf = B[3].held ? B[3].b.buf : NULL;
        const double *M = B[5].b.buf, *sq = B[6].b.buf;
        double *u = B[7].b.buf, *w = B[9].b.buf, *nh = B[10].b.buf;
        unsigned char *state = B[8].b.buf;
        for (Py_ssize_t f = 0; f < F; f++) {
            double mag = 0;
            int cnt = 0;
            for (int i = 0; i < n; i++) {
                Py_ssize_t k = f * n + i;
                const double *b = M + 4 * i;
                u[2 * k] = b[0] * dx[k] + b[1] * dy[k];
                u[2 * k + 1] = b[2] * dx[k] + b[3] * dy[k];
                int oki = ok ? ok[k] != 0 : 1;
                unsigned char st = 0;
                if (ovf && ovf[k])
                    st = 2;
                if (f > 0 && oki && !(ok ? ok[k - n] != 0 : 1))
                    st = 3;
                if (!oki)
                    st = 1;
                if (q && st == 0 && q[k] < qmin)
                    st = 6;
                state[k] = st;
                if (st == 0) {
                    mag += sqrt(u[2 * k] * u[2 * k] + u[2 * k + 1] * u[2 * k + 1]);
                    cnt++;
                }
            }
            double m = mag / (cnt > 1 ? cnt : 1), vsum = 0;
            for (int i = 0; i < n; i++) {
                Py_ssize_t k = f * n + i;
                double rm = rel * m, var = sq[i] + rm * rm, qw = 1.0;
                if (q) {
                    qw = fmin(fmax(q[k] / qgood, 0.05), 1.0);
                    qw = qw * qw;
                }
                w[k] = qw / var;
                vsum += var;
            }
            nh[f] = use_nh ? nhw / (vsum / n) : 0.0;
        }
        ret = Py_NewRef(Py_None);
    }
done:
    release(B, 11);
    return ret;
}

/* C (r, c) = A (r, k) B (k, c), each addressed by its strides (row, column): a transpose is a
 * swap of strides. Sums run over k in order, as the loops they replace did. */
static void matmul(Py_ssize_t r, Py_ssize_t k, Py_ssize_t c, const double *A, Py_ssize_t ar,
                   Py_ssize_t ak, const double *B, Py_ssize_t bk, Py_ssize_t bc, double *C,
                   Py_ssize_t cr)
{
    for (Py_ssize_t i = 0; i < r; i++)
        for (Py_ssize_t j = 0; j < c; j++) {
            double v = 0;
            for (Py_ssize_t l = 0; l < k; l++)
                v += A[i * ar + l * ak] * B[l * bk + j * bc];
            C[i * cr + j] = v;
        }
}

/* In-place inverse of the k x k matrix a (row-major) by Gauss-Jordan with partial pivoting;
 * -1 when singular. */
static int invert(double *a, int k)
{
    double inv[2 * MAXN * 2 * MAXN];
    for (int i = 0; i < k; i++)
        for (int j = 0; j < k; j++)
            inv[i * k + j] = i == j;
    for (int c = 0; c < k; c++) {
        int piv = c;
        for (int r = c + 1; r < k; r++)
            if (fabs(a[r * k + c]) > fabs(a[piv * k + c]))
                piv = r;
        if (a[piv * k + c] == 0.0)
            return -1;
        if (piv != c)
            for (int j = 0; j < k; j++) {
                double t = a[c * k + j]; a[c * k + j] = a[piv * k + j]; a[piv * k + j] = t;
                t = inv[c * k + j]; inv[c * k + j] = inv[piv * k + j]; inv[piv * k + j] = t;
            }
        double d = a[c * k + c];
        for (int j = 0; j < k; j++) {
            a[c * k + j] /= d;
            inv[c * k + j] /= d;
        }
        for (int r = 0; r < k; r++)
            if (r != c && a[r * k + c] != 0.0) {
                double f = a[r * k + c];
                for (int j = 0; j < k; j++) {
                    a[r * k + j] -= f * a[c * k + j];
                    inv[r * k + j] -= f * inv[c * k + j];
                }
            }
    }
    memcpy(a, inv, sizeof(double) * k * k);
    return 0;
}

/* SelfCal._update (_measurement, then _kalman) for one block: 0 NO_UPDATE, 1 USED,
 * 2 REJECTED, -1 a singular innovation. x (2n,), P (2n, 2n) updated in place; U (n, 2) the
 * block's sums (already divided by the current scales); mag (rows, m) each read's motion of
 * the block's m sensors idx (m,); N (2m, 2m-3) the null basis; limited (n,) written when the
 * update is made. */
static int su_core(double *x, double *P, const double *U, const double *mag, Py_ssize_t rows,
                   Py_ssize_t m, Py_ssize_t n, const long long *idx, const double *N,
                   const double *kpm, const double *path, unsigned char *limited, double quant,
                   double jitter, double rel, double model_rel, double min_travel, double gate,
                   double max_rate)
{
    const Py_ssize_t q = 2 * m - 3, n2 = 2 * n;
    /* _whitening_sd */
    double sd2[MAXN];
    for (Py_ssize_t a = 0; a < m; a++) {
        double k = kpm[idx[a]], sq = 0;
        int moving = 0;
        for (Py_ssize_t r = 0; r < rows; r++) {
            double v = mag[r * m + a];
            moving += v > 0;
            sq += (v * k) * (v * k);
        }
        double vc = quant * quant + moving * (jitter * jitter) + (rel * rel) * sq;
        const double *Ua = U + 2 * idx[a];
        double nu = sqrt(Ua[0] * Ua[0] + Ua[1] * Ua[1]) * model_rel;
        sd2[a] = vc / (k * k) + nu * nu;
    }
    /* excited sensors */
    int exa[MAXN], e = 0;
    for (Py_ssize_t a = 0; a < m; a++) {
        const double *Ua = U + 2 * idx[a];
        if (sqrt(Ua[0] * Ua[0] + Ua[1] * Ua[1]) >= min_travel)
            exa[e++] = (int)a;
    }
    if (e < 2)
        return 0;
    /* A (2m, e) zero-mean changes; z = N^T vec(U_idx); H = N^T A; R = N^T diag(sd^2) N */
    double A[2 * MAXN * MAXN], z[2 * MAXN], H[2 * MAXN * MAXN], R[4 * MAXN * MAXN];
    double Uv[2 * MAXN], Nw[2 * MAXN * 2 * MAXN];
    memset(A, 0, sizeof(double) * 2 * m * e);
    for (int c = 0; c < e; c++) {
        const double *Uj = U + 2 * idx[exa[c]];
        for (int cc = 0; cc < e; cc++) {
            double g = (c == cc ? 1.0 : 0.0) - 1.0 / e;
            A[(2 * exa[c]) * e + cc] += Uj[0] * g;
            A[(2 * exa[c] + 1) * e + cc] += Uj[1] * g;
        }
    }
    for (Py_ssize_t r = 0; r < 2 * m; r++) {
        Uv[r] = U[2 * idx[r / 2] + r % 2];
        for (Py_ssize_t j = 0; j < q; j++)
            Nw[r * q + j] = sd2[r / 2] * N[r * q + j];
    }
    matmul(q, 2 * m, 1, N, 1, q, Uv, 1, 1, z, 1);
    matmul(q, 2 * m, e, N, 1, q, A, e, 1, H, e);
    matmul(q, 2 * m, q, N, 1, q, Nw, q, 1, R, q);
    /* _kalman: the excited sensors' scales and rates, cols = [ex, n + ex] */
    int cols[2 * MAXN], e2 = 2 * e;
    for (int c = 0; c < e; c++) {
        cols[c] = (int)idx[exa[c]];
        cols[e + c] = (int)(n + idx[exa[c]]);
    }
    double Pe[4 * MAXN * MAXN], PeHt[4 * MAXN * MAXN], S[4 * MAXN * MAXN];
    for (int a = 0; a < e2; a++)
        for (int b = 0; b < e2; b++)
            Pe[a * e2 + b] = P[cols[a] * n2 + cols[b]];
    /* He = [H, 0]: PeHt = Pe He^T (e2, q); S = He Pe He^T + R */
    matmul(e2, e, q, Pe, e2, 1, H, 1, e, PeHt, q);
    matmul(q, e, q, H, e, 1, PeHt, q, 1, S, q);
    for (Py_ssize_t k = 0; k < q * q; k++)
        S[k] += R[k];
    if (invert(S, (int)q) < 0)
        return -1;
    double Sz[2 * MAXN], chi = 0;
    matmul(q, q, 1, S, q, 1, z, 1, 1, Sz, 1);
    for (Py_ssize_t i = 0; i < q; i++)
        chi += z[i] * Sz[i];
    if (chi > gate)
        return 2;
    /* K (2n, q): rows cols = Pe He^T Sinv, others 0; rows scaled to the rate bound */
    double K[2 * MAXN * 2 * MAXN], Ke[2 * MAXN * 2 * MAXN], Kz[2 * MAXN];
    matmul(e2, q, q, PeHt, q, 1, S, q, 1, Ke, q);
    memset(K, 0, sizeof(double) * n2 * q);
    for (int a = 0; a < e2; a++)
        memcpy(K + cols[a] * q, Ke + a * q, sizeof(double) * q);
    matmul(n, q, 1, K, q, 1, z, 1, 1, Kz, 1);
    double f[MAXN];
    for (Py_ssize_t i = 0; i < n; i++) {
        double lim = max_rate * path[i];
        limited[i] = fabs(Kz[i]) > lim;
        f[i] = limited[i] ? lim / fabs(Kz[i]) : 1.0;
    }
    for (Py_ssize_t r = 0; r < n2; r++)
        for (Py_ssize_t j = 0; j < q; j++)
            K[r * q + j] *= f[r % n];
    matmul(n2, q, 1, K, q, 1, z, 1, 1, Kz, 1);
    for (Py_ssize_t r = 0; r < n2; r++)
        x[r] += Kz[r];
    /* Joseph form: P = (I - K Hf) P (I - K Hf)^T + K R K^T, Hf (q, 2n) = H on ex */
    double I_KH[4 * MAXN * MAXN], KH[2 * MAXN * MAXN], T[4 * MAXN * MAXN];
    double KR[2 * MAXN * 2 * MAXN], KRK[4 * MAXN * MAXN];
    matmul(n2, q, e, K, q, 1, H, e, 1, KH, e);
    for (Py_ssize_t r = 0; r < n2; r++) {
        for (Py_ssize_t c = 0; c < n2; c++)
            I_KH[r * n2 + c] = r == c;
        for (int c = 0; c < e; c++)
            I_KH[r * n2 + cols[c]] -= KH[r * e + c];
    }
    matmul(n2, n2, n2, I_KH, n2, 1, P, n2, 1, T, n2);
    matmul(n2, q, q, K, q, 1, R, q, 1, KR, q);
    matmul(n2, n2, n2, T, n2, 1, I_KH, 1, n2, P, n2);
    matmul(n2, q, n2, KR, q, 1, K, 1, q, KRK, n2);
    for (Py_ssize_t k = 0; k < n2 * n2; k++)
        P[k] += KRK[k];
    /* the common level re-pinned: the mean of the estimates nearest their median */
    if (e >= 3) {
        double lam[MAXN], srt[MAXN];
        for (int c = 0; c < e; c++)
            srt[c] = lam[c] = x[cols[c]];
        for (int a = 1; a < e; a++)
            for (int b = a; b > 0 && srt[b - 1] > srt[b]; b--) {
                double t = srt[b]; srt[b] = srt[b - 1]; srt[b - 1] = t;
            }
        double med = 0.5 * (srt[(e - 1) / 2] + srt[e / 2]);
        int keep = e - (e - 1) / 2, order[MAXN], used = 0;
        /* argsort(|lam - med|, stable)[:keep] */
        for (int a = 0; a < e; a++) {
            int rank = 0;
            double da = fabs(lam[a] - med);
            for (int b = 0; b < e; b++) {
                double db = fabs(lam[b] - med);
                rank += db < da || (db == da && b < a);
            }
            if (rank < keep)
                order[rank] = a, used++;
        }
        double ml = 0, mr = 0;
        for (int k = 0; k < used; k++) {
            ml += x[cols[order[k]]];
            mr += x[cols[e + order[k]]];
        }
        ml /= used;
        mr /= used;
        for (int c = 0; c < e; c++) {
            x[cols[c]] -= ml;
            x[cols[e + c]] -= mr;
        }
    }
    return 1;
}

/* selfcal_update(x, P, U, mag, idx, N, counts_per_mm, path, limited, quant, jitter, rel,
 *                model_rel, min_travel, gate, max_rate) -> 0 NO_UPDATE, 1 USED, 2 REJECTED:
 * SelfCal._update (_measurement, then _kalman) for one block. x (2n,), P (2n, 2n) updated in
 * place; U (n, 2) the block's sums (already divided by the current scales); mag (rows, m)
 * each read's motion of the block's m sensors idx (m,) int64; N (2m, 2m-3) the null basis;
 * limited (n,) uint8 written when the update is made. */
static PyObject *selfcal_update(PyObject *Py_UNUSED(self), PyObject *args)
{
    PyObject *o[9];
    double quant, jitter, rel, model_rel, min_travel, gate, max_rate;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOddddddd", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &quant, &jitter, &rel, &model_rel, &min_travel,
                          &gate, &max_rate))
        return NULL;
    Py_ssize_t rm[2], Un[2];          /* mag (rows, m), U (n, 2) */
    if (dims_of(o[3], 2, rm) < 0 || dims_of(o[2], 2, Un) < 0)
        return NULL;
    Py_ssize_t rows = rm[0], m = rm[1], n = Un[0];
    if (rows < 0 || m < 3 || n < m || n > MAXN) {
        PyErr_SetString(PyExc_ValueError, "selfcal_update: bad shapes");
        return NULL;
    }
    const Py_ssize_t d8 = sizeof(double), q = 2 * m - 3, n2 = 2 * n;
    const Spec spec[9] = {
        {1, 0, n2 * d8, "x"}, {1, 0, n2 * n2 * d8, "P"}, {0, 0, n * 2 * d8, "U"},
        {0, 0, rows * m * d8, "mag"}, {0, 0, m * 8, "idx"}, {0, 0, 2 * m * q * d8, "N"},
        {0, 0, n * d8, "counts_per_mm"}, {0, 0, n * d8, "path"}, {1, 0, n, "limited"}};
    Buf B[9];
    PyObject *ret = NULL;
    if (get_all(o, B, spec, 9) < 0)
        goto done;
    {
        double *x = B[0].b.buf, *P = B[1].b.buf;
        const double *U = B[2].b.buf, *mag = B[3].b.buf, *N = B[5].b.buf, *kpm = B[6].b.buf;
        const double *path = B[7].b.buf;
        const long long *idx = B[4].b.buf;
        unsigned char *limited = B[8].b.buf;
        int status = su_core(x, P, U, mag, rows, m, n, idx, N, kpm, path, limited, quant,
                             jitter, rel, model_rel, min_travel, gate, max_rate);
        if (status < 0)
            PyErr_SetString(PyExc_ArithmeticError, "selfcal_update: singular innovation");
        else
            ret = PyLong_FromLong(status);
    }
done:
    release(B, 9);
    return ret;
}

/* selfcal_block(u, avail, quality, x, P, q_ref, N, counts_per_mm, limited, path, sd, applied,
 *               rw2, rate_rw2, quality_step, quality_tau, apply_sigma, quant, jitter, rel,
 *               model_rel, min_travel, gate, max_rate) -> status, or -1
 *
 * SelfCal._block (selfcal.py) for a block in which every sensor takes part (available in at
 * least half its reads) and no IMAGE_QUALITY step opens a surface event: the prediction over
 * the block's path, the slow quality reference, the update (su_core) and what the pose uses
 * next (sd, applied). u (B, n, 2), avail (B, n) uint8, quality (B, n) or None; x, P, q_ref
 * (n,) updated in place; N the null basis of all n sensors (empty below 3: no update is
 * possible, the block only predicts); outputs limited (n,) uint8 (when
 * USED), path, sd, applied (n,). -1: not that block (nothing has been changed): the caller
 * runs the Python path. rw2, rate_rw2: the random walks' variances per m. */
static PyObject *selfcal_block(PyObject *Py_UNUSED(self), PyObject *args)
{
    PyObject *o[12];
    double rw2, rate_rw2, qstep, qtau, apply_sigma, quant, jitter, rel, model_rel, min_travel,
        gate, max_rate;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOdddddddddddd", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &rw2, &rate_rw2,
                          &qstep, &qtau, &apply_sigma, &quant, &jitter, &rel, &model_rel,
                          &min_travel, &gate, &max_rate))
        return NULL;
    Py_ssize_t Bk, n;                 /* avail (B, n) */
    if (rows_of(o[1], &Bk, &n, "selfcal_block") < 0)
        return NULL;
    if (Bk < 1) {
        PyErr_SetString(PyExc_ValueError, "selfcal_block: an empty block");
        return NULL;
    }
    /* fewer than 3 sensors: never enough for an update (N is then empty) */
    const Py_ssize_t d8 = sizeof(double), n2 = 2 * n, q = n >= 3 ? 2 * n - 3 : 0;
    const Spec spec[12] = {
        {0, 0, Bk * n * 2 * d8, "u"}, {0, 0, Bk * n, "avail"}, {0, 1, Bk * n * d8, "quality"},
        {1, 0, n2 * d8, "x"}, {1, 0, n2 * n2 * d8, "P"}, {1, 0, n * d8, "q_ref"},
        {0, 0, n2 * q * d8, "N"}, {0, 0, n * d8, "counts_per_mm"}, {1, 0, n, "limited"},
        {1, 0, n * d8, "path"}, {1, 0, n * d8, "sd"}, {1, 0, n * d8, "applied"}};
    Buf B[12];
    PyObject *ret = NULL;
    double *mag = NULL;
    if (get_all(o, B, spec, 12) < 0)
        goto done;
    {
        const double *u = B[0].b.buf, *qual = B[2].held ? B[2].b.buf : NULL;
        const unsigned char *av = B[1].b.buf;
        double *x = B[3].b.buf, *P = B[4].b.buf, *ref = B[5].b.buf, *path = B[9].b.buf;
        double *sd = B[10].b.buf, *applied = B[11].b.buf;
        /* sensors: available in at least half the block; all of them, or the Python path */
        Py_ssize_t cnt[MAXN] = {0}, rows = 0;
        for (Py_ssize_t r = 0; r < Bk; r++) {
            int all = 1;
            for (Py_ssize_t i = 0; i < n; i++) {
                cnt[i] += av[r * n + i] != 0;
                all &= av[r * n + i] != 0;
            }
            rows += all;
        }
        for (Py_ssize_t i = 0; i < n; i++)
            if (cnt[i] * 2 < Bk) {
                ret = PyLong_FromLong(-1);
                goto done;
            }
        int enough = rows > 0 && n >= 3;
        /* the quality reference: a step (a surface boundary) is the Python path's */
        double qmean[MAXN];
        if (enough && qual) {
            for (Py_ssize_t i = 0; i < n; i++) {
                double sum = 0;
                for (Py_ssize_t r = 0; r < Bk; r++)
                    sum += av[r * n + i] ? qual[r * n + i] : 0.0;
                qmean[i] = sum / (double)(cnt[i] > 1 ? cnt[i] : 1);
                if (!isnan(ref[i]) && !(fabs(qmean[i] - ref[i]) <= qstep)) {
                    ret = PyLong_FromLong(-1);
                    goto done;
                }
            }
        }
        /* each full row's motion per sensor, and the block's path */
        mag = PyMem_Malloc(sizeof(double) * (size_t)(rows ? rows : 1) * (size_t)n);
        if (!mag) {
            PyErr_NoMemory();
            goto done;
        }
        double Usum[2 * MAXN] = {0};
        for (Py_ssize_t i = 0; i < n; i++)
            path[i] = 0.0;
        Py_ssize_t k = 0;
        for (Py_ssize_t r = 0; enough && r < Bk; r++) {
            int all = 1;
            for (Py_ssize_t i = 0; i < n; i++)
                all &= av[r * n + i] != 0;
            if (!all)
                continue;
            for (Py_ssize_t i = 0; i < n; i++) {
                double ux = u[(r * n + i) * 2], uy = u[(r * n + i) * 2 + 1];
                mag[k * n + i] = sqrt(ux * ux + uy * uy);
                Usum[2 * i] += ux;
                Usum[2 * i + 1] += uy;
            }
            k++;
        }
        for (Py_ssize_t r = 0; r < k; r++)     /* summed per sensor in row order, as numpy */
            for (Py_ssize_t i = 0; i < n; i++)
                path[i] += mag[r * n + i];
        /* _predict: F = I with F[i, n+i] = path_i / 1000; x = F x, P = F P F^T + walks */
        double Fm[4 * MAXN * MAXN], T[4 * MAXN * MAXN], xn[2 * MAXN];
        for (Py_ssize_t r = 0; r < n2; r++)
            for (Py_ssize_t c = 0; c < n2; c++)
                Fm[r * n2 + c] = r == c;
        for (Py_ssize_t i = 0; i < n; i++)
            Fm[i * n2 + n + i] = path[i] / 1000.0;
        matmul(n2, n2, 1, Fm, n2, 1, x, 1, 1, xn, 1);
        memcpy(x, xn, sizeof(double) * n2);
        matmul(n2, n2, n2, Fm, n2, 1, P, n2, 1, T, n2);
        matmul(n2, n2, n2, T, n2, 1, Fm, 1, n2, P, n2);
        for (Py_ssize_t i = 0; i < n; i++) {
            P[i * n2 + i] += rw2 * path[i] / 1000.0;
            P[(n + i) * n2 + n + i] += rate_rw2 * path[i] / 1000.0;
        }
        /* _quality without a step: the first block sets the reference, then it follows */
        if (enough && qual)
            for (Py_ssize_t i = 0; i < n; i++) {
                if (isnan(ref[i]))
                    ref[i] = qmean[i];
                else
                    ref[i] += (qmean[i] - ref[i]) / qtau;
            }
        int status = 0;
        if (enough) {
            double U[2 * MAXN];
            long long idx[MAXN];
            for (Py_ssize_t i = 0; i < n; i++) {
                double e = exp(-x[i]);
                U[2 * i] = Usum[2 * i] * e;
                U[2 * i + 1] = Usum[2 * i + 1] * e;
                idx[i] = i;
            }
            status = su_core(x, P, U, mag, k, n, n, idx, B[6].b.buf, B[7].b.buf, path,
                             B[8].b.buf, quant, jitter, rel, model_rel, min_travel, gate,
                             max_rate);
            if (status < 0) {
                PyErr_SetString(PyExc_ArithmeticError, "selfcal_block: singular innovation");
                goto done;
            }
        }
        /* _sd: diag(pi P[:n, :n] pi), pi = I - 1/n; applied(sd) */
        double pi[MAXN * MAXN], Pn[MAXN * MAXN], PP[MAXN * MAXN];
        for (Py_ssize_t r = 0; r < n; r++)
            for (Py_ssize_t c = 0; c < n; c++) {
                pi[r * n + c] = (r == c) - 1.0 / n;
                Pn[r * n + c] = P[r * n2 + c];
            }
        matmul(n, n, n, pi, n, 1, Pn, n, 1, PP, n);
        for (Py_ssize_t i = 0; i < n; i++) {
            double v = 0;
            for (Py_ssize_t l = 0; l < n; l++)
                v += PP[i * n + l] * pi[l * n + i];
            sd[i] = sqrt(v > 0 ? v : 0.0);
            double prho = P[(n + i) * n2 + n + i];
            double sd_rho = sqrt(prho > 0 ? prho : 0.0);
            int moved = fabs(x[i]) > apply_sigma * sd[i];
            int drifting = fabs(x[n + i]) > apply_sigma * sd_rho;
            applied[i] = moved || drifting ? x[i] : 0.0;
        }
        ret = PyLong_FromLong(status);
    }
done:
    PyMem_Free(mag);
    release(B, 12);
    return ret;
}

/* fit_rows(pos_n, L, u, w, nh_w, xi, ginv, solvable, residual) -> None: wls.fit_twist for
 * F rows (the FDE path's fits, which run when some consistency test fails): pos_n (n, 2),
 * u (F, n, 2), w (F, n) weights already masked, nh_w (F,); out xi (F, 3), ginv (F, 3, 3),
 * solvable (F,) uint8, residual (F, n, 2) (0 where the weight is 0). */
static PyObject *fit_rows(PyObject *Py_UNUSED(self), PyObject *args)
{
    PyObject *o[8];
    double L;
    if (!PyArg_ParseTuple(args, "OdOOOOOOO", &o[0], &L, &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7]))
        return NULL;
    Py_ssize_t F, n;                  /* w (F, n) */
    if (rows_of(o[2], &F, &n, "fit_rows") < 0)
        return NULL;
    const Py_ssize_t d8 = sizeof(double);
    const Spec spec[8] = {
        {0, 0, n * 2 * d8, "pos_n"}, {0, 0, F * n * 2 * d8, "u"}, {0, 0, F * n * d8, "w"},
        {0, 0, F * d8, "nh_w"}, {1, 0, F * 3 * d8, "xi"}, {1, 0, F * 9 * d8, "ginv"},
        {1, 0, F, "solvable"}, {1, 0, F * n * 2 * d8, "residual"}};
    Buf B[8];
    PyObject *ret = NULL;
    if (get_all(o, B, spec, 8) < 0)
        goto done;
    {
        const double *pos = B[0].b.buf, *u = B[1].b.buf, *w = B[2].b.buf, *nh = B[3].b.buf;
        double *xi = B[4].b.buf, *ginv = B[5].b.buf, *res = B[7].b.buf;
        unsigned char *solvable = B[6].b.buf;
        double px[MAXN], py[MAXN];
        split_pos(pos, n, px, py);
        Fit fit;
        for (Py_ssize_t f = 0; f < F; f++) {
            fit_row(px, py, (int)n, L, u + f * n * 2, w + f * n, nh[f], &fit, res + f * n * 2);
            memcpy(xi + 3 * f, fit.xi, sizeof(fit.xi));
            memcpy(ginv + 9 * f, fit.ginv, sizeof(fit.ginv));
            solvable[f] = (unsigned char)fit.solvable;
        }
        ret = Py_NewRef(Py_None);
    }
done:
    release(B, 8);
    return ret;
}

/* fde_rows(pos_n, L, u, w, usable, nh_w, abs_mm, rel, max_excl, robust_ok, excluded,
 *          unresolved) -> None: wls.fde, row by row (each row's exclusions depend on that row
 * alone): u (F, n, 2), w (F, n), usable (F, n) uint8, nh_w (F,), the tolerance abs_mm (n,)
 * and rel; out excluded (F, n) uint8, unresolved (F,) uint8. The same rounds as wls.fde:
 * the single exclusion that leaves a consistent, solvable, redundant set with the largest
 * under-read of the left-out sensor; where none does, the worst-fitting sensor is dropped
 * while at least 3 would remain, and the row is tried again next round. */
static PyObject *fde_rows(PyObject *Py_UNUSED(self), PyObject *args)
{
    PyObject *o[9];
    double L, rel;
    int max_excl, robust_ok;
    if (!PyArg_ParseTuple(args, "OdOOOOOdipOO", &o[0], &L, &o[1], &o[2], &o[3], &o[4], &o[5],
                          &rel, &max_excl, &robust_ok, &o[6], &o[7]))
        return NULL;
    Py_ssize_t F, n;                  /* usable (F, n) */
    if (rows_of(o[3], &F, &n, "fde_rows") < 0)
        return NULL;
    const Py_ssize_t d8 = sizeof(double);
    const Spec spec[8] = {
        {0, 0, n * 2 * d8, "pos_n"}, {0, 0, F * n * 2 * d8, "u"}, {0, 0, F * n * d8, "w"},
        {0, 0, F * n, "usable"}, {0, 0, F * d8, "nh_w"}, {0, 0, n * d8, "abs_mm"},
        {1, 0, F * n, "excluded"}, {1, 0, F, "unresolved"}};
    Buf B[8];
    PyObject *ret = NULL;
    if (get_all(o, B, spec, 8) < 0)
        goto done;
    {
        const double *pos = B[0].b.buf, *U = B[1].b.buf, *W = B[2].b.buf, *nh = B[4].b.buf;
        const double *abs_mm = B[5].b.buf;
        const unsigned char *usable = B[3].b.buf;
        unsigned char *excluded = B[6].b.buf, *unresolved = B[7].b.buf;
        double px[MAXN], py[MAXN], res[2 * MAXN];
        unsigned char mask[MAXN], cand[MAXN];
        split_pos(pos, n, px, py);
        Fit fit;
        const int N = (int)n;
        for (Py_ssize_t f = 0; f < F; f++) {
            const double *u = U + f * n * 2, *w = W + f * n;
            unsigned char *ex = excluded + f * n;
            for (int i = 0; i < N; i++) {
                mask[i] = usable[f * n + i] != 0;
                ex[i] = 0;
            }
            masked_fit(px, py, N, L, u, w, mask, nh[f], &fit, res);
            int active = row_bad(N, u, mask, res, abs_mm, rel), unres = 0;
            for (int round = 0; robust_ok && active && round < max_excl; round++) {
                if (round > 0) {    /* a forced exclusion may have made the row consistent */
                    masked_fit(px, py, N, L, u, w, mask, nh[f], &fit, res);
                    if (!row_bad(N, u, mask, res, abs_mm, rel)) {
                        active = 0;
                        break;
                    }
                }
                int best_j = -1;
                double best = -INFINITY;
                for (int j = 0; j < N; j++) {
                    int cnt = 0;
                    for (int i = 0; i < N; i++) {
                        cand[i] = mask[i] && i != j;
                        cnt += cand[i];
                    }
                    masked_fit(px, py, N, L, u, w, cand, nh[f], &fit, res);
                    int ok = mask[j] && fit.solvable && cnt >= 2
                             && !row_bad(N, u, cand, res, abs_mm, rel);
                    /* under-read of the left-out sensor: predicted minus measured magnitude */
                    double pxj = px[j] * L, pyj = py[j] * L;
                    double p0 = fit.xi[0] - fit.xi[2] * pyj, p1 = fit.xi[1] + fit.xi[2] * pxj;
                    double score = sqrt(p0 * p0 + p1 * p1)
                                   - sqrt(u[2 * j] * u[2 * j] + u[2 * j + 1] * u[2 * j + 1]);
                    if (ok && score > best) {
                        best_j = j;
                        best = score;
                    }
                }
                if (best_j >= 0) {
                    ex[best_j] = 1;
                    mask[best_j] = 0;
                    active = 0;
                    break;
                }
                /* no single exclusion helps: drop the worst-fitting sensor while >= 3 remain */
                int cnt;
                double m = mean_mag(N, u, mask, &cnt), worst_r = 0;
                masked_fit(px, py, N, L, u, w, mask, nh[f], &fit, res);
                int worst = 0;
                for (int i = 0; i < N; i++) {
                    double r = mask[i] ? sqrt(res[2 * i] * res[2 * i]
                                              + res[2 * i + 1] * res[2 * i + 1])
                                             / (abs_mm[i] + rel * m)
                                       : -1.0;
                    if (i == 0 || r > worst_r) {
                        worst = i;
                        worst_r = r;
                    }
                }
                if (cnt - 1 >= 3) {
                    ex[worst] = 1;
                    mask[worst] = 0;
                } else {
                    unres = 1;
                    active = 0;
                }
            }
            unresolved[f] = unres || active;
        }
        ret = Py_NewRef(Py_None);
    }
done:
    release(B, 8);
    return ret;
}

/* odom_accumulate(cov, yaw_before, still, unmeasured, pose_cov0, pose_cum, twist_cum) -> None:
 * the daemon's Odometry over a batch of reads (daemon/outputs.py): each read's twist
 * covariance cov (F, 3, 3) (SI units), an infinite entry (a held read) replaced by the
 * matrix ``unmeasured`` (3, 3), zero for a still read; pose_cum (F, 3, 3) the running sum from
 * pose_cov0 of each rotated by R(yaw_before) (R C R^T), twist_cum (F, 3, 3) the running sum of
 * the covariances themselves. */
static PyObject *odom_accumulate(PyObject *Py_UNUSED(self), PyObject *args)
{
    PyObject *o[7];
    if (!PyArg_ParseTuple(args, "OOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6]))
        return NULL;
    Py_ssize_t F;                     /* yaw_before (F,) */
    if (dims_of(o[1], 1, &F) < 0)
        return NULL;
    if (F < 0) {
        PyErr_SetString(PyExc_ValueError, "odom_accumulate: bad shapes");
        return NULL;
    }
    const Py_ssize_t d8 = sizeof(double);
    const Spec spec[7] = {
        {0, 0, F * 9 * d8, "cov"}, {0, 0, F * d8, "yaw_before"}, {0, 0, F, "still"},
        {0, 0, 9 * d8, "unmeasured"}, {0, 0, 9 * d8, "pose_cov0"}, {1, 0, F * 9 * d8, "pose_cum"},
        {1, 0, F * 9 * d8, "twist_cum"}};
    Buf B[7];
    PyObject *ret = NULL;
    if (get_all(o, B, spec, 7) < 0)
        goto done;
    {
        const double *cov = B[0].b.buf, *yb = B[1].b.buf, *unm = B[3].b.buf;
        const unsigned char *still = B[2].b.buf;
        double *pc = B[5].b.buf, *tc = B[6].b.buf;
        double acc[9], tacc[9], C[9], Rm[9], RC[9];
        memcpy(acc, B[4].b.buf, sizeof acc);
        memset(tacc, 0, sizeof tacc);
        for (Py_ssize_t f = 0; f < F; f++) {
            for (int k = 0; k < 9; k++) {
                double v = cov[9 * f + k];
                C[k] = still[f] ? 0.0 : (isfinite(v) ? v : unm[k]);
            }
            double c = cos(yb[f]), s = sin(yb[f]);
            Rm[0] = c; Rm[1] = -s; Rm[2] = 0.0;
            Rm[3] = s; Rm[4] = c; Rm[5] = 0.0;
            Rm[6] = 0.0; Rm[7] = 0.0; Rm[8] = 1.0;
            matmul(3, 3, 3, Rm, 3, 1, C, 3, 1, RC, 3);
            for (int i = 0; i < 3; i++)
                for (int l = 0; l < 3; l++) {
                    double v = 0;
                    for (int k = 0; k < 3; k++)
                        v += RC[3 * i + k] * Rm[3 * l + k];
                    acc[3 * i + l] += v;
                }
            for (int k = 0; k < 9; k++) {
                tacc[k] += C[k];
                pc[9 * f + k] = acc[k];
                tc[9 * f + k] = tacc[k];
            }
        }
        ret = Py_NewRef(Py_None);
    }
done:
    release(B, 7);
    return ret;
}

static PyMethodDef methods[] = {
    {"prepare", prepare, METH_VARARGS, "wls.prepare without an exclusion (see the C source)."},
    {"selfcal_update", selfcal_update, METH_VARARGS, "SelfCal._update (see the C source)."},
    {"selfcal_block", selfcal_block, METH_VARARGS, "SelfCal._block's common case (see the C source)."},
    {"fit_rows", fit_rows, METH_VARARGS, "wls.fit_twist for F rows (see the C source)."},
    {"fde_rows", fde_rows, METH_VARARGS, "wls.fde row by row (see the C source)."},
    {"odom_accumulate", odom_accumulate, METH_VARARGS, "Odometry's covariance sums (see the C source)."},
    {"consistent_step", consistent_step, METH_VARARGS,
     "The live estimator's batch when every consistency test passes (see the C source)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel", NULL, -1, methods,
                                     NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__kernel(void) { return PyModule_Create(&module); }
