/*
 * Compiled inner loops of maglev_guideway.model (no ROS, no numpy C API: plain buffers).
 *
 * Four kernels, each the compiled twin of a numpy implementation in kernels.py / integrators.py /
 * response.py that stays in use where this module is not built, and that the tests compare it to:
 *
 *   patch_features(lo, hi, w, rows, length, out)
 *       s[k, j] = sum_p w[k, p] (T_j(hi_kp) - T_j(lo_kp)), edges clipped to [0, L], T_j the
 *       Chebyshev polynomials of 2x/L - 1 by their three-term recurrence (the load features of
 *       structure.ModalGuideway.load_features).
 *   exact_step(update_t, load_rows, work, features, centre, length, w, speed, dt, span)
 *       one step of integrators.ExactStepper: the features of the patches at t_k and t_k + dt,
 *       the loaded generalised forces f = s @ load_rows, then x <- [Phi | G0 | G1] [x; f_k; f_k+1];
 *   advance_state(update_t, load_rows, work, features)
 *       the same step from given features (ExactStepper.step_features).
 *   modal_outputs(poles, hold0, hold1, forces, outputs, state, y, first, steps)
 *       z_{k+1} = p z_k + u_k per run and mode from a given state, with the first-order hold
 *       u_k = h0 g_k + h1 g_{k+1} of the modal forces g, and y[b, o, first + k + 1] = Re(W_o . z)
 *       (response.modal_scan; the state carries over, so a run can be fed in pieces).
 *
 * Arrays are C-contiguous float64 (complex128 for the modal arrays); sizes are checked and
 * a mismatch raises ValueError. Every loop runs in a fixed order, so results are deterministic.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Acquire a C-contiguous buffer of doubles ('d') or complex doubles ('Zd'). */
static int get_array(PyObject *obj, Py_buffer *view, int writable, int is_complex, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) != 0) {
        PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous %s%s array", name,
                     writable ? "writable " : "", is_complex ? "complex128" : "float64");
        return -1;
    }
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') {
        fmt++;
    }
    if (strcmp(fmt, is_complex ? "Zd" : "d") != 0) {
        PyErr_Format(PyExc_ValueError, "%s: expected %s, got buffer format '%s'", name,
                     is_complex ? "complex128" : "float64", view->format ? view->format : "B");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static Py_ssize_t count_of(const Py_buffer *view, int is_complex)
{
    return view->len / (Py_ssize_t)(is_complex ? 2 * sizeof(double) : sizeof(double));
}

static void release_arrays(Py_buffer *views, int count)
{
    for (int i = 0; i < count; i++) PyBuffer_Release(&views[i]);
}

/* get_array for each of `count` objects; on failure, releases what it got and returns -1.
 * writable and is_complex may be NULL (all read-only / all float64). */
static int get_arrays(PyObject *const *objs, Py_buffer *views, int count, const char *const *names,
                      const int *writable, const int *is_complex)
{
    for (int i = 0; i < count; i++) {
        if (get_array(objs[i], &views[i], writable ? writable[i] : 0, is_complex ? is_complex[i] : 0, names[i]) < 0) {
            release_arrays(views, i);
            return -1;
        }
    }
    return 0;
}

static double clip(double x, double low, double high)
{
    return x < low ? low : (x > high ? high : x);
}

/* out[j] += w (T_j(b) - T_j(a)), j < n, for a, b already mapped to [-1, 1]. */
static void add_difference(double *out, Py_ssize_t n, double w, double a, double b)
{
    if (w == 0.0 || n <= 0) {
        return;
    }
    /* T_0 terms cancel. */
    if (n > 1) {
        out[1] += w * (b - a);
    }
    double ta0 = 1.0, ta1 = a, tb0 = 1.0, tb1 = b;
    double a2 = 2.0 * a, b2 = 2.0 * b;
    for (Py_ssize_t j = 2; j < n; j++) {
        double ta = a2 * ta1 - ta0, tb = b2 * tb1 - tb0;
        out[j] += w * (tb - ta);
        ta0 = ta1; ta1 = ta;
        tb0 = tb1; tb1 = tb;
    }
}

/* A patch edge that is NaN makes its features NaN (as numpy's twin does), not silently nothing. */
static int poison_if_nan(double *out, Py_ssize_t n, double lo, double hi)
{
    if (lo == lo && hi == hi) {
        return 0;
    }
    for (Py_ssize_t j = 0; j < n; j++) out[j] += NAN;
    return 1;
}

/* The features of one patch [lo, hi] (m) of w (N/m) on a span of length span. */
static void add_patch(double *out, Py_ssize_t n, double w, double lo, double hi, double span)
{
    double scale = 2.0 / span;
    double lo_c = clip(lo, 0.0, span), hi_c = clip(hi, 0.0, span);
    if (poison_if_nan(out, n, lo_c, hi_c) || !(hi_c > lo_c)) {
        return; /* NaN, or nothing on the span */
    }
    add_difference(out, n, w, clip(lo_c * scale - 1.0, -1.0, 1.0), clip(hi_c * scale - 1.0, -1.0, 1.0));
}

/* Edges processed together by patch_features: independent recurrences, so that they overlap. */
#define EDGE_BLOCK 16
/* Time steps per chunk of modal_outputs (its state buffer: 2 m SCAN_CHUNK doubles). */
#define SCAN_CHUNK 64

/* The loops over modes and edges are also compiled for AVX2 where the compiler can (chosen at
 * load time by the CPU); every lane does the same operations in the same order, so results are
 * identical bit for bit whichever version runs. */
#if defined(__GNUC__) && defined(__x86_64__) && defined(__linux__)
#define MULTIVERSION __attribute__((target_clones("avx2", "default")))
#else
#define MULTIVERSION
#endif

/* out[row[i] * n + j] += w[i] (T_j(b[i]) - T_j(a[i])) for a block of `count` patches (in ascending
 * order, so that each out element sums its patches in ascending order, as add_patch does). */
MULTIVERSION static void add_block(double *out, Py_ssize_t n, const Py_ssize_t *row, const double *w,
                                   const double *a, const double *b, int count)
{
    /* The recurrences of the block's edges run side by side (lanes r), their differences go to
     * tmp[j][r], then into the rows of out. */
    double ta0[EDGE_BLOCK], ta1[EDGE_BLOCK], tb0[EDGE_BLOCK], tb1[EDGE_BLOCK], a2[EDGE_BLOCK], b2[EDGE_BLOCK];
    double tmp[EDGE_BLOCK * 8];
    for (int r = 0; r < EDGE_BLOCK; r++) {
        int live = r < count;
        ta0[r] = 1.0; ta1[r] = live ? a[r] : 0.0; tb0[r] = 1.0; tb1[r] = live ? b[r] : 0.0;
        a2[r] = 2.0 * ta1[r]; b2[r] = 2.0 * tb1[r];
    }
    for (int r = 0; r < count; r++) {
        if (n > 1) out[row[r] * n + 1] += w[r] * (b[r] - a[r]);
    }
    for (Py_ssize_t j0 = 2; j0 < n; j0 += 8) {
        int len = n - j0 < 8 ? (int)(n - j0) : 8;
        for (int jj = 0; jj < len; jj++) {
            double *t = tmp + jj * EDGE_BLOCK;
            for (int r = 0; r < EDGE_BLOCK; r++) {
                double ta = a2[r] * ta1[r] - ta0[r], tb = b2[r] * tb1[r] - tb0[r];
                t[r] = tb - ta;
                ta0[r] = ta1[r]; ta1[r] = ta;
                tb0[r] = tb1[r]; tb1[r] = tb;
            }
        }
        for (int r = 0; r < count; r++) {
            double *o = out + row[r] * n + j0;
            for (int jj = 0; jj < len; jj++) o[jj] += w[r] * tmp[jj * EDGE_BLOCK + r];
        }
    }
}

static PyObject *patch_features(PyObject *self, PyObject *args)
{
    PyObject *lo_o, *hi_o, *w_o, *out_o;
    Py_ssize_t rows;
    double span;
    if (!PyArg_ParseTuple(args, "OOOndO", &lo_o, &hi_o, &w_o, &rows, &span, &out_o)) {
        return NULL;
    }
    PyObject *const objs[4] = {lo_o, hi_o, w_o, out_o};
    static const char *const names[4] = {"lo", "hi", "w", "out"};
    static const int writable[4] = {0, 0, 0, 1};
    Py_buffer v[4];
    if (get_arrays(objs, v, 4, names, writable, NULL) < 0) return NULL;
    Py_buffer *lo_v = &v[0], *hi_v = &v[1], *w_v = &v[2], *out_v = &v[3];
    PyObject *result = NULL;
    Py_ssize_t edges = count_of(lo_v, 0), n_out = count_of(out_v, 0);
    if (rows <= 0 || !(span > 0.0) || count_of(hi_v, 0) != edges || count_of(w_v, 0) != edges
        || edges % rows != 0 || n_out % rows != 0) {
        PyErr_SetString(PyExc_ValueError, "patch_features: lo, hi, w must be (rows, P) and out (rows, N); span > 0");
        goto done;
    }
    {
        Py_ssize_t patches = edges / rows, n = n_out / rows;
        const double *lo_p = lo_v->buf, *hi_p = hi_v->buf, *w_p = w_v->buf;
        double *out_p = out_v->buf, scale = 2.0 / span;
        Py_ssize_t row[EDGE_BLOCK];
        double wb[EDGE_BLOCK], ab[EDGE_BLOCK], bb[EDGE_BLOCK];
        int count = 0;
        Py_BEGIN_ALLOW_THREADS
        memset(out_p, 0, (size_t)n_out * sizeof(double));
        for (Py_ssize_t i = 0; i < edges; i++) {
            double lo_c = clip(lo_p[i], 0.0, span), hi_c = clip(hi_p[i], 0.0, span);
            if (poison_if_nan(out_p + (i / patches) * n, n, lo_c, hi_c)) continue;
            if (!(hi_c > lo_c) || w_p[i] == 0.0) continue;      /* nothing on the span */
            row[count] = i / patches;
            wb[count] = w_p[i];
            ab[count] = clip(lo_c * scale - 1.0, -1.0, 1.0);
            bb[count] = clip(hi_c * scale - 1.0, -1.0, 1.0);
            if (++count == EDGE_BLOCK) {
                add_block(out_p, n, row, wb, ab, bb, count);
                count = 0;
            }
        }
        if (count) add_block(out_p, n, row, wb, ab, bb, count);
        Py_END_ALLOW_THREADS
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_arrays(v, 4);
    return result;
}

/* Sizes of the stepper's arrays; -1 (ValueError set) if they do not fit together.
 * update_t (n_work, n_state) = [Phi | G0 | G1] transposed; load_rows (N, n_loaded); work = [x; f_k; f_k+1]
 * (n_work = n_state + 2 n_loaded); features (2, N). */
typedef struct { Py_ssize_t n_features, n_loaded, n_work, n_state; } StepSizes;

static int step_sizes(const Py_buffer *update_t, const Py_buffer *load_rows, const Py_buffer *work,
                      const Py_buffer *features, StepSizes *z)
{
    z->n_features = count_of(features, 0) / 2;
    z->n_loaded = z->n_features ? count_of(load_rows, 0) / z->n_features : 0;
    z->n_work = count_of(work, 0);
    z->n_state = z->n_work - 2 * z->n_loaded;
    if (z->n_features <= 0 || count_of(features, 0) != 2 * z->n_features
        || z->n_loaded * z->n_features != count_of(load_rows, 0) || z->n_state <= 0
        || count_of(update_t, 0) != z->n_work * z->n_state) {
        PyErr_SetString(PyExc_ValueError, "exact_step: inconsistent sizes of update_t, load_rows, work, features");
        return -1;
    }
    return 0;
}

/* f_r = s_r @ load_rows into the tail of work, then x <- update @ work (column by column, so the
 * inner loop runs over independent rows). Returns -1 on allocation failure. */
static int advance(const double *update_t, const double *load_rows, double *work, const double *features,
                   const StepSizes *z)
{
    double *scratch = malloc((size_t)z->n_state * sizeof(double));
    if (!scratch) {
        PyErr_NoMemory();
        return -1;
    }
    for (int r = 0; r < 2; r++) {
        const double *s = features + r * z->n_features;
        double *f = work + z->n_state + r * z->n_loaded;
        for (Py_ssize_t i = 0; i < z->n_loaded; i++) f[i] = 0.0;
        for (Py_ssize_t j = 0; j < z->n_features; j++) {
            const double sj = s[j], *row = load_rows + j * z->n_loaded;
            for (Py_ssize_t i = 0; i < z->n_loaded; i++) f[i] += sj * row[i];
        }
    }
    for (Py_ssize_t i = 0; i < z->n_state; i++) scratch[i] = 0.0;
    for (Py_ssize_t c = 0; c < z->n_work; c++) {
        const double xc = work[c], *col = update_t + c * z->n_state;
        for (Py_ssize_t i = 0; i < z->n_state; i++) scratch[i] += col[i] * xc;
    }
    memcpy(work, scratch, (size_t)z->n_state * sizeof(double));
    free(scratch);
    return 0;
}

static PyObject *advance_state(PyObject *self, PyObject *args)
{
    PyObject *objs[4];
    if (!PyArg_ParseTuple(args, "OOOO", &objs[0], &objs[1], &objs[2], &objs[3])) {
        return NULL;
    }
    static const char *const names[4] = {"update_t", "load_rows", "work", "features"};
    static const int writable[4] = {0, 0, 1, 0};
    Py_buffer v[4];
    StepSizes z;
    if (get_arrays(objs, v, 4, names, writable, NULL) < 0) return NULL;
    int failed = step_sizes(&v[0], &v[1], &v[2], &v[3], &z) < 0 || advance(v[0].buf, v[1].buf, v[2].buf, v[3].buf, &z) < 0;
    release_arrays(v, 4);
    if (failed) return NULL;
    Py_RETURN_NONE;
}

static PyObject *exact_step(PyObject *self, PyObject *args)
{
    PyObject *objs[8];
    double dt, span;
    if (!PyArg_ParseTuple(args, "OOOOOOOOdd", &objs[0], &objs[1], &objs[2], &objs[3], &objs[4], &objs[5],
                          &objs[6], &objs[7], &dt, &span)) {
        return NULL;
    }
    static const char *const names[8] = {"update_t", "load_rows", "work", "features", "centre", "length",
                                         "force_per_length", "speed"};
    static const int writable[8] = {0, 0, 1, 1, 0, 0, 0, 0};
    Py_buffer v[8];
    PyObject *result = NULL;
    StepSizes z;
    if (get_arrays(objs, v, 8, names, writable, NULL) < 0) return NULL;
    if (step_sizes(&v[0], &v[1], &v[2], &v[3], &z) < 0) goto done;
    {
        Py_ssize_t patches = count_of(&v[4], 0);
        if (count_of(&v[5], 0) != patches || count_of(&v[6], 0) != patches || count_of(&v[7], 0) != patches
            || !(span > 0.0)) {
            PyErr_SetString(PyExc_ValueError, "exact_step: centre, length, force_per_length, speed differ in size");
            goto done;
        }
        const double *centre = v[4].buf, *length = v[5].buf, *w = v[6].buf, *speed = v[7].buf;
        double *features = v[3].buf;
        memset(features, 0, (size_t)(2 * z.n_features) * sizeof(double));
        for (int r = 0; r < 2; r++) {
            for (Py_ssize_t p = 0; p < patches; p++) {
                /* The edges of LoadPatches.edges(r dt), in the same floating-point operations. */
                double c = centre[p] + speed[p] * (r ? dt : 0.0), half = 0.5 * length[p];
                add_patch(features + r * z.n_features, z.n_features, w[p], c - half, c + half, span);
            }
        }
        if (advance(v[0].buf, v[1].buf, v[2].buf, features, &z) < 0) goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_arrays(v, 8);
    return result;
}

/* One run of modal_outputs over `steps` steps from the state z (split re/im, updated in place):
 * z_{k+1} = p z_k + h0 g_k + h1 g_{k+1} (g_k = 0 from row n_forces on), and
 * y_o[first + k + 1] = Re(W_o z_{k+1}) = sum_j (Re W_oj Re z_j - Im W_oj Im z_j), j ascending.
 * c: the modal constants split (pr, pi, ar, ai, br, bi: 6m); buf: 2 m SCAN_CHUNK doubles. */
MULTIVERSION static void scan_run(Py_ssize_t m, Py_ssize_t n_out, Py_ssize_t steps, Py_ssize_t n_forces,
                                  const double *restrict c, const double *restrict forces,
                                  const double *restrict wr, const double *restrict wi,
                                  double *restrict zr, double *restrict zi, double *restrict y,
                                  Py_ssize_t columns, Py_ssize_t first, double *restrict buf)
{
    const double *pr = c, *pim = c + m, *ar = c + 2 * m, *ai = c + 3 * m, *br = c + 4 * m, *bi = c + 5 * m;
    double *cr = buf, *ci = buf + m * SCAN_CHUNK;                 /* [j][kk] */
    for (Py_ssize_t k0 = 0; k0 < steps; k0 += SCAN_CHUNK) {
        Py_ssize_t len = steps - k0 < SCAN_CHUNK ? steps - k0 : SCAN_CHUNK;
        for (Py_ssize_t kk = 0; kk < len; kk++) {
            Py_ssize_t k = k0 + kk;
            if (k + 1 < n_forces) {
                const double *g0 = forces + 2 * k * m, *g1 = g0 + 2 * m;
                for (Py_ssize_t j = 0; j < m; j++) {
                    double ur = (ar[j] * g0[2 * j] - ai[j] * g0[2 * j + 1]) + (br[j] * g1[2 * j] - bi[j] * g1[2 * j + 1]);
                    double ui = (ar[j] * g0[2 * j + 1] + ai[j] * g0[2 * j]) + (br[j] * g1[2 * j + 1] + bi[j] * g1[2 * j]);
                    double re = (pr[j] * zr[j] - pim[j] * zi[j]) + ur, im = (pr[j] * zi[j] + pim[j] * zr[j]) + ui;
                    zr[j] = re; zi[j] = im;
                }
            } else if (k < n_forces) {
                const double *g0 = forces + 2 * k * m;
                for (Py_ssize_t j = 0; j < m; j++) {
                    double ur = ar[j] * g0[2 * j] - ai[j] * g0[2 * j + 1];
                    double ui = ar[j] * g0[2 * j + 1] + ai[j] * g0[2 * j];
                    double re = (pr[j] * zr[j] - pim[j] * zi[j]) + ur, im = (pr[j] * zi[j] + pim[j] * zr[j]) + ui;
                    zr[j] = re; zi[j] = im;
                }
            } else {
                for (Py_ssize_t j = 0; j < m; j++) {
                    double re = pr[j] * zr[j] - pim[j] * zi[j], im = pr[j] * zi[j] + pim[j] * zr[j];
                    zr[j] = re; zi[j] = im;
                }
            }
            for (Py_ssize_t j = 0; j < m; j++) {
                cr[j * SCAN_CHUNK + kk] = zr[j];
                ci[j * SCAN_CHUNK + kk] = zi[j];
            }
        }
        for (Py_ssize_t o = 0; o < n_out; o++) {
            double *yo = y + o * columns + first + k0 + 1;
            for (Py_ssize_t kk = 0; kk < len; kk++) yo[kk] = 0.0;
            for (Py_ssize_t j = 0; j < m; j++) {
                const double a = wr[o * m + j], b = wi[o * m + j], *xr = cr + j * SCAN_CHUNK, *xi = ci + j * SCAN_CHUNK;
                for (Py_ssize_t kk = 0; kk < len; kk++) yo[kk] += a * xr[kk] - b * xi[kk];
            }
        }
    }
}

static PyObject *modal_outputs(PyObject *self, PyObject *args)
{
    PyObject *objs[7];
    Py_ssize_t first, steps;
    if (!PyArg_ParseTuple(args, "OOOOOOOnn", &objs[0], &objs[1], &objs[2], &objs[3], &objs[4], &objs[5],
                          &objs[6], &first, &steps)) {
        return NULL;
    }
    static const char *const names[7] = {"poles", "hold0", "hold1", "forces", "outputs", "state", "y"};
    static const int writable[7] = {0, 0, 0, 0, 0, 1, 1}, is_complex[7] = {1, 1, 1, 1, 1, 1, 0};
    Py_buffer v[7];
    PyObject *result = NULL;
    double *ws = NULL;
    if (get_arrays(objs, v, 7, names, writable, is_complex) < 0) return NULL;
    const Py_buffer *pv = &v[0], *h0v = &v[1], *h1v = &v[2], *gv = &v[3], *wv = &v[4], *sv = &v[5], *yv = &v[6];
    /* Shapes: poles, hold0, hold1, state (B, m); forces (B, K, m) for steps first, first + 1, ...;
     * outputs (n_out, m); y (B, n_out, T + 1), filled at columns first + 1 .. first + steps. */
    if (pv->ndim != 2 || h0v->ndim != 2 || h1v->ndim != 2 || sv->ndim != 2 || gv->ndim != 3 || wv->ndim != 2
        || yv->ndim != 3 || h0v->len != pv->len || h1v->len != pv->len || sv->len != pv->len
        || h0v->shape[0] != pv->shape[0] || h1v->shape[0] != pv->shape[0] || sv->shape[0] != pv->shape[0]
        || gv->shape[0] != pv->shape[0] || gv->shape[2] != pv->shape[1] || wv->shape[1] != pv->shape[1]
        || yv->shape[0] != pv->shape[0] || yv->shape[1] != wv->shape[0] || first < 0 || steps < 0
        || first + steps > yv->shape[2] - 1) {
        PyErr_SetString(PyExc_ValueError, "modal_outputs: poles, hold0, hold1, state (B, m), forces (B, K, m), "
                        "outputs (n_out, m), y (B, n_out, T+1), 0 <= first, first + steps <= T");
        goto done;
    }
    {
        Py_ssize_t runs = pv->shape[0], m = pv->shape[1], n_forces = gv->shape[1], n_out = wv->shape[0];
        Py_ssize_t columns = yv->shape[2];
        const double *poles = pv->buf, *hold0 = h0v->buf, *hold1 = h1v->buf, *forces = gv->buf, *w = wv->buf;
        double *state = sv->buf, *y = yv->buf;
        ws = malloc((size_t)(8 * m + 2 * n_out * m + 2 * m * SCAN_CHUNK + 1) * sizeof(double));
        if (!ws) { PyErr_NoMemory(); goto done; }
        double *c = ws, *zr = ws + 6 * m, *zi = ws + 7 * m, *wr = ws + 8 * m, *wi = wr + n_out * m;
        double *buf = wi + n_out * m;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t o = 0; o < n_out * m; o++) { wr[o] = w[2 * o]; wi[o] = w[2 * o + 1]; }
        for (Py_ssize_t b = 0; b < runs; b++) {
            const double *sources[3] = {poles + 2 * b * m, hold0 + 2 * b * m, hold1 + 2 * b * m};
            for (int q = 0; q < 3; q++) {
                for (Py_ssize_t j = 0; j < m; j++) {
                    c[2 * q * m + j] = sources[q][2 * j];
                    c[(2 * q + 1) * m + j] = sources[q][2 * j + 1];
                }
            }
            double *z = state + 2 * b * m;
            for (Py_ssize_t j = 0; j < m; j++) { zr[j] = z[2 * j]; zi[j] = z[2 * j + 1]; }
            scan_run(m, n_out, steps, n_forces, c, forces + 2 * b * n_forces * m, wr, wi, zr, zi,
                     y + b * n_out * columns, columns, first, buf);
            for (Py_ssize_t j = 0; j < m; j++) { z[2 * j] = zr[j]; z[2 * j + 1] = zi[j]; }
        }
        Py_END_ALLOW_THREADS
    }
    result = Py_None;
    Py_INCREF(result);
done:
    free(ws);
    release_arrays(v, 7);
    return result;
}

static PyMethodDef methods[] = {
    {"patch_features", patch_features, METH_VARARGS,
     "patch_features(lo, hi, w, rows, span_length, out): Chebyshev load features of uniform patches."},
    {"exact_step", exact_step, METH_VARARGS,
     "exact_step(update_t, load_rows, work, features, centre, length, force_per_length, speed, dt, "
     "span_length): one ExactStepper step."},
    {"advance_state", advance_state, METH_VARARGS,
     "advance_state(update_t, load_rows, work, features): one ExactStepper step from given features."},
    {"modal_outputs", modal_outputs, METH_VARARGS,
     "modal_outputs(poles, hold0, hold1, forces, outputs, state, y, first, steps): outputs of the modal recurrences."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_kernels", "Compiled inner loops of maglev_guideway.model.", -1, methods,
};

PyMODINIT_FUNC PyInit__kernels(void)
{
    return PyModule_Create(&module);
}
