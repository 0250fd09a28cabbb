/*
 * Compiled inner loops of maglev_guideway.model (no ROS, no numpy C API: plain buffers).
 *
 * Seven kernels, each the compiled twin of a numpy implementation in kernels.py / integrators.py /
 * response.py / interface.py that stays in use where this module is not built, and that the tests
 * compare it to:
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
 *   interface_rail(plan, q, qdot, x, v, out)
 *   interface_predict(plan, q, qdot, x0, v, f0, cache, out)
 *   interface_features(cache, f_start, f_end, out)
 *       the strong coupling's guideway side (interface.InterfaceJacobian: the rail readout under
 *       the magnets, the rail prediction r_hat, rdot_hat, S, S' of a step, the load features of
 *       the strong step); see "The strong coupling's guideway side" below.
 *
 * Arrays are C-contiguous float64 (complex128 for the modal arrays); sizes are checked and
 * a mismatch raises ValueError. Every loop runs in a fixed order, so results are deterministic.
 *
 * The static cores of these entry points (on C arrays) also serve the monolithic coupled run's
 * loop, maglev_guideway/studies/_coupled_kernels.c, which compiles this file into its own module
 * with MAGLEV_KERNEL_CORES_ONLY defined (this file's Python module table is then left out).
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

MULTIVERSION static void outer_sum(Py_ssize_t M, Py_ssize_t N, Py_ssize_t K, const double *A, Py_ssize_t lda,
                                   const double *B, Py_ssize_t ldb, double *C, Py_ssize_t ldc, int accumulate);

/* f_r = s_r @ load_rows into the tail of work, then x <- update @ work: each element the sum of its
 * terms in ascending order (column by column of update^T; outer_sum's register blocks over the
 * rows); scratch: n_state doubles. head: 1 when scratch holds the sums over the first n_state terms
 * already, Phi x as outer_sum sums it (the strong step's prediction has them: predict_from's phi_w),
 * which the sums then continue from (the same doubles). */
static void advance_core(const double *update_t, const double *load_rows, double *work, const double *features,
                         const StepSizes *z, int head, double *scratch)
{
    const Py_ssize_t ns = z->n_state;
    for (int r = 0; r < 2; r++) {
        outer_sum(1, z->n_loaded, z->n_features, features + r * z->n_features, 1, load_rows, z->n_loaded,
                  work + ns + r * z->n_loaded, z->n_loaded, 0);
    }
    if (head) outer_sum(1, ns, z->n_work - ns, work + ns, 1, update_t + ns * ns, ns, scratch, ns, 1);
    else outer_sum(1, ns, z->n_work, work, 1, update_t, ns, scratch, ns, 0);
    memcpy(work, scratch, (size_t)ns * sizeof(double));
}

/* advance_core with its scratch from the heap. Returns -1 on allocation failure. */
static int advance(const double *update_t, const double *load_rows, double *work, const double *features,
                   const StepSizes *z)
{
    double *scratch = malloc((size_t)z->n_state * sizeof(double));
    if (!scratch) {
        PyErr_NoMemory();
        return -1;
    }
    advance_core(update_t, load_rows, work, features, z, 0, scratch);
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

/* ---------------------------------------------------------------------------------------------
 * The strong coupling's guideway side (interface.InterfaceJacobian, modal formulations): the rail
 * readout under the magnets, the rail prediction of a step and the load features of the strong
 * step, from a plan packed once (InterfaceJacobian._pack_plan):
 *
 *   [nq, nl, nf, deg, span, length, dt, then Phi^T (ns x ns, ns = 2 nq), Gamma0_l^T, Gamma1_l^T
 *    (nl x ns each), B_l^T (nf x nl), A_int^T, A_defl^T (nq x deg each),
 *    K_1 = A_int Gamma1_q, K_2 = A_defl Gamma1_q, K_3 = A_int Gamma1_qdot (deg x nl each)]
 *
 * with Gamma{0,1}_l = Gamma_force{0,1}[:, loaded] and B_l = load_input[loaded] (the loaded
 * generalised coordinates: Gamma_force B = Gamma_l B_l exactly), Gamma1_q, Gamma1_qdot its q and
 * qdot rows, and A_int, A_defl the Chebyshev coefficients of Phi(x)/l and z_rail(x)/l per mode
 * (readout.FootprintSeries). The Chebyshev polynomials of 2x/L - 1 at the (clipped) footprint
 * edges come from the three-term recurrence of add_difference, all edges side by side. Every
 * product is a sum of outer products (outer_sum), each element summing its terms in ascending
 * order (the order of a plain dot product); the internal arrays over magnets are padded to a
 * multiple of 4 columns (footprint_polynomials: padding footprints that read exactly 0).
 * --------------------------------------------------------------------------------------------- */
enum { PL_NQ, PL_NL, PL_NF, PL_DEG, PL_SPAN, PL_LENGTH, PL_DT, PL_HEADER };

typedef struct {
    Py_ssize_t nq, ns, nl, nf, deg, width;
    Py_ssize_t read0;       /* the coordinates below it have no readout: rows of A_int^T, A_defl^T all 0 */
    double span, length, dt, scale, half, inv_l;
    const double *phi_t, *g0_t, *g1_t, *bl_t, *a_int_t, *a_defl_t, *k1, *k2, *k3;
} Plan;

static int get_plan(PyObject *obj, Py_buffer *view, Plan *p)
{
    if (get_array(obj, view, 0, 0, "plan") < 0) return -1;
    const double *h = view->buf;
    Py_ssize_t count = count_of(view, 0);
    if (count >= PL_HEADER) {
        p->nq = (Py_ssize_t)h[PL_NQ]; p->nl = (Py_ssize_t)h[PL_NL]; p->nf = (Py_ssize_t)h[PL_NF];
        p->deg = (Py_ssize_t)h[PL_DEG];
        p->ns = 2 * p->nq;
        p->width = p->nf > p->deg ? p->nf : p->deg;
        p->span = h[PL_SPAN]; p->length = h[PL_LENGTH]; p->dt = h[PL_DT];
    }
    if (count < PL_HEADER || p->nq < 1 || p->nl < 0 || p->nf < 1 || p->deg < 1 || !(p->span > 0.0)
        || !(p->length > 0.0)
        || count != PL_HEADER + p->ns * p->ns + 2 * p->nl * p->ns + p->nf * p->nl + 2 * p->nq * p->deg
                    + 3 * p->deg * p->nl) {
        PyErr_SetString(PyExc_ValueError, "plan: expected the float64 array of InterfaceJacobian._pack_plan");
        PyBuffer_Release(view);
        return -1;
    }
    p->scale = 2.0 / p->span;
    p->half = 0.5 * p->length;
    p->inv_l = 1.0 / p->length;
    p->phi_t = h + PL_HEADER;
    p->g0_t = p->phi_t + p->ns * p->ns;
    p->g1_t = p->g0_t + p->nl * p->ns;
    p->bl_t = p->g1_t + p->nl * p->ns;
    p->a_int_t = p->bl_t + p->nf * p->nl;
    p->a_defl_t = p->a_int_t + p->nq * p->deg;
    p->k1 = p->a_defl_t + p->nq * p->deg;
    p->k2 = p->k1 + p->deg * p->nl;
    p->k3 = p->k2 + p->deg * p->nl;
    for (p->read0 = 0; p->read0 < p->nq; p->read0++) {
        const double *ri = p->a_int_t + p->read0 * p->deg, *rd = p->a_defl_t + p->read0 * p->deg;
        Py_ssize_t j = 0;
        while (j < p->deg && ri[j] == 0.0 && rd[j] == 0.0) j++;
        if (j < p->deg) break;
    }
    return 0;
}

static Py_ssize_t round4(Py_ssize_t n) { return (n + 3) & ~(Py_ssize_t)3; }

/* Four doubles as one vector (GCC/Clang vector extensions: AVX2 or two SSE2/NEON registers);
 * lane-wise IEEE operations, no contraction (-ffp-contract=off), so each lane computes what the
 * scalar code would. */
typedef double v4d __attribute__((vector_size(32)));
#if defined(__GNUC__) && !defined(__clang__)
/* (the vector helpers are always inlined: the ABI of a vector argument GCC warns about is not used) */
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

static inline __attribute__((always_inline)) v4d load4(const double *p) { v4d v; memcpy(&v, p, sizeof v); return v; }
static inline __attribute__((always_inline)) void store4(double *p, v4d v) { memcpy(p, &v, sizeof v); }

/* One block of outer_sum: 4 rows x (4 nv) columns of C kept in registers (nv = 1 or 2 literal). */
static inline __attribute__((always_inline)) void outer_block4(const int nv, Py_ssize_t K, const double *A,
                                                               Py_ssize_t lda, const double *B, Py_ssize_t ldb,
                                                               double *C, Py_ssize_t ldc, int accumulate)
{
    v4d acc[4][2];
    for (int a = 0; a < 4; a++) {
        for (int b = 0; b < nv; b++) acc[a][b] = accumulate ? load4(C + a * ldc + 4 * b) : (v4d){0.0, 0.0, 0.0, 0.0};
    }
    for (Py_ssize_t j = 0; j < K; j++) {
        const double *aj = A + j * lda, *bj = B + j * ldb;
        v4d bv[2];
        for (int b = 0; b < nv; b++) bv[b] = load4(bj + 4 * b);
        for (int a = 0; a < 4; a++) {
            const double x = aj[a];
            for (int b = 0; b < nv; b++) acc[a][b] += x * bv[b];
        }
    }
    for (int a = 0; a < 4; a++) {
        for (int b = 0; b < nv; b++) store4(C + a * ldc + 4 * b, acc[a][b]);
    }
}

/* One row x (4 nv) columns (nv = 1 .. ROW_VECTORS literal). A row's sums are independent chains
 * of additions, one per vector of columns: a wide block keeps enough of them in flight that the
 * adds' latency does not bound the loop (the row products of the strong step have K = 12 .. 68). */
#define ROW_VECTORS 8
static inline __attribute__((always_inline)) void outer_block1(const int nv, Py_ssize_t K, const double *A,
                                                               Py_ssize_t lda, const double *B, Py_ssize_t ldb,
                                                               double *C, int accumulate)
{
    v4d acc[ROW_VECTORS];
    for (int b = 0; b < nv; b++) acc[b] = accumulate ? load4(C + 4 * b) : (v4d){0.0, 0.0, 0.0, 0.0};
    for (Py_ssize_t j = 0; j < K; j++) {
        const double x = A[j * lda], *bj = B + j * ldb;
        for (int b = 0; b < nv; b++) acc[b] += x * load4(bj + 4 * b);
    }
    for (int b = 0; b < nv; b++) store4(C + 4 * b, acc[b]);
}

/* C (M x N, row stride ldc) = [C +] sum_j A[j] (x) B[j]: A (K x M, row stride lda), B (K x N, row
 * stride ldb), i.e. C = A^T B; every element sums its K terms in ascending j. */
MULTIVERSION static void outer_sum(Py_ssize_t M, Py_ssize_t N, Py_ssize_t K, const double *A, Py_ssize_t lda,
                                   const double *B, Py_ssize_t ldb, double *C, Py_ssize_t ldc, int accumulate)
{
    Py_ssize_t i = 0;
    for (; i + 4 <= M; i += 4) {
        Py_ssize_t k = 0;
        for (; k + 8 <= N; k += 8) outer_block4(2, K, A + i, lda, B + k, ldb, C + i * ldc + k, ldc, accumulate);
        for (; k + 4 <= N; k += 4) outer_block4(1, K, A + i, lda, B + k, ldb, C + i * ldc + k, ldc, accumulate);
        for (; k < N; k++) {
            for (Py_ssize_t a = 0; a < 4; a++) {
                double acc = accumulate ? C[(i + a) * ldc + k] : 0.0;
                for (Py_ssize_t j = 0; j < K; j++) acc += A[j * lda + i + a] * B[j * ldb + k];
                C[(i + a) * ldc + k] = acc;
            }
        }
    }
    for (; i < M; i++) {
        Py_ssize_t k = 0;
        for (; k + 4 * ROW_VECTORS <= N; k += 4 * ROW_VECTORS) {
            outer_block1(ROW_VECTORS, K, A + i, lda, B + k, ldb, C + i * ldc + k, accumulate);
        }
        const double *a = A + i, *b = B + k;
        double *c = C + i * ldc + k;
        switch ((N - k) / 4) {                           /* the rest of the vectors in one block */
        case 7: outer_block1(7, K, a, lda, b, ldb, c, accumulate); break;
        case 6: outer_block1(6, K, a, lda, b, ldb, c, accumulate); break;
        case 5: outer_block1(5, K, a, lda, b, ldb, c, accumulate); break;
        case 4: outer_block1(4, K, a, lda, b, ldb, c, accumulate); break;
        case 3: outer_block1(3, K, a, lda, b, ldb, c, accumulate); break;
        case 2: outer_block1(2, K, a, lda, b, ldb, c, accumulate); break;
        case 1: outer_block1(1, K, a, lda, b, ldb, c, accumulate); break;
        default: break;
        }
        k += 4 * ((N - k) / 4);
        for (; k < N; k++) {
            double acc = accumulate ? C[i * ldc + k] : 0.0;
            for (Py_ssize_t j = 0; j < K; j++) acc += A[j * lda + i] * B[j * ldb + k];
            C[i * ldc + k] = acc;
        }
    }
}

/* t[j * m + e] = T_j(x_e), j < terms, e < m (a multiple of 4): edge e clipped to the span, mapped
 * to [-1, 1] as add_patch does (clip(e_c 2/L - 1, -1, 1); NaN stays NaN); the recurrences of all
 * edges run side by side, T_j = (2 x) T_{j-1} - T_{j-2}, 4 edges a vector. */
MULTIVERSION static void edge_polynomials(const Plan *p, const double *edges, Py_ssize_t m, Py_ssize_t terms,
                                          double *t)
{
    double *t1 = t + m;
    for (Py_ssize_t e = 0; e < m; e++) {
        t[e] = 1.0;
        if (terms > 1) t1[e] = clip(clip(edges[e], 0.0, p->span) * p->scale - 1.0, -1.0, 1.0);
    }
    for (Py_ssize_t j = 2; j < terms; j++) {
        const double *a = t + (j - 2) * m, *b = t + (j - 1) * m;
        double *c = t + j * m;
        for (Py_ssize_t e = 0; e < m; e += 4) store4(c + e, (2.0 * load4(t1 + e)) * load4(b + e) - load4(a + e));
    }
}

/* On the span strictly: the edge's transport term runs at the magnet's speed. */
static double on_span(const Plan *p, double e, double v)
{
    return (e > 0.0 && e < p->span) ? v : 0.0;
}

/* Doubles of scratch rail_series needs (rail_core: rail_scratch). */
static size_t rail_series_scratch(const Plan *p, Py_ssize_t n)
{
    return (size_t)(3 * p->deg + 6 * round4(n));
}

/* The footprints of magnets centred at x (n), as the columns of the strong coupling's arrays over
 * edges: the rear edges x - l/2 in [0, n4), the front edges x + l/2 in [n4, 2 n4) (n4 = round4(n));
 * a padding column is an edge at 0 at both ends, so that its differences T_j(b) - T_j(a) are 0
 * exactly. t (terms x 2 n4): T_j at the edges (edge_polynomials); edges: 2 n4 doubles of scratch. */
static void footprint_polynomials(const Plan *p, Py_ssize_t n, const double *x, Py_ssize_t terms, double *edges,
                                  double *t)
{
    const Py_ssize_t n4 = round4(n);
    for (Py_ssize_t e = 0; e < 2 * n4; e++) edges[e] = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        edges[i] = x[i] - p->half;           /* rear */
        edges[n4 + i] = x[i] + p->half;      /* front */
    }
    edge_polynomials(p, edges, 2 * n4, terms, t);
}

/* d (rows x n4) = T_j(b) - T_j(a) of footprint_polynomials' t (row j = 0: exactly 0, T_0 cancels);
 * n4 a multiple of 4, as the vector loops below over the footprints' columns need. */
MULTIVERSION static void footprint_differences(Py_ssize_t n4, Py_ssize_t rows, const double *t, double *d)
{
    for (Py_ssize_t j = 0; j < rows; j++) {
        const double *a = t + j * 2 * n4, *b = a + n4;
        for (Py_ssize_t c = 0; c < n4; c += 4) store4(d + j * n4 + c, load4(b + c) - load4(a + c));
    }
}

/* e (rows x n4) = v_b T_j(b) - v_a T_j(a) of footprint_polynomials' t, the edges' speeds va, vb (n4). */
MULTIVERSION static void transport_differences(Py_ssize_t n4, Py_ssize_t rows, const double *t, const double *va,
                                               const double *vb, double *e)
{
    for (Py_ssize_t j = 0; j < rows; j++) {
        const double *a = t + j * 2 * n4, *b = a + n4;
        for (Py_ssize_t c = 0; c < n4; c += 4) {
            store4(e + j * n4 + c, load4(vb + c) * load4(b + c) - load4(va + c) * load4(a + c));
        }
    }
}

/* u (nf x n4) = d / l: the load features per unit force of the footprints (ModalGuideway.load_features
 * of 1/l N/m, transposed) from their footprint_differences d. */
MULTIVERSION static void unit_features(const Plan *p, Py_ssize_t n4, const double *d, double *u)
{
    const double inv_l = p->inv_l;
    for (Py_ssize_t k = 0; k < p->nf * n4; k += 4) store4(u + k, load4(d + k) * inv_l);
}

/* out[j] = sum_i u[j * stride + i] f[i] (j < nf, i < n, i ascending): the load features of the
 * forces f from the features per unit force u (nf rows). */
static void load_features(const double *u, Py_ssize_t stride, const double *f, Py_ssize_t n, Py_ssize_t nf,
                          double *out)
{
    for (Py_ssize_t j = 0; j < nf; j++) {
        const double *uj = u + j * stride;
        double acc = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) acc += uj[i] * f[i];
        out[j] = acc;
    }
}

/* r, rdot (out: n each) of the footprints centred at x (n) moving at v from the state (q, qdot),
 * given t: footprint_polynomials of x (>= deg rows). The coordinates below p->read0 have no
 * readout (their rows of A_int^T, A_defl^T are 0: the bridge's), so the coefficient sums start
 * there: the terms left out are +-0.0 (q finite), which leave a sum from +0.0 unchanged. */
static void rail_series(const Plan *p, Py_ssize_t n, const double *q, const double *qd, const double *x,
                        const double *v, const double *t, double *out, double *ws)
{
    const Py_ssize_t deg = p->deg, nq = p->nq, r0 = p->read0, n4 = round4(n), m = 2 * n4;
    double *ci = ws, *cd = ci + deg, *cz = cd + deg, *acc = cz + deg;
    /* coefficients of Phi q/l, Phi qdot/l, z q/l */
    outer_sum(1, deg, nq - r0, q + r0, 1, p->a_int_t + r0 * deg, deg, ci, deg, 0);
    outer_sum(1, deg, nq - r0, qd + r0, 1, p->a_int_t + r0 * deg, deg, cd, deg, 0);
    outer_sum(1, deg, nq - r0, q + r0, 1, p->a_defl_t + r0 * deg, deg, cz, deg, 0);
    /* the series at every edge: rows (ci, cd, cz) over the edges (rear, then front) */
    outer_sum(1, m, deg, ci, 1, t, m, acc, m, 0);
    outer_sum(1, m, deg, cd, 1, t, m, acc + m, m, 0);
    outer_sum(1, m, deg, cz, 1, t, m, acc + 2 * m, m, 0);
    /* rear and front as products of one shape: a footprint wholly off the span reads 0 */
    for (Py_ssize_t i = 0; i < n; i++) {
        const double a = x[i] - p->half, b = x[i] + p->half;
        out[i] = acc[n4 + i] - acc[i];
        out[n + i] = (acc[m + n4 + i] - acc[m + i]) + on_span(p, b, v[i]) * acc[2 * m + n4 + i]
                     - on_span(p, a, v[i]) * acc[2 * m + i];
    }
}

/* Doubles of scratch rail_core needs. */
static size_t rail_scratch(const Plan *p, Py_ssize_t n)
{
    const Py_ssize_t m = 2 * round4(n);
    return rail_series_scratch(p, n) + (size_t)(m + p->deg * m);
}

/* rail_series of the footprints at x, their polynomials computed here. */
static void rail_core(const Plan *p, Py_ssize_t n, const double *q, const double *qd, const double *x,
                      const double *v, double *out, double *ws)
{
    double *edges = ws, *t = edges + 2 * round4(n);
    footprint_polynomials(p, n, x, p->deg, edges, t);
    rail_series(p, n, q, qd, x, v, t, out, t + p->deg * 2 * round4(n));
}

/* interface_rail(plan, q, qdot, x, v, out): InterfaceJacobian.rail. out[0..n) = r (m),
 * out[n..2n) = rdot (m/s) under footprints centred at x moving at v: r = [Phi(b) - Phi(a)] q / l,
 * rdot = [Phi(b) - Phi(a)] qdot / l + v_b z(b) / l - v_a z(a) / l (v_e = v while the edge e is on
 * the span), from the coefficients of Phi q/l, Phi qdot/l and z q/l. */
static PyObject *interface_rail(PyObject *self, PyObject *args)
{
    PyObject *objs[5], *plan_o;
    if (!PyArg_ParseTuple(args, "OOOOOO", &plan_o, &objs[0], &objs[1], &objs[2], &objs[3], &objs[4])) return NULL;
    static const char *const names[5] = {"q", "qdot", "x", "v", "out"};
    static const int writable[5] = {0, 0, 0, 0, 1};
    Py_buffer pv, v[5];
    Plan p;
    PyObject *result = NULL;
    double *ws = NULL;
    if (get_plan(plan_o, &pv, &p) < 0) return NULL;
    if (get_arrays(objs, v, 5, names, writable, NULL) < 0) {
        PyBuffer_Release(&pv);
        return NULL;
    }
    Py_ssize_t n = count_of(&v[2], 0);
    if (count_of(&v[0], 0) != p.nq || count_of(&v[1], 0) != p.nq || count_of(&v[3], 0) != n
        || count_of(&v[4], 0) != 2 * n) {
        PyErr_SetString(PyExc_ValueError, "interface_rail: q, qdot (nq), x, v (n), out (2n)");
        goto done;
    }
    ws = malloc(rail_scratch(&p, n) * sizeof(double));
    if (!ws) { PyErr_NoMemory(); goto done; }
    Py_BEGIN_ALLOW_THREADS
    rail_core(&p, n, v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf, ws);
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    free(ws);
    release_arrays(v, 5);
    PyBuffer_Release(&pv);
    return result;
}

/* Doubles of scratch predict_from needs. */
static size_t predict_from_scratch(const Plan *p, Py_ssize_t n)
{
    const Py_ssize_t n4 = round4(n);
    return (size_t)(p->width * n4 + p->deg * n4 + 3 * n4 + 3 * p->nl * n4 + 2 * n4 * n4 + 2 * p->nl + 3 * p->ns
                    + 3 * p->deg);
}

/* The prediction of a step (InterfaceJacobian.predict) from the footprints at x1 = x_{k+1} (n;
 * t1: their footprint_polynomials, width rows) and s0 = U_k F_k (nf): u1 (nf x n4, written) =
 * U_{k+1} (unit_features of the footprints at x1) and, with q != NULL, out[n..) = r_hat,
 * rdot_hat, S, S' and phi_w (ns, written) = Phi w (advance_core's head):
 *
 *   dp = T(b) - T(a), ed = v_b T(b) - v_a T(a) of the footprints [a, b] at x1 (deg x n)
 *   P = B_l U_{k+1} (nl x n);   the rows R = dp^T A_int, R_e = ed^T A_defl (n x nq)
 *   free = (Phi w + Gamma0_l (B_l s0)) + Gamma1_l (P F_k)          (w = [q; qdot])
 *   r_hat = dp^T (A_int free_q),  rdot_hat = ed^T (A_defl free_q) + dp^T (A_int free_qdot)
 *   S = R Gamma1_q P = (K_1^T dp)^T P,  S' = (K_2^T ed + K_3^T dp)^T P
 *
 * The row j = 0 of dp and U_{k+1} is 0 (T_0 cancels): the sums over it start at j = 1 (its
 * terms are +-0.0, which leave a sum from +0.0 unchanged); likewise from p->read0 over the
 * coordinates (rail_series). */
static void predict_from(const Plan *p, Py_ssize_t n, const double *x1, const double *v, const double *f0,
                         const double *q, const double *qd, const double *t1, const double *s0, double *u1,
                         double *out, double *phi_w, double *ws)
{
    const Py_ssize_t ns = p->ns, nq = p->nq, nl = p->nl, nf = p->nf, deg = p->deg, width = p->width;
    const Py_ssize_t n4 = round4(n), r0 = p->read0;
    double *dp = ws, *ed = dp + width * n4, *va = ed + deg * n4, *vb = va + n4, *acc = vb + n4;
    double *P = acc + n4, *Y1 = P + nl * n4, *Y2 = Y1 + nl * n4, *S = Y2 + nl * n4, *Sp = S + n4 * n4;
    double *p0 = Sp + n4 * n4, *pf = p0 + nl, *fa = phi_w, *fb = pf + nl, *fc = fb + ns, *free_ = fc + ns;
    double *ci = free_ + ns, *cd = ci + deg, *cz = cd + deg;
    footprint_differences(n4, width, t1, dp);
    unit_features(p, n4, dp, u1);
    if (q == NULL) return;
    for (Py_ssize_t c = 0; c < n4; c++) {               /* (padding: speed 0, so ed is 0 there too) */
        va[c] = c < n ? on_span(p, x1[c] - p->half, v[c]) : 0.0;
        vb[c] = c < n ? on_span(p, x1[c] + p->half, v[c]) : 0.0;
    }
    transport_differences(n4, deg, t1, va, vb, ed);
    /* P = B_l U_{k+1}; Y1 = K_1^T dp; Y2 = K_2^T ed + K_3^T dp; S = Y1^T P, S' = Y2^T P */
    outer_sum(nl, n4, nf - 1, p->bl_t + nl, nl, u1 + n4, n4, P, n4, 0);
    outer_sum(nl, n4, deg - 1, p->k1 + nl, nl, dp + n4, n4, Y1, n4, 0);
    outer_sum(nl, n4, deg, p->k2, nl, ed, n4, Y2, n4, 0);
    outer_sum(nl, n4, deg - 1, p->k3 + nl, nl, dp + n4, n4, Y2, n4, 1);
    outer_sum(n4, n4, nl, Y1, n4, P, n4, S, n4, 0);
    outer_sum(n4, n4, nl, Y2, n4, P, n4, Sp, n4, 0);
    double *rhat = out + n, *rdhat = rhat + n, *So = rdhat + n, *Spo = So + n * n;
    for (Py_ssize_t i = 0; i < n; i++) {
        memcpy(So + i * n, S + i * n4, (size_t)n * sizeof(double));
        memcpy(Spo + i * n, Sp + i * n4, (size_t)n * sizeof(double));
    }
    /* free = (Phi w + Gamma0_l p0) + Gamma1_l (P F_k), p0 = B_l s0 */
    outer_sum(1, nl, nf, s0, 1, p->bl_t, nl, p0, nl, 0);
    for (Py_ssize_t k = 0; k < nl; k++) {
        double a = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) a += P[k * n4 + i] * f0[i];
        pf[k] = a;
    }
    outer_sum(1, ns, nq, q, 1, p->phi_t, ns, fa, ns, 0);
    outer_sum(1, ns, nq, qd, 1, p->phi_t + nq * ns, ns, fa, ns, 1);
    outer_sum(1, ns, nl, p0, 1, p->g0_t, ns, fb, ns, 0);
    outer_sum(1, ns, nl, pf, 1, p->g1_t, ns, fc, ns, 0);
    for (Py_ssize_t r = 0; r < ns; r++) free_[r] = (fa[r] + fb[r]) + fc[r];
    /* r_hat, rdot_hat from the coefficients of the free response */
    outer_sum(1, deg, nq - r0, free_ + r0, 1, p->a_int_t + r0 * deg, deg, ci, deg, 0);
    outer_sum(1, deg, nq - r0, free_ + nq + r0, 1, p->a_int_t + r0 * deg, deg, cd, deg, 0);
    outer_sum(1, deg, nq - r0, free_ + r0, 1, p->a_defl_t + r0 * deg, deg, cz, deg, 0);
    outer_sum(1, n4, deg - 1, ci + 1, 1, dp + n4, n4, acc, n4, 0);
    memcpy(rhat, acc, (size_t)n * sizeof(double));
    outer_sum(1, n4, deg, cz, 1, ed, n4, acc, n4, 0);
    outer_sum(1, n4, deg - 1, cd + 1, 1, dp + n4, n4, acc, n4, 1);
    memcpy(rdhat, acc, (size_t)n * sizeof(double));
}

/* Doubles of scratch predict_core needs. */
static size_t predict_scratch(const Plan *p, Py_ssize_t n)
{
    const Py_ssize_t n4 = round4(n);
    return predict_from_scratch(p, n) + (size_t)(2 * n4 + (p->nf + p->width) * 2 * n4 + 2 * p->nf * n4 + p->nf
                                                 + p->ns);
}

/* x1 = x0 + v dt (out[0..n)) and the load features per unit force of the footprints at x0 (U_k)
 * and x1 (U_{k+1}) into cache (2 nf x n, U_k then U_{k+1}, each nf x n); with q != NULL also the
 * prediction (predict_from, of s0 = U_k F_k: interface_predict). */
static void predict_core(const Plan *p, Py_ssize_t n, const double *x0, const double *v, const double *f0,
                         const double *q, const double *qd, double *cache, double *out, double *ws)
{
    const Py_ssize_t nf = p->nf, n4 = round4(n), m = 2 * n4;
    double *edges = ws, *t0 = edges + m, *t1 = t0 + nf * m, *u0 = t1 + p->width * m, *u1 = u0 + nf * n4;
    double *s0 = u1 + nf * n4, *phi_w = s0 + nf, *rest = phi_w + p->ns, *x1 = out;
    for (Py_ssize_t i = 0; i < n; i++) x1[i] = x0[i] + v[i] * p->dt;
    footprint_polynomials(p, n, x0, nf, edges, t0);
    footprint_differences(n4, nf, t0, u0);
    unit_features(p, n4, u0, u0);
    footprint_polynomials(p, n, x1, p->width, edges, t1);
    if (q != NULL) load_features(u0, n4, f0, n, nf, s0);
    predict_from(p, n, x1, v, f0, q, qd, t1, s0, u1, out, phi_w, rest);
    for (Py_ssize_t j = 0; j < nf; j++) {
        memcpy(cache + j * n, u0 + j * n4, (size_t)n * sizeof(double));
        memcpy(cache + (nf + j) * n, u1 + j * n4, (size_t)n * sizeof(double));
    }
}

/* interface_predict(plan, q, qdot, x0, v, f0, cache, out): InterfaceJacobian.predict (predict_core).
 * cache (2 nf n, written): U_k, U_{k+1} for interface_features; out (3n + 2n^2, written): x_{k+1},
 * r_hat, rdot_hat, S, S' (row-major). q, qdot, f0 = None: only x_{k+1} (out of n) and the cache. */
static PyObject *interface_predict(PyObject *self, PyObject *args)
{
    PyObject *plan_o, *objs[7];
    if (!PyArg_ParseTuple(args, "OOOOOOOO", &plan_o, &objs[5], &objs[6], &objs[0], &objs[1], &objs[2], &objs[3],
                          &objs[4])) {
        return NULL;
    }
    const int full = objs[5] != Py_None;
    /* x0, v, cache, out always; f0, q, qdot for the prediction */
    PyObject *order[7] = {objs[0], objs[1], objs[3], objs[4], objs[2], objs[5], objs[6]};
    static const char *const names[7] = {"x0", "v", "cache", "out", "f0", "q", "qdot"};
    static const int writable[7] = {0, 0, 1, 1, 0, 0, 0};
    const int nbuf = full ? 7 : 4;
    Py_buffer pv, v[7];
    Plan p;
    PyObject *result = NULL;
    double *ws = NULL;
    if (get_plan(plan_o, &pv, &p) < 0) return NULL;
    if (get_arrays(order, v, nbuf, names, writable, NULL) < 0) {
        PyBuffer_Release(&pv);
        return NULL;
    }
    Py_ssize_t n = count_of(&v[0], 0);
    if (n < 1 || count_of(&v[1], 0) != n || count_of(&v[2], 0) != 2 * p.nf * n
        || count_of(&v[3], 0) != (full ? 3 * n + 2 * n * n : n)
        || (full && (count_of(&v[4], 0) != n || count_of(&v[5], 0) != p.nq || count_of(&v[6], 0) != p.nq))) {
        PyErr_SetString(PyExc_ValueError, "interface_predict: x0, v, f0 (n >= 1), cache (2 nf n), "
                        "out (3n + 2n^2; n without q), q, qdot (nq)");
        goto done;
    }
    ws = malloc(predict_scratch(&p, n) * sizeof(double));
    if (!ws) { PyErr_NoMemory(); goto done; }
    Py_BEGIN_ALLOW_THREADS
    predict_core(&p, n, v[0].buf, v[1].buf, full ? v[4].buf : NULL, full ? v[5].buf : NULL,
                 full ? v[6].buf : NULL, v[2].buf, v[3].buf, ws);
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    free(ws);
    release_arrays(v, nbuf);
    PyBuffer_Release(&pv);
    return result;
}

/* out (2 x nf) = [U_k f_start; U_{k+1} f_end] from interface_predict's cache u (2 nf x n), each
 * element summed over the magnets in ascending order. */
static void features_core(const double *u, const double *fs, const double *fe, Py_ssize_t n, Py_ssize_t nf,
                          double *out)
{
    load_features(u, n, fs, n, nf, out);
    load_features(u + nf * n, n, fe, n, nf, out + nf);
}

/* interface_features(cache, f_start, f_end, out): out (2 x nf) = [U_k f_start; U_{k+1} f_end] of
 * interface_predict's cache: the load features of the strong step's two ends (features_core). */
static PyObject *interface_features(PyObject *self, PyObject *args)
{
    PyObject *objs[4];
    if (!PyArg_ParseTuple(args, "OOOO", &objs[0], &objs[1], &objs[2], &objs[3])) return NULL;
    static const char *const names[4] = {"cache", "f_start", "f_end", "out"};
    static const int writable[4] = {0, 0, 0, 1};
    Py_buffer v[4];
    if (get_arrays(objs, v, 4, names, writable, NULL) < 0) return NULL;
    PyObject *result = NULL;
    Py_ssize_t n = count_of(&v[1], 0), nf = count_of(&v[3], 0) / 2;
    if (n < 1 || count_of(&v[2], 0) != n || count_of(&v[3], 0) != 2 * nf || count_of(&v[0], 0) != 2 * nf * n) {
        PyErr_SetString(PyExc_ValueError, "interface_features: cache (2 nf n), f_start, f_end (n), out (2 nf)");
        goto done;
    }
    features_core(v[0].buf, v[1].buf, v[2].buf, n, nf, v[3].buf);
    result = Py_None;
    Py_INCREF(result);
done:
    release_arrays(v, 4);
    return result;
}

#ifndef MAGLEV_KERNEL_CORES_ONLY
static PyMethodDef methods[] = {
    {"patch_features", patch_features, METH_VARARGS,
     "patch_features(lo, hi, w, rows, span_length, out): Chebyshev load features of uniform patches."},
    {"exact_step", exact_step, METH_VARARGS,
     "exact_step(update_t, load_rows, work, features, centre, length, force_per_length, speed, dt, "
     "span_length): one ExactStepper step."},
    {"advance_state", advance_state, METH_VARARGS,
     "advance_state(update_t, load_rows, work, features): one ExactStepper step from given features."},
    {"interface_rail", interface_rail, METH_VARARGS,
     "interface_rail(plan, q, qdot, x, v, out): the rail readout under the magnets (InterfaceJacobian.rail)."},
    {"interface_predict", interface_predict, METH_VARARGS,
     "interface_predict(plan, q, qdot, x0, v, f0, cache, out): the rail prediction of a strong step."},
    {"interface_features", interface_features, METH_VARARGS,
     "interface_features(cache, f_start, f_end, out): the load features of the strong step's two ends."},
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
#endif  /* MAGLEV_KERNEL_CORES_ONLY */
