/*
 * Compiled twin of the EMS vehicle's integration (maglev_guideway.vehicle.ems.EmsDynamics) and of
 * its strong coupling step (maglev_guideway.vehicle.strong): no ROS, no numpy C API (plain CPython
 * objects and buffers).
 *
 * Six entry points, each the twin of a Python function that stays in use where this module is not
 * built (or MAGLEV_GUIDEWAY_KERNELS=numpy), and that test/test_ems_kernels.py and
 * test/test_compiled_strong_vehicle.py compare it to:
 *
 *   integrate(params, y, dt, zr0, vr, substeps)
 *       EmsDynamics.integrate: `substeps` classic RK4 steps over dt against the rail
 *       r(t + tau) = r0 + rdot tau, with the state clamps (freewheel diode i >= 0, anti-windup
 *       |eta| <= eta_max) after each substep, the gap min/max at the substep boundaries and the
 *       bit mask of the magnets whose chopper saturated at a substep start.
 *   integrate_ramp(params, y, dt, r0, v0, r1, v1, substeps)
 *       EmsDynamics.integrate_ramp: the same against the rail and its rate held linearly between
 *       (r0, v0) at t and (r1, v1) at t + dt (the strong coupling step).
 *   rail_forces(params, y, zr, vr)
 *       EmsDynamics.rail_force_list: F_j - C_j + D_j per magnet (N, downward on the rail).
 *   outputs(params, y, zr, vr, out, flags)
 *       EmsDynamics.outputs: the algebraic outputs of the right-hand side (gap, currents, voltage,
 *       forces; rhs_list's aux), the same doubles.
 *   strong_solve(params, y, dt, r0, v0, force, deflection, rate, S, S', substeps, guess, sens, tol,
 *                max_iterations, single_update, out, sens_out)
 *       strong.solve_strong_step: the whole Newton iteration on the end force (the affine rail,
 *       the ramp integrations, the rail forces, the finite-difference sensitivities, the LU solve
 *       of J = I - D_r S - D_v S'); the integrations give the Python loop's doubles, the matrix
 *       products and the solve differ from numpy's (and LAPACK's) by rounding.
 *   train_strong_solve(params, cars, y, dt, r0, v0, force, deflection, rate, S, S', substeps, guess,
 *                      sens, tol, max_iterations, single_update, out, sens_out)
 *       the same for a train of `cars` cars of the car `params` packs (vehicle.train.TrainDynamics;
 *       see "the strong step of a train" below).
 *
 * Both integrations return (y(t+dt) list, gap min list, gap max list, saturation mask int) as the
 * Python methods do. `params` is the float64 array EmsDynamics packs once at construction
 * (layout: the P_* indices below, then the n magnet arms); y, rails and rates may be lists, tuples
 * or float64 buffers of the right lengths (a mismatch raises ValueError naming the argument).
 *
 * Every expression below is the Python twin's, operand for operand and in the same order of
 * evaluation (Python evaluates a + b + c as (a + b) + c); built with -ffp-contract=off (no fused
 * multiply-add) and without -ffast-math, so that both produce the same IEEE-754 doubles up to the
 * last bit on the same machine. The gap is computed as in each twin: (z - r) + c0 in the
 * right-hand side, (c0 + z) - r in the rail force and in the gap tracking.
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

/* m, smallest gap in the force law and the inductance (ems.GAP_FLOOR). */
#define GAP_FLOOR 1.0e-4

/* Layout of the packed parameter array (EmsDynamics._kernel_params; keep both in step). */
enum {
    P_N, P_C0, P_KP, P_KD, P_KI, P_F_FF, P_INV_KTOT, P_I_MAX, P_WC, P_R, P_TWO_K, P_U_MAX, P_KTOT,
    P_F_SAT, P_COIL, P_KS, P_CS, P_G, P_INV_M, P_C_LAND, P_KC, P_DC, P_PRELOAD, P_MB, P_IB, P_PITCH,
    P_ETA_MAX, P_COUNT
};

typedef struct {
    Py_ssize_t n;
    double c0, kp, kd, ki, f_ff, inv_ktot, i_max, wc, R, two_k, u_max, ktot, f_sat;
    int coil, pitch;
    double ks, cs, g, inv_m, c_land, kc, dc, preload, Mb, Ib, eta_max;
    const double *arm;
} Ems;

/* Working arrays on the stack up to this many doubles (the shipped car needs 44 x 6 + 10 x 10). */
#define STACK_DOUBLES 1024

static int parse_params(PyObject *obj, Py_buffer *view, Ems *e)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
        PyErr_SetString(PyExc_ValueError, "params: expected a C-contiguous float64 array");
        return -1;
    }
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    Py_ssize_t count = view->len / (Py_ssize_t)sizeof(double);
    const double *p = view->buf;
    if (strcmp(fmt, "d") != 0 || count < P_COUNT || !(p[P_N] >= 1.0) || count != P_COUNT + (Py_ssize_t)p[P_N]) {
        PyErr_Format(PyExc_ValueError, "params: expected the float64 array of EmsDynamics (%d + n values)",
                     (int)P_COUNT);
        PyBuffer_Release(view);
        return -1;
    }
    e->n = (Py_ssize_t)p[P_N];
    e->c0 = p[P_C0]; e->kp = p[P_KP]; e->kd = p[P_KD]; e->ki = p[P_KI]; e->f_ff = p[P_F_FF];
    e->inv_ktot = p[P_INV_KTOT]; e->i_max = p[P_I_MAX]; e->wc = p[P_WC]; e->R = p[P_R];
    e->two_k = p[P_TWO_K]; e->u_max = p[P_U_MAX]; e->ktot = p[P_KTOT]; e->f_sat = p[P_F_SAT];
    e->coil = p[P_COIL] != 0.0; e->ks = p[P_KS]; e->cs = p[P_CS]; e->g = p[P_G]; e->inv_m = p[P_INV_M];
    e->c_land = p[P_C_LAND]; e->kc = p[P_KC]; e->dc = p[P_DC]; e->preload = p[P_PRELOAD]; e->Mb = p[P_MB];
    e->Ib = p[P_IB]; e->pitch = p[P_PITCH] != 0.0; e->eta_max = p[P_ETA_MAX];
    e->arm = p + P_COUNT;
    return 0;
}

/* out[0..count) from a list, a tuple, a float64 buffer or any sequence of numbers. */
static int get_doubles(PyObject *obj, Py_ssize_t count, double *out, const char *name)
{
    if (!PyList_Check(obj) && !PyTuple_Check(obj) && PyObject_CheckBuffer(obj)) {
        Py_buffer view;
        if (PyObject_GetBuffer(obj, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) == 0) {
            const char *fmt = view.format ? view.format : "B";
            if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
            if (strcmp(fmt, "d") == 0) {
                Py_ssize_t len = view.len / (Py_ssize_t)sizeof(double);
                if (len != count) {
                    PyErr_Format(PyExc_ValueError, "%s has %zd values; expected %zd", name, len, count);
                    PyBuffer_Release(&view);
                    return -1;
                }
                memcpy(out, view.buf, (size_t)count * sizeof(double));
                PyBuffer_Release(&view);
                return 0;
            }
            PyBuffer_Release(&view);
        } else {
            PyErr_Clear();
        }
    }
    PyObject *seq = PySequence_Fast(obj, "expected a sequence of floats");
    if (!seq) return -1;
    Py_ssize_t len = PySequence_Fast_GET_SIZE(seq);
    if (len != count) {
        PyErr_Format(PyExc_ValueError, "%s has %zd values; expected %zd", name, len, count);
        Py_DECREF(seq);
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t k = 0; k < count; k++) {
        PyObject *item = items[k];
        double x = PyFloat_CheckExact(item) ? PyFloat_AS_DOUBLE(item) : PyFloat_AsDouble(item);
        if (x == -1.0 && PyErr_Occurred()) {
            Py_DECREF(seq);
            return -1;
        }
        out[k] = x;
    }
    Py_DECREF(seq);
    return 0;
}

static PyObject *list_of(const double *x, Py_ssize_t count)
{
    PyObject *list = PyList_New(count);
    if (!list) return NULL;
    for (Py_ssize_t k = 0; k < count; k++) {
        PyObject *f = PyFloat_FromDouble(x[k]);
        if (!f) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SET_ITEM(list, k, f);
    }
    return list;
}

/* The Python int with bit j set for every flags[j] != 0. */
static PyObject *mask_of(const unsigned char *flags, Py_ssize_t n)
{
    if (n <= 64) {
        unsigned long long m = 0;
        for (Py_ssize_t j = 0; j < n; j++) if (flags[j]) m |= 1ULL << j;
        return PyLong_FromUnsignedLongLong(m);
    }
    PyObject *m = PyLong_FromLong(0);
    for (Py_ssize_t j = n - 1; m && j >= 0; j--) {         /* m = (m << 1) | flag_j, from the top bit */
        PyObject *one = PyLong_FromLong(1), *shifted = one ? PyNumber_Lshift(m, one) : NULL;
        Py_XDECREF(one);
        Py_DECREF(m);
        m = NULL;
        if (!shifted) return NULL;
        if (flags[j]) {
            PyObject *bit = PyLong_FromLong(1);
            m = bit ? PyNumber_Or(shifted, bit) : NULL;
            Py_XDECREF(bit);
            Py_DECREF(shifted);
        } else {
            m = shifted;
        }
    }
    return m;
}

/* EmsDynamics.rhs_list without aux: dy = f(y, zr, vr); flags[j] |= chopper j saturated when
 * flags is not NULL. */
/* The algebraic outputs of rhs_list's aux, in rows of n (OUT_* order: EmsOutputs' fields). */
enum { OUT_GAP, OUT_GAP_RATE, OUT_CURRENT, OUT_CURRENT_REFERENCE, OUT_CURRENT_LIMITED, OUT_VOLTAGE,
       OUT_VOLTAGE_SATURATED, OUT_MAGNET_FORCE, OUT_RAIL_FORCE, OUT_SECONDARY_FORCE, OUT_COUNT };

static void rhs(const Ems *e, const double *restrict y, const double *restrict zr, const double *restrict vr,
                double *restrict dy, unsigned char *restrict flags, double *restrict aux)
{
    /* the parameters in locals: the stores to dy cannot make the compiler reload them */
    const Py_ssize_t n = e->n, n4 = 4 * n;
    const double c0 = e->c0, kp = e->kp, kd = e->kd, ki = e->ki, f_ff = e->f_ff, inv_ktot = e->inv_ktot;
    const double i_max = e->i_max, wc = e->wc, R = e->R, two_k = e->two_k, u_max = e->u_max, ktot = e->ktot;
    const double f_sat = e->f_sat, ks = e->ks, cs = e->cs, g = e->g, inv_m = e->inv_m, c_land = e->c_land;
    const double kc = e->kc, dc = e->dc;
    const double *restrict arm = e->arm;
    const int coil = e->coil;
    const double zb = y[n4], vb = y[n4 + 1], th = y[n4 + 2], w = y[n4 + 3];
    const double base = e->preload + ks * zb + cs * vb;
    const double slope = ks * th + cs * w;
    const int integrate_eta = ki > 0.0;
    double sum_s = 0.0, sum_sa = 0.0;
    for (Py_ssize_t j = 0; j < n; j++) {
        const double z = y[j], v = y[n + j], i = y[2 * n + j];
        const double err = z - zr[j];                        /* c - c0 */
        const double cdot = v - vr[j];
        const double c = err + c0;
        const double ce = c > GAP_FLOOR ? c : GAP_FLOOR;
        double fd = f_ff + kp * err + kd * cdot + ki * y[3 * n + j];
        int limited = fd <= 0.0;
        if (limited) fd = 0.0;
        double i_ref = ce * sqrt(fd * inv_ktot);
        if (i_ref > i_max) {
            i_ref = i_max;
            limited = 1;
        }
        const double inv_ce = 1.0 / ce;
        double di = wc * (i_ref - i);
        const double q = i * inv_ce * cdot;                  /* i cdot / c: motional EMF over L */
        double u = R * i + two_k * inv_ce * (di - q);
        const int sat = u >= u_max || u <= -u_max;
        if (sat) {
            if (flags) flags[j] = 1;
            if (coil) {
                const double u_app = u > 0.0 ? u_max : -u_max;
                di = ce * (u_app - R * i) / two_k + q;
                u = u_app;
            }
        }
        double fm = i * inv_ce;
        fm = ktot * fm * fm;
        if (fm > f_sat) fm = f_sat;
        const double s = base + slope * arm[j] - ks * z - cs * v;
        double acc = g + (s - fm) * inv_m, f_rail = fm;
        if (c < 0.0) {                                       /* pole face on the rail */
            const double fc = kc * (-c) - dc * cdot;
            if (fc > 0.0) {
                acc += fc * inv_m;
                f_rail -= fc;
            }
        } else if (c > c_land) {                             /* skids on the track */
            const double fc = kc * (c - c_land) + dc * cdot;
            if (fc > 0.0) {
                acc -= fc * inv_m;
                f_rail += fc;
            }
        }
        if (aux) {
            aux[OUT_GAP * n + j] = c;
            aux[OUT_GAP_RATE * n + j] = cdot;
            aux[OUT_CURRENT * n + j] = i;
            aux[OUT_CURRENT_REFERENCE * n + j] = i_ref;
            aux[OUT_CURRENT_LIMITED * n + j] = limited;
            aux[OUT_VOLTAGE * n + j] = u;
            aux[OUT_VOLTAGE_SATURATED * n + j] = sat;
            aux[OUT_MAGNET_FORCE * n + j] = fm;
            aux[OUT_RAIL_FORCE * n + j] = f_rail;
            aux[OUT_SECONDARY_FORCE * n + j] = s;
        }
        sum_s += s;
        sum_sa += s * arm[j];
        dy[j] = v;
        dy[n + j] = acc;
        dy[2 * n + j] = di;
        dy[3 * n + j] = integrate_eta ? err : 0.0;
    }
    dy[n4] = vb;
    dy[n4 + 1] = g - sum_s / e->Mb;
    if (e->pitch) {
        dy[n4 + 2] = w;
        dy[n4 + 3] = -sum_sa / e->Ib;
    } else {
        dy[n4 + 2] = 0.0;
        dy[n4 + 3] = 0.0;
    }
}

/* EmsDynamics.clamp_state. */
static void clamp_state(const Ems *e, double *y)
{
    const Py_ssize_t n = e->n;
    for (Py_ssize_t k = 2 * n; k < 3 * n; k++) {
        if (y[k] < 0.0) y[k] = 0.0;
    }
    if (e->ki > 0.0) {
        const double lim = e->eta_max;
        for (Py_ssize_t k = 3 * n; k < 4 * n; k++) {
            if (y[k] > lim) y[k] = lim;
            else if (y[k] < -lim) y[k] = -lim;
        }
    }
}

/* One RK4 substep of length h from y (in place) against the rail (ra, va) at its start, (rm, vm)
 * at its middle and (rb, vb) at its end, then the clamps and the gap tracking against rb. */
static void rk4_substep(const Ems *e, double *y, double h, const double *ra, const double *va,
                        const double *rm, const double *vm, const double *rb, const double *vb,
                        double *k1, double *k2, double *k3, double *k4, double *tmp,
                        double *gmin, double *gmax, unsigned char *flags)
{
    const Py_ssize_t n = e->n, size = 4 * n + 4;
    const double hh = 0.5 * h, h6 = h / 6.0;
    rhs(e, y, ra, va, k1, flags, NULL);
    for (Py_ssize_t k = 0; k < size; k++) tmp[k] = y[k] + hh * k1[k];
    rhs(e, tmp, rm, vm, k2, NULL, NULL);
    for (Py_ssize_t k = 0; k < size; k++) tmp[k] = y[k] + hh * k2[k];
    rhs(e, tmp, rm, vm, k3, NULL, NULL);
    for (Py_ssize_t k = 0; k < size; k++) tmp[k] = y[k] + h * k3[k];
    rhs(e, tmp, rb, vb, k4, NULL, NULL);
    for (Py_ssize_t k = 0; k < size; k++) y[k] = y[k] + h6 * (k1[k] + 2.0 * (k2[k] + k3[k]) + k4[k]);
    clamp_state(e, y);
    for (Py_ssize_t j = 0; j < n; j++) {
        const double cj = e->c0 + y[j] - rb[j];
        if (cj < gmin[j]) gmin[j] = cj;
        else if (cj > gmax[j]) gmax[j] = cj;
    }
}

/* Scratch space of `count` doubles: the stack buffer if it fits, else malloc'ed (*heap to free). */
static double *scratch(double *stack, Py_ssize_t count, double **heap)
{
    *heap = NULL;
    if (count <= STACK_DOUBLES) return stack;
    *heap = malloc((size_t)count * sizeof(double));
    if (!*heap) PyErr_NoMemory();
    return *heap;
}

static PyObject *result_tuple(const double *y, Py_ssize_t size, const double *gmin, const double *gmax,
                              const unsigned char *flags, Py_ssize_t n)
{
    PyObject *a = list_of(y, size), *b = a ? list_of(gmin, n) : NULL, *c = b ? list_of(gmax, n) : NULL;
    PyObject *d = c ? mask_of(flags, n) : NULL;
    if (!d) {
        Py_XDECREF(a); Py_XDECREF(b); Py_XDECREF(c);
        return NULL;
    }
    return Py_BuildValue("(NNNN)", a, b, c, d);              /* steals a, b, c, d */
}

static int check_substeps(Py_ssize_t substeps)
{
    if (substeps < 1) {
        PyErr_Format(PyExc_ValueError, "substeps = %zd; expected >= 1", substeps);
        return -1;
    }
    return 0;
}

static PyObject *integrate(PyObject *self, PyObject *args)
{
    PyObject *params_o, *y_o, *zr_o, *vr_o;
    double dt;
    Py_ssize_t substeps;
    if (!PyArg_ParseTuple(args, "OOdOOn", &params_o, &y_o, &dt, &zr_o, &vr_o, &substeps)) return NULL;
    if (check_substeps(substeps) < 0) return NULL;
    Py_buffer pv;
    Ems e;
    if (parse_params(params_o, &pv, &e) < 0) return NULL;
    const Py_ssize_t n = e.n, size = 4 * n + 4;
    double stack[STACK_DOUBLES], *heap, *w = scratch(stack, 6 * size + 8 * n, &heap);
    unsigned char flag_stack[256], *flags = n <= 256 ? flag_stack : calloc((size_t)n, 1);
    PyObject *result = NULL;
    if (!w || !flags) {
        if (w && !flags) PyErr_NoMemory();
        goto done;
    }
    memset(flags, 0, (size_t)n);
    {
        double *y = w, *k1 = y + size, *k2 = k1 + size, *k3 = k2 + size, *k4 = k3 + size, *tmp = k4 + size;
        double *zr0 = tmp + size, *vr = zr0 + n, *r0 = vr + n, *rm = r0 + n, *r1 = rm + n;
        double *gmin = r1 + n, *gmax = gmin + n;
        if (get_doubles(y_o, size, y, "y") < 0 || get_doubles(zr_o, n, zr0, "zr0") < 0
            || get_doubles(vr_o, n, vr, "vr") < 0) {
            goto done;
        }
        const double h = dt / (double)substeps, hh = 0.5 * h;
        for (Py_ssize_t j = 0; j < n; j++) {
            gmin[j] = e.c0 + y[j] - zr0[j];
            gmax[j] = gmin[j];
        }
        for (Py_ssize_t k = 0; k < substeps; k++) {
            const double tau = (double)k * h;
            for (Py_ssize_t j = 0; j < n; j++) {
                r0[j] = zr0[j] + vr[j] * tau;
                rm[j] = zr0[j] + vr[j] * (tau + hh);
                r1[j] = zr0[j] + vr[j] * (tau + h);
            }
            rk4_substep(&e, y, h, r0, vr, rm, vr, r1, vr, k1, k2, k3, k4, tmp, gmin, gmax, flags);
        }
        result = result_tuple(y, size, gmin, gmax, flags, n);
    }
done:
    if (flags != flag_stack) free(flags);
    free(heap);
    PyBuffer_Release(&pv);
    return result;
}

/* The rail-ramp integration of EmsDynamics.integrate_ramp on C arrays: y (size, in place) over dt
 * against the rail and its rate held linearly between (r0, v0) and (r1, v1), gmin/gmax (n) and
 * flags (n) filled; w: scratch of RAMP_SCRATCH(n, size) doubles. */
#define RAMP_SCRATCH(n, size) (5 * (size) + 8 * (n))
static void ramp_core(const Ems *e, double *y, double dt, const double *r0, const double *v0, const double *r1,
                      const double *v1, Py_ssize_t substeps, double *gmin, double *gmax, unsigned char *flags,
                      double *w)
{
    const Py_ssize_t n = e->n, size = 4 * n + 4;
    double *k1 = w, *k2 = k1 + size, *k3 = k2 + size, *k4 = k3 + size, *tmp = k4 + size;
    double *dr = tmp + size, *dv = dr + n, *rm = dv + n, *vm = rm + n, *rail = vm + n;   /* rail: 2 x (2n) */
    const double h = dt / (double)substeps, hh = 0.5 * h, inv_dt = 1.0 / dt;
    memset(flags, 0, (size_t)n);
    for (Py_ssize_t j = 0; j < n; j++) {
        dr[j] = r1[j] - r0[j];
        dv[j] = v1[j] - v0[j];
        gmin[j] = e->c0 + y[j] - r0[j];
        gmax[j] = gmin[j];
    }
    /* the rail at a substep's start is the last one's end (the two halves of `rail` in turn) */
    const double *ra = r0, *va = v0;
    for (Py_ssize_t k = 0; k < substeps; k++) {
        const double tau = (double)k * h;
        double s = (tau + hh) * inv_dt;
        for (Py_ssize_t j = 0; j < n; j++) {
            rm[j] = r0[j] + s * dr[j];
            vm[j] = v0[j] + s * dv[j];
        }
        const double *rb = r1, *vb = v1;
        if (k < substeps - 1) {
            double *rn = rail + (k % 2) * 2 * n, *vn = rn + n;
            s = (tau + h) * inv_dt;
            for (Py_ssize_t j = 0; j < n; j++) {
                rn[j] = r0[j] + s * dr[j];
                vn[j] = v0[j] + s * dv[j];
            }
            rb = rn;
            vb = vn;
        }
        rk4_substep(e, y, h, ra, va, rm, vm, rb, vb, k1, k2, k3, k4, tmp, gmin, gmax, flags);
        ra = rb;
        va = vb;
    }
}

/* EmsDynamics.rail_force_list on C arrays: out[j] = F_j - C_j + D_j (N). */
static void rail_force_core(const Ems *e, const double *y, const double *zr, const double *vr, double *out)
{
    const Py_ssize_t n = e->n;
    for (Py_ssize_t j = 0; j < n; j++) {
        const double c = e->c0 + y[j] - zr[j];
        const double ce = c > GAP_FLOOR ? c : GAP_FLOOR;
        double f = y[2 * n + j] / ce;
        f = e->ktot * f * f;
        if (f > e->f_sat) f = e->f_sat;
        if (c < 0.0) {
            const double fc = e->kc * (-c) - e->dc * (y[n + j] - vr[j]);
            if (fc > 0.0) f -= fc;
        } else if (c > e->c_land) {
            const double fc = e->kc * (c - e->c_land) + e->dc * (y[n + j] - vr[j]);
            if (fc > 0.0) f += fc;
        }
        out[j] = f;
    }
}

static PyObject *integrate_ramp(PyObject *self, PyObject *args)
{
    PyObject *params_o, *y_o, *r0_o, *v0_o, *r1_o, *v1_o;
    double dt;
    Py_ssize_t substeps;
    if (!PyArg_ParseTuple(args, "OOdOOOOn", &params_o, &y_o, &dt, &r0_o, &v0_o, &r1_o, &v1_o, &substeps)) {
        return NULL;
    }
    if (check_substeps(substeps) < 0) return NULL;
    if (dt == 0.0) {                                         /* as the twin's 1.0 / dt */
        PyErr_SetString(PyExc_ZeroDivisionError, "integrate_ramp: dt = 0");
        return NULL;
    }
    Py_buffer pv;
    Ems e;
    if (parse_params(params_o, &pv, &e) < 0) return NULL;
    const Py_ssize_t n = e.n, size = 4 * n + 4;
    double stack[STACK_DOUBLES], *heap, *w = scratch(stack, size + 6 * n + RAMP_SCRATCH(n, size), &heap);
    unsigned char flag_stack[256], *flags = n <= 256 ? flag_stack : calloc((size_t)n, 1);
    PyObject *result = NULL;
    if (!w || !flags) {
        if (w && !flags) PyErr_NoMemory();
        goto done;
    }
    {
        double *y = w, *r0 = y + size, *v0 = r0 + n, *r1 = v0 + n, *v1 = r1 + n, *gmin = v1 + n, *gmax = gmin + n;
        if (get_doubles(y_o, size, y, "y") < 0 || get_doubles(r0_o, n, r0, "r0") < 0
            || get_doubles(v0_o, n, v0, "v0") < 0 || get_doubles(r1_o, n, r1, "r1") < 0
            || get_doubles(v1_o, n, v1, "v1") < 0) {
            goto done;
        }
        ramp_core(&e, y, dt, r0, v0, r1, v1, substeps, gmin, gmax, flags, gmax + n);
        result = result_tuple(y, size, gmin, gmax, flags, n);
    }
done:
    if (flags != flag_stack) free(flags);
    free(heap);
    PyBuffer_Release(&pv);
    return result;
}

static PyObject *rail_forces(PyObject *self, PyObject *args)
{
    PyObject *params_o, *y_o, *zr_o, *vr_o;
    if (!PyArg_ParseTuple(args, "OOOO", &params_o, &y_o, &zr_o, &vr_o)) return NULL;
    Py_buffer pv;
    Ems e;
    if (parse_params(params_o, &pv, &e) < 0) return NULL;
    const Py_ssize_t n = e.n, size = 4 * n + 4;
    double stack[STACK_DOUBLES], *heap, *w = scratch(stack, size + 3 * n, &heap);
    PyObject *result = NULL;
    if (!w) goto done;
    {
        double *y = w, *zr = y + size, *vr = zr + n, *out = vr + n;
        if (get_doubles(y_o, size, y, "y") < 0 || get_doubles(zr_o, n, zr, "zr") < 0
            || get_doubles(vr_o, n, vr, "vr") < 0) {
            goto done;
        }
        rail_force_core(&e, y, zr, vr, out);
        result = list_of(out, n);
    }
done:
    free(heap);
    PyBuffer_Release(&pv);
    return result;
}

/* Writable C-contiguous float64 buffer of `count` doubles (ValueError naming it otherwise). */
static int get_out(PyObject *obj, Py_buffer *view, Py_ssize_t count, const char *name);

/* outputs(params, y, zr, vr, out, flags): EmsDynamics.outputs. out (OUT_COUNT x n float64,
 * written): the rows of EmsOutputs' fields in their order (current_limited and voltage_saturated
 * as 1.0 / 0.0); flags (2 x n bool, written): those two as booleans. */
static PyObject *outputs(PyObject *self, PyObject *args)
{
    PyObject *params_o, *y_o, *zr_o, *vr_o, *out_o, *flags_o;
    if (!PyArg_ParseTuple(args, "OOOOOO", &params_o, &y_o, &zr_o, &vr_o, &out_o, &flags_o)) return NULL;
    Py_buffer pv, ov, fv;
    Ems e;
    if (parse_params(params_o, &pv, &e) < 0) return NULL;
    const Py_ssize_t n = e.n, size = 4 * n + 4;
    double stack[STACK_DOUBLES], *heap, *w = scratch(stack, 2 * size + 2 * n, &heap);
    PyObject *result = NULL;
    int have_out = 0, have_flags = 0;
    if (!w) goto done;
    {
        double *y = w, *dy = y + size, *zr = dy + size, *vr = zr + n;
        if (get_doubles(y_o, size, y, "y") < 0 || get_doubles(zr_o, n, zr, "zr") < 0
            || get_doubles(vr_o, n, vr, "vr") < 0 || get_out(out_o, &ov, OUT_COUNT * n, "out") < 0) {
            goto done;
        }
        have_out = 1;
        if (PyObject_GetBuffer(flags_o, &fv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) != 0) {
            PyErr_SetString(PyExc_ValueError, "flags: expected a writable C-contiguous bool array");
            goto done;
        }
        have_flags = 1;
        if (strcmp(fv.format ? fv.format : "B", "?") != 0 || fv.len != 2 * n) {
            PyErr_Format(PyExc_ValueError, "flags: expected %zd bool values", 2 * n);
            goto done;
        }
        double *aux = ov.buf;
        rhs(&e, y, zr, vr, dy, NULL, aux);
        unsigned char *flag = fv.buf;
        for (Py_ssize_t j = 0; j < n; j++) {
            flag[j] = aux[OUT_CURRENT_LIMITED * n + j] != 0.0;
            flag[n + j] = aux[OUT_VOLTAGE_SATURATED * n + j] != 0.0;
        }
    }
    result = Py_None;
    Py_INCREF(result);
done:
    if (have_out) PyBuffer_Release(&ov);
    if (have_flags) PyBuffer_Release(&fv);
    free(heap);
    PyBuffer_Release(&pv);
    return result;
}


/* A C-contiguous float64 buffer of `count` doubles, writable if asked (ValueError naming it otherwise). */
static int get_view(PyObject *obj, Py_buffer *view, Py_ssize_t count, int writable, const char *name)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) != 0) {
        PyErr_Format(PyExc_ValueError, "%s: expected a %sC-contiguous float64 array", name,
                     writable ? "writable " : "");
        return -1;
    }
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    if (strcmp(fmt, "d") != 0 || view->len != count * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd float64 values", name, count);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static int get_out(PyObject *obj, Py_buffer *view, Py_ssize_t count, const char *name)
{
    return get_view(obj, view, count, 1, name);
}

/* out = a + M (f - f0) row by row (RailPrediction.rail): out_i = a_i + sum_j M_ij d_j, j ascending. */
static void affine(Py_ssize_t n, const double *a, const double *M, const double *d, double *out)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        double acc = 0.0;
        const double *row = M + i * n;
        for (Py_ssize_t j = 0; j < n; j++) acc += row[j] * d[j];
        out[i] = a[i] + acc;
    }
}

/* LU factorisation with partial pivoting of the n x n matrix a (in place, row-major); piv[k]: the
 * row swapped with k. A zero pivot is kept (the solve then gives inf/NaN: not converged). */
static void lu_factor(Py_ssize_t n, double *a, Py_ssize_t *piv)
{
    for (Py_ssize_t k = 0; k < n; k++) {
        Py_ssize_t p = k;
        double best = fabs(a[k * n + k]);
        for (Py_ssize_t i = k + 1; i < n; i++) {
            const double v = fabs(a[i * n + k]);
            if (v > best) { best = v; p = i; }
        }
        piv[k] = p;
        if (p != k) {
            for (Py_ssize_t j = 0; j < n; j++) {
                const double t = a[k * n + j]; a[k * n + j] = a[p * n + j]; a[p * n + j] = t;
            }
        }
        const double pivot = a[k * n + k];
        for (Py_ssize_t i = k + 1; i < n; i++) {
            const double l = a[i * n + k] / pivot;
            a[i * n + k] = l;
            for (Py_ssize_t j = k + 1; j < n; j++) a[i * n + j] -= l * a[k * n + j];
        }
    }
}

/* x = A^-1 b from lu_factor's result (b copied into x first). */
static void lu_solve(Py_ssize_t n, const double *lu, const Py_ssize_t *piv, const double *b, double *x)
{
    memcpy(x, b, (size_t)n * sizeof(double));
    for (Py_ssize_t k = 0; k < n; k++) {
        if (piv[k] != k) { const double t = x[k]; x[k] = x[piv[k]]; x[piv[k]] = t; }
    }
    for (Py_ssize_t i = 1; i < n; i++) {
        double acc = x[i];
        for (Py_ssize_t j = 0; j < i; j++) acc -= lu[i * n + j] * x[j];
        x[i] = acc;
    }
    for (Py_ssize_t i = n - 1; i >= 0; i--) {
        double acc = x[i];
        for (Py_ssize_t j = i + 1; j < n; j++) acc -= lu[i * n + j] * x[j];
        x[i] = acc / lu[i * n + i];
    }
}

/* Columns cols .. cols + w of row i of jacobian (w = 1, 2 or 4 literal: their sums in registers,
 * a fixed-length inner loop that the compiler turns into vector operations). */
static inline __attribute__((always_inline)) void jacobian_block(const int w, Py_ssize_t N, Py_ssize_t i,
                                                                 Py_ssize_t cols, const double *restrict Dr,
                                                                 const double *restrict Dv, const double *restrict S,
                                                                 const double *restrict Sp, double *restrict jac)
{
    double t0[4] = {0.0, 0.0, 0.0, 0.0}, t1[4] = {0.0, 0.0, 0.0, 0.0};
    for (Py_ssize_t j = 0; j < N; j++) {
        const double a = Dr[i * N + j], b = Dv[i * N + j], *s0 = S + j * N + cols, *s1 = Sp + j * N + cols;
        if (a == 0.0 && b == 0.0) continue;
        for (int l = 0; l < w; l++) { t0[l] += a * s0[l]; t1[l] += b * s1[l]; }
    }
    for (int l = 0; l < w; l++) jac[i * N + cols + l] = ((i == cols + l ? 1.0 : 0.0) - t0[l]) - t1[l];
}

/* J = (I - D_r S) - D_v S' (N x N, row-major): J_ik = (delta_ik - sum_j Dr_ij S_jk) - sum_j Dv_ij S'_jk,
 * each sum over j ascending, a row's columns in blocks of 4 (then 2, 1). The j with Dr_ij = Dv_ij = 0
 * are skipped (a train's D_r, D_v are block diagonal): their terms are +-0.0, which leave a sum
 * from +0.0 unchanged. */
static void jacobian(Py_ssize_t N, const double *Dr, const double *Dv, const double *S, const double *Sp, double *jac)
{
    for (Py_ssize_t i = 0; i < N; i++) {
        Py_ssize_t k = 0;
        for (; k + 4 <= N; k += 4) jacobian_block(4, N, i, k, Dr, Dv, S, Sp, jac);
        if (k + 2 <= N) {
            jacobian_block(2, N, i, k, Dr, Dv, S, Sp, jac);
            k += 2;
        }
        if (k < N) jacobian_block(1, N, i, k, Dr, Dv, S, Sp, jac);
    }
}

/* np.minimum / np.maximum of two doubles (a NaN wins). */
static double min_nan(double a, double b) { return (a != a || b != b) ? NAN : (a < b ? a : b); }
static double max_nan(double a, double b) { return (a != a || b != b) ? NAN : (a > b ? a : b); }

/* ------------------------------------------------------------------ the strong step of a train
 *
 * A train (maglev_guideway.vehicle.train.TrainDynamics) of `cars` identical cars of n magnets, the
 * car that `params` packs: N = cars n magnets, numbered car by car, and the state
 *
 *   y = [z (N), zdot (N), i (N), eta (N), (z_b, zdot_b, theta, thetadot) of car 1, ..., of car C],
 *
 * size 4N + 4C. Car k's own EmsDynamics state [z, zdot, i, eta (n each), body (4)] is gathered out
 * of it and scattered back; the per-magnet arrays of car k are the contiguous slices [k n, (k+1) n).
 * Nothing couples the cars inside the vehicle, so the train's RK4 is every car's own (the same
 * doubles as TrainDynamics.integrate_ramp), and the end force of car k depends only on its own
 * magnets' rail: D_r, D_v are block diagonal (n x n blocks), and so are the nonzero rows of Y_r, Y_v
 * (car k's states against car k's magnets). The forward differences of rail_end_sensitivities over
 * the whole train give exactly 0.0 outside those blocks (the other cars integrate the same inputs);
 * here they are 0.0 without integrating: 2n car integrations per car instead of 2N train ones. */

/* Car k's EmsDynamics state out of the train's (n magnets a car, `cars` cars). */
static void train_gather(Py_ssize_t n, Py_ssize_t cars, Py_ssize_t k, const double *y, double *car)
{
    const Py_ssize_t N = cars * n;
    for (Py_ssize_t b = 0; b < 4; b++) memcpy(car + b * n, y + b * N + k * n, (size_t)n * sizeof(double));
    memcpy(car + 4 * n, y + 4 * N + 4 * k, 4 * sizeof(double));
}

/* The inverse of train_gather: car k's state into the train's. */
static void train_scatter(Py_ssize_t n, Py_ssize_t cars, Py_ssize_t k, const double *car, double *y)
{
    const Py_ssize_t N = cars * n;
    for (Py_ssize_t b = 0; b < 4; b++) memcpy(y + b * N + k * n, car + b * n, (size_t)n * sizeof(double));
    memcpy(y + 4 * N + 4 * k, car + 4 * n, 4 * sizeof(double));
}

/* Index in the train's state of entry s of car k's state. */
static Py_ssize_t train_index(Py_ssize_t n, Py_ssize_t cars, Py_ssize_t k, Py_ssize_t s)
{
    const Py_ssize_t N = cars * n;
    return s < 4 * n ? (s / n) * N + k * n + s % n : 4 * N + 4 * k + (s - 4 * n);
}

/* TrainDynamics.integrate_ramp on C arrays: every car's ramp_core over its magnets' slices (y:
 * the train's state, in place; gmin, gmax, flags: N); car: 4n + 4 doubles of scratch, w:
 * RAMP_SCRATCH(n, 4n + 4). */
static void train_ramp_core(const Ems *e, Py_ssize_t cars, double *y, double dt, const double *r0, const double *v0,
                            const double *r1, const double *v1, Py_ssize_t substeps, double *gmin, double *gmax,
                            unsigned char *flags, double *car, double *w)
{
    const Py_ssize_t n = e->n;
    for (Py_ssize_t k = 0; k < cars; k++) {
        const Py_ssize_t o = k * n;
        train_gather(n, cars, k, y, car);
        ramp_core(e, car, dt, r0 + o, v0 + o, r1 + o, v1 + o, substeps, gmin + o, gmax + o, flags + o, w);
        train_scatter(n, cars, k, car, y);
    }
}

/* TrainDynamics.rail_force_list on C arrays: every car's rail_force_core (out: N). */
static void train_force_core(const Ems *e, Py_ssize_t cars, const double *y, const double *zr, const double *vr,
                             double *out, double *car)
{
    const Py_ssize_t n = e->n;
    for (Py_ssize_t k = 0; k < cars; k++) {
        train_gather(n, cars, k, y, car);
        rail_force_core(e, car, zr + k * n, vr + k * n, out + k * n);
    }
}

/* The outcome of strong_core. */
typedef struct {
    Py_ssize_t iterations;  /* residual evaluations (integrations of the step) */
    double update;          /* N, size of the last Newton update (max over magnets; NaN if not finite) */
    int fresh;              /* the sensitivities were computed in this call */
    int converged;
} StrongInfo;

/* Doubles of scratch strong_core needs for `cars` cars of n magnets (flags: 2N bytes; piv: N). */
#define STRONG_SCRATCH(n, cars) \
    ((4 * (n) + 4) * (cars) + 13 * (n) * (cars) + (n) * (cars) * (n) * (cars) + (4 * (n) + 4) \
     + RAMP_SCRATCH(n, 4 * (n) + 4))

/* strong.solve_strong_step (the Newton iteration on the end force, module docstring of
 * maglev_guideway.vehicle.strong) on C arrays, for strong_solve, train_strong_solve and the
 * monolithic run's loop (maglev_guideway/studies/_coupled_kernels.c), for `cars` cars of the car
 * `e` packs (one car: cars = 1, its state in EmsDynamics' layout, which the train's layout then is):
 *
 *   N = cars n magnets; y0 (size = 4N + 4 cars): y_k; r0, v0 (N): the rail at t_k; fk, defl, rate
 *   (N), S, Sp (N x N): the RailPrediction; f (N): in the start guess, out F_{k+1}; sens (2N^2 + 2
 *   size N): D_r, D_v (N x N), Y_r, Y_v (size x N), read when *have_sens (Y_r, Y_v only with
 *   single_update), else computed at the first iterate by forward differences, car by car (block
 *   diagonal: "the strong step of a train" above; then *have_sens = info->fresh = 1); out y1 (size),
 *   r1, v1, gmin, gmax (N), flags (N, of 2N bytes: the upper half is scratch). tol: N, absolute
 *   bound of the Newton update. Each residual is solve_strong_step's: the affine rail, every car's
 *   ramp integration, the rail forces; the sensitivities are rail_end_sensitivities' (the base
 *   integration is the residual's own, the same doubles); J = I - D_r S - D_v S' skips the zero
 *   entries of D_r, D_v (their terms are +-0.0: the sums are unchanged). info->converged = 0: the
 *   caller raises (y1, r1, v1, f then hold the last iterate). */
static void strong_core(const Ems *e, Py_ssize_t cars, const double *y0, double dt, const double *r0,
                        const double *v0, const double *fk, const double *defl, const double *rate, const double *S,
                        const double *Sp, Py_ssize_t substeps, double *f, double *sens, int *have_sens, double tol,
                        Py_ssize_t max_it, int single_update, double *y1, double *r1, double *v1, double *gmin,
                        double *gmax, unsigned char *flags, double *w, Py_ssize_t *piv, StrongInfo *info)
{
    const Py_ssize_t n = e->n, size_c = 4 * n + 4, N = cars * n, size = 4 * N + 4 * cars, NN = N * N;
    const Py_ssize_t nsens = 2 * NN + 2 * size * N;
    double *yp = w, *df = yp + size, *g = df + N, *step = g + N, *rp = step + N, *vp = rp + N, *fp = vp + N;
    double *pmin = fp + N, *pmax = pmin + N, *fr = pmax + N, *sdf = fr + N, *jac = sdf + 2 * N;
    double *car = jac + NN, *ramp = car + size_c;          /* size + 13 N + N^2 + size_c, then RAMP_SCRATCH */
    double *Dr = sens, *Dv = Dr + NN, *Yr = Dv + NN, *Yv = Yr + size * N;
    unsigned char *pflags = flags + N;
    Ems et = *e;                                           /* clamp_state over the train's blocks */
    et.n = N;
    double update = INFINITY;
    int converged = 0, have_jac = 0;
    info->fresh = 0;
    memcpy(y1, y0, (size_t)size * sizeof(double));       /* (what max_iterations < 1 reports) */
    memcpy(r1, defl, (size_t)N * sizeof(double));
    memcpy(v1, rate, (size_t)N * sizeof(double));
    memset(gmin, 0, (size_t)N * sizeof(double));
    memset(gmax, 0, (size_t)N * sizeof(double));
    memset(flags, 0, (size_t)N);
    Py_ssize_t it = 0, iterations = 0;
    for (it = 1; it <= max_it; it++) {
        /* G(F) = F - F_rail(y_{k+1}(F), r_{k+1}(F), rdot_{k+1}(F)) */
        for (Py_ssize_t j = 0; j < N; j++) df[j] = f[j] - fk[j];
        affine(N, defl, S, df, r1);
        affine(N, rate, Sp, df, v1);
        memcpy(y1, y0, (size_t)size * sizeof(double));
        train_ramp_core(e, cars, y1, dt, r0, v0, r1, v1, substeps, gmin, gmax, flags, car, ramp);
        train_force_core(e, cars, y1, r1, v1, fr, car);
        for (Py_ssize_t j = 0; j < N; j++) g[j] = f[j] - fr[j];
        if (!have_jac) {
            if (!*have_sens) {                           /* rail_end_sensitivities at (r1, v1), car by car */
                memset(Dr, 0, (size_t)nsens * sizeof(double));    /* D_r, D_v, Y_r, Y_v: contiguous */
                memcpy(rp, r1, (size_t)N * sizeof(double));
                memcpy(vp, v1, (size_t)N * sizeof(double));
                for (Py_ssize_t k = 0; k < cars; k++) {
                    const Py_ssize_t o = k * n;
                    for (Py_ssize_t jj = 0; jj < n; jj++) {
                        const Py_ssize_t j = o + jj;
                        for (int kind = 0; kind < 2; kind++) {
                            const double h = kind ? 1e-5 : 1e-7;
                            double *D = kind ? Dv : Dr, *Y = kind ? Yv : Yr;
                            if (kind) vp[j] += h; else rp[j] += h;
                            train_gather(n, cars, k, y0, yp);
                            ramp_core(e, yp, dt, r0 + o, v0 + o, rp + o, vp + o, substeps, pmin, pmax, pflags, ramp);
                            rail_force_core(e, yp, rp + o, vp + o, fp);
                            rp[j] = r1[j];
                            vp[j] = v1[j];
                            for (Py_ssize_t i = 0; i < n; i++) D[(o + i) * N + j] = (fp[i] - fr[o + i]) / h;
                            for (Py_ssize_t s = 0; s < size_c; s++) {
                                const Py_ssize_t t = train_index(n, cars, k, s);
                                Y[t * N + j] = (yp[s] - y1[t]) / h;
                            }
                        }
                    }
                }
                *have_sens = info->fresh = 1;
            }
            jacobian(N, Dr, Dv, S, Sp, jac);
            lu_factor(N, jac, piv);
            have_jac = 1;
        }
        lu_solve(N, jac, piv, g, step);
        int nan = 0;
        update = 0.0;
        for (Py_ssize_t j = 0; j < N; j++) {
            const double a = fabs(step[j]);
            if (a != a) nan = 1;
            else if (a > update) update = a;
        }
        if (nan) update = NAN;
        if (update <= tol) {
            converged = 1;
            iterations = it;
            break;
        }
        if (single_update) {                             /* F += dF, y += (Y_r S + Y_v S') dF */
            for (Py_ssize_t j = 0; j < N; j++) df[j] = -step[j];
            double *s_df = sdf, *sp_df = sdf + N;
            for (Py_ssize_t i = 0; i < N; i++) {
                double a = 0.0, b = 0.0;
                for (Py_ssize_t j = 0; j < N; j++) { a += S[i * N + j] * df[j]; b += Sp[i * N + j] * df[j]; }
                s_df[i] = a; sp_df[i] = b;
            }
            for (Py_ssize_t k = 0; k < size; k++) {
                double a = 0.0;
                for (Py_ssize_t j = 0; j < N; j++) a += Yr[k * N + j] * s_df[j] + Yv[k * N + j] * sp_df[j];
                y1[k] += a;
            }
            for (Py_ssize_t j = 0; j < N; j++) f[j] = f[j] + df[j];
            for (Py_ssize_t j = 0; j < N; j++) df[j] = f[j] - fk[j];
            affine(N, defl, S, df, r1);
            affine(N, rate, Sp, df, v1);
            clamp_state(&et, y1);
            for (Py_ssize_t j = 0; j < N; j++) {
                const double c = e->c0 + y1[j] - r1[j];
                gmin[j] = min_nan(gmin[j], c);
                gmax[j] = max_nan(gmax[j], c);
            }
            converged = 1;
            iterations = it;
            break;
        }
        int finite = 1;
        for (Py_ssize_t j = 0; j < N; j++) {
            f[j] = f[j] - step[j];
            if (!isfinite(f[j])) finite = 0;
        }
        if (!finite) break;
    }
    if (!converged) iterations = it > max_it ? max_it : it;
    info->iterations = iterations;
    info->update = update;
    info->converged = converged;
}

/* strong_solve and train_strong_solve: strong_core from Python objects (their comments). */
static PyObject *strong_call(PyObject *args, int train)
{
    PyObject *params_o, *y_o, *r0_o, *v0_o, *fk_o, *defl_o, *rate_o, *s_o, *sp_o, *guess_o, *sens_o, *out_o;
    PyObject *sens_out_o;
    double dt, tol;
    Py_ssize_t cars = 1, substeps, max_it;
    int single_update;
    const char *name = train ? "train_strong_solve" : "strong_solve";
    if (train ? !PyArg_ParseTuple(args, "OnOdOOOOOOOnOOdnpOO", &params_o, &cars, &y_o, &dt, &r0_o, &v0_o, &fk_o,
                                  &defl_o, &rate_o, &s_o, &sp_o, &substeps, &guess_o, &sens_o, &tol, &max_it,
                                  &single_update, &out_o, &sens_out_o)
              : !PyArg_ParseTuple(args, "OOdOOOOOOOnOOdnpOO", &params_o, &y_o, &dt, &r0_o, &v0_o, &fk_o, &defl_o,
                                  &rate_o, &s_o, &sp_o, &substeps, &guess_o, &sens_o, &tol, &max_it, &single_update,
                                  &out_o, &sens_out_o)) {
        return NULL;
    }
    if (cars < 1) {
        PyErr_Format(PyExc_ValueError, "cars = %zd; expected >= 1", cars);
        return NULL;
    }
    if (check_substeps(substeps) < 0) return NULL;
    if (dt == 0.0) {
        PyErr_Format(PyExc_ZeroDivisionError, "%s: dt = 0", name);
        return NULL;
    }
    Py_buffer pv, outv, sensv;
    int have_outv = 0, have_sensv = 0;
    Ems e;
    if (parse_params(params_o, &pv, &e) < 0) return NULL;
    const Py_ssize_t n = e.n, N = cars * n, size = 4 * N + 4 * cars, NN = N * N, nsens = 2 * NN + 2 * size * N;
    const Py_ssize_t count = 2 * size + 9 * N + 2 * NN + nsens + STRONG_SCRATCH(n, cars);
    double stack[STACK_DOUBLES], *heap, *w = scratch(stack, count, &heap);
    unsigned char flag_stack[512], *flags = 2 * N <= 512 ? flag_stack : calloc((size_t)(2 * N), 1);
    Py_ssize_t piv_stack[256], *piv = N <= 256 ? piv_stack : malloc((size_t)N * sizeof(Py_ssize_t));
    PyObject *result = NULL;
    if (!w || !flags || !piv) {
        if (w) PyErr_NoMemory();
        goto done;
    }
    {
        double *y0 = w, *y1 = y0 + size, *r0 = y1 + size, *v0 = r0 + N, *fk = v0 + N, *defl = fk + N;
        double *rate = defl + N, *f = rate + N, *r1 = f + N, *v1 = r1 + N, *gmin = v1 + N, *gmax = gmin + N;
        double *S = gmax + N, *Sp = S + NN, *sens = Sp + NN, *core = sens + nsens;
        if (get_doubles(y_o, size, y0, "y") < 0 || get_doubles(r0_o, N, r0, "r0") < 0
            || get_doubles(v0_o, N, v0, "v0") < 0 || get_doubles(fk_o, N, fk, "force") < 0
            || get_doubles(defl_o, N, defl, "deflection") < 0 || get_doubles(rate_o, N, rate, "rate") < 0
            || get_doubles(s_o, NN, S, "sensitivity") < 0 || get_doubles(sp_o, NN, Sp, "rate_sensitivity") < 0
            || get_doubles(guess_o, N, f, "guess") < 0) {
            goto done;
        }
        if (get_out(out_o, &outv, 3 * N, "out") < 0) goto done;
        have_outv = 1;
        int have_sens = sens_o != Py_None;
        if (have_sens) {
            if (!PyTuple_Check(sens_o) || PyTuple_GET_SIZE(sens_o) != 4) {
                PyErr_SetString(PyExc_ValueError, "sens: expected (D_r, D_v, Y_r, Y_v) or None");
                goto done;
            }
            if (get_doubles(PyTuple_GET_ITEM(sens_o, 0), NN, sens, "D_r") < 0
                || get_doubles(PyTuple_GET_ITEM(sens_o, 1), NN, sens + NN, "D_v") < 0
                || (single_update && (get_doubles(PyTuple_GET_ITEM(sens_o, 2), size * N, sens + 2 * NN, "Y_r") < 0
                                      || get_doubles(PyTuple_GET_ITEM(sens_o, 3), size * N, sens + 2 * NN + size * N,
                                                     "Y_v") < 0))) {
                goto done;
            }
        } else {
            if (get_out(sens_out_o, &sensv, nsens, "sens_out") < 0) goto done;
            have_sensv = 1;
        }
        StrongInfo info;
        strong_core(&e, cars, y0, dt, r0, v0, fk, defl, rate, S, Sp, substeps, f, sens, &have_sens, tol, max_it,
                    single_update, y1, r1, v1, gmin, gmax, flags, core, piv, &info);
        if (info.fresh) memcpy(sensv.buf, sens, (size_t)nsens * sizeof(double));
        double *o = outv.buf;
        memcpy(o, f, (size_t)N * sizeof(double));
        memcpy(o + N, r1, (size_t)N * sizeof(double));
        memcpy(o + 2 * N, v1, (size_t)N * sizeof(double));
        PyObject *head = result_tuple(y1, size, gmin, gmax, flags, N);
        if (head) {
            result = Py_BuildValue("(OOOOndOO)", PyTuple_GET_ITEM(head, 0), PyTuple_GET_ITEM(head, 1),
                                   PyTuple_GET_ITEM(head, 2), PyTuple_GET_ITEM(head, 3), info.iterations,
                                   info.update, info.fresh ? Py_True : Py_False,
                                   info.converged ? Py_True : Py_False);
            Py_DECREF(head);
        }
    }
done:
    if (have_outv) PyBuffer_Release(&outv);
    if (have_sensv) PyBuffer_Release(&sensv);
    if (flags && flags != flag_stack) free(flags);
    if (piv && piv != piv_stack) free(piv);
    free(heap);
    PyBuffer_Release(&pv);
    return result;
}

/* strong_solve(params, y, dt, r0, v0, force, deflection, rate, S, S', substeps, guess, sens, tol,
 *              max_iterations, single_update, out, sens_out)
 *   -> (y1 list, gap_min list, gap_max list, saturated int, iterations, update, fresh, converged)
 *
 * strong_core of one car from Python objects: force (F_k), deflection, rate (n), S, S' (n x n): the
 * RailPrediction; sens: (D_r, D_v, Y_r, Y_v) or None (then computed into sens_out, 2n^2 + 2 size n
 * doubles: D_r, D_v (n x n), Y_r, Y_v (size x n)); out (3n, written): F_{k+1}, r_{k+1}, rdot_{k+1}. */
static PyObject *strong_solve(PyObject *self, PyObject *args)
{
    return strong_call(args, 0);
}

/* strong.solve_strong_step for a TrainDynamics, in one call:
 *
 *   train_strong_solve(params, cars, y, dt, r0, v0, force, deflection, rate, S, S', substeps, guess,
 *                      sens, tol, max_iterations, single_update, out, sens_out)
 *     -> (y1 list, gap_min list, gap_max list, saturated int, iterations, update, fresh, converged)
 *
 * strong_solve's arguments and results with N = cars n magnets and the train's state (size
 * 4N + 4C) in place of one car's: params is one car's packed array (every car is that car), S, S'
 * are N x N, sens / sens_out hold D_r, D_v (N x N) and Y_r, Y_v (size x N). The iteration is
 * strong_solve's: the affine rail over all N magnets, every car's ramp integration and rail force,
 * the sensitivities by forward differences car by car (block diagonal, above), J = I - D_r S - D_v S'
 * over all N magnets (the products skip the zero entries of D_r, D_v: their terms are +-0.0, so the
 * sums are unchanged) and its LU solve. */
static PyObject *train_strong_solve(PyObject *self, PyObject *args)
{
    return strong_call(args, 1);
}

/* What a compiled loop of strong steps carries on the vehicle's side from step to step
 * (EmsController.strong_step; VehicleModel._stepped and _check_gaps): the monolithic run's loop
 * (maglev_guideway/studies/_coupled_kernels.c) and a lockstep load plan (plan_solve). */
typedef struct {
    double *y, *last, *sens;          /* y_k; F_{k-1} (with have_last); the sensitivities (with have_sens) */
    double *run_min, *run_max;        /* m, the running gap extremes per magnet */
    double *time;                     /* s, (1): the model time */
    const double *limits;             /* m, (min, max) gap limits to check; NaN: none */
    int have_last, have_sens;
    Py_ssize_t iterations, last_iterations;   /* residual evaluations: their sum, the last step's */
    double last_update;               /* N, the last Newton update (that of a step that did not converge too) */
    long long violation_step;         /* the step of the first violation, -1: none */
    Py_ssize_t violation_magnet;
    int violation_kind;               /* 0 contact, 1 over max */
    double violation_gap, violation_time;
} StrongRun;

/* Python's min(a) / max(a) of a list (the first extreme, comparisons as Python makes them) and its index. */
static Py_ssize_t first_min(const double *a, Py_ssize_t n)
{
    Py_ssize_t j = 0;
    for (Py_ssize_t i = 1; i < n; i++) if (a[i] < a[j]) j = i;
    return j;
}

static Py_ssize_t first_max(const double *a, Py_ssize_t n)
{
    Py_ssize_t j = 0;
    for (Py_ssize_t i = 1; i < n; i++) if (a[i] > a[j]) j = i;
    return j;
}

/* One strong step t_k -> t_{k+1} of such a loop, as EmsController.strong_step and
 * VehicleModel.strong_step take it: the guess 2 F_k - F_{k-1} (F_k after a reset) into f, strong_core
 * (the rail r0, v0 at t_k, fk = F_k and the RailPrediction defl, rate, S, Sp), the sensitivities kept
 * while it converges in <= 3 evaluations or were fresh, F_{k-1} = F_k, y_{k+1}, the model time += dt,
 * the running gap extremes (a if a < b else b) and the first violation (the first extreme magnet),
 * recorded as `step`. f, yk (scratch copy of y_k), y1, r1, v1, gmin, gmax, flags, core, piv: strong_core's.
 * Returns 0 if it did not converge (then only last_update is kept). */
static int strong_run_step(const Ems *e, Py_ssize_t cars, StrongRun *s, double dt, const double *r0,
                           const double *v0, const double *fk, const double *defl, const double *rate,
                           const double *S, const double *Sp, Py_ssize_t substeps, double tol, Py_ssize_t max_it,
                           int single_update, long long step, double *f, double *yk, double *y1, double *r1,
                           double *v1, double *gmin, double *gmax, unsigned char *flags, double *core,
                           Py_ssize_t *piv)
{
    const Py_ssize_t N = cars * e->n, size = 4 * N + 4 * cars;
    for (Py_ssize_t a = 0; a < N; a++) f[a] = s->have_last ? 2.0 * fk[a] - s->last[a] : fk[a];
    memcpy(yk, s->y, (size_t)size * sizeof(double));
    StrongInfo info;
    strong_core(e, cars, yk, dt, r0, v0, fk, defl, rate, S, Sp, substeps, f, s->sens, &s->have_sens, tol, max_it,
                single_update, y1, r1, v1, gmin, gmax, flags, core, piv, &info);
    s->last_update = info.update;
    if (!info.converged) return 0;
    s->iterations += info.iterations;
    s->last_iterations = info.iterations;
    if (!(info.iterations <= 3 || info.fresh)) s->have_sens = 0;
    memcpy(s->last, fk, (size_t)N * sizeof(double));
    s->have_last = 1;
    memcpy(s->y, y1, (size_t)size * sizeof(double));
    s->time[0] += dt;
    for (Py_ssize_t a = 0; a < N; a++) {
        s->run_min[a] = s->run_min[a] < gmin[a] ? s->run_min[a] : gmin[a];
        s->run_max[a] = s->run_max[a] > gmax[a] ? s->run_max[a] : gmax[a];
    }
    if (s->violation_step < 0 && !(s->limits[0] != s->limits[0])) {
        const Py_ssize_t jl = first_min(gmin, N), jh = first_max(gmax, N);
        if (gmin[jl] <= s->limits[0]) {
            s->violation_step = step; s->violation_magnet = jl; s->violation_kind = 0;
            s->violation_gap = gmin[jl]; s->violation_time = s->time[0];
        } else if (gmax[jh] >= s->limits[1]) {
            s->violation_step = step; s->violation_magnet = jh; s->violation_kind = 1;
            s->violation_gap = gmax[jh]; s->violation_time = s->time[0];
        }
    }
    return 1;
}

/* plan_solve(params, cars, y, dt, rail, rate, blocks, force, horizon, steps, substeps, tol, max_iterations,
 *            single_update, last_force, sens, flags_in, limits, gap_min_run, gap_max_run, time, forces,
 *            rail_end)
 *   -> (steps_done, code, iterations, last_iterations, last_update, saturated, flags_out, violation)
 *
 * A lockstep load plan of vehicle_node (its _plan_answer: ForecastSteps and VehicleModel.strong_step
 * taken step after step, for EmsController of `cars` cars of the car `params` packs, N magnets) in
 * one call, on the guideway's rail forecast of t_m (maglev_guideway.model.realtime_corrector):
 * rail, rate ((H+1) x N): its rows r_{m+h}, rdot_{m+h} (h = 0..H, read); blocks (H(H+1)/2 x 2 x N x N):
 * [S_{h,j}, S'_{h,j}] in RailForecast.blocks' order (pair(h, j) = h(h-1)/2 + j - 1); force: F_m.
 * Step h = 1 .. steps (<= H):
 *   1. r, rdot at its start: the rows h-1 with the forces chosen so far (the rows accumulate
 *      S_{h',j} (F_{m+j} - F_m) for h' >= j once F_{m+j} is chosen, ForecastSteps.choose);
 *   2. its RailPrediction (ForecastSteps.next): the force held at F_{m+h-1}, deflection = row h +
 *      S_{h,h} d and rate = rate row h + S'_{h,h} d with d = F_{m+h-1} - F_m, S_{h,h}, S'_{h,h};
 *   3. EmsController.strong_step: the guess 2 F_{m+h-1} - F_{m+h-2} (F_{m+h-1} after a reset),
 *      strong_core, the sensitivities kept while it converges in <= 3 evaluations or were fresh,
 *      last_force = F_{m+h-1};
 *   4. VehicleModel's bookkeeping (its time += dt, the running gap extremes, the first violation);
 *   5. the rows h .. H take F_{m+h} in (step 1).
 * A gap violation ends the plan after its step (vehicle_node stops there). y, last_force, sens,
 * gap_min_run, gap_max_run, time (1) are stepped in place; flags_in: bit 0 last_force is set, bit 1
 * sens is set (flags_out likewise after the plan); limits (2): the gap limits, m (NaN: none checked);
 * forces (steps x N, written): F_{m+1..}; rail_end (2N, written): r, rdot at the end of the last
 * step done. code: 0 all steps done, 1 stopped after a violation, 2 a strong step did not converge
 * (steps_done: those before it; the arrays hold their end), 3 a rail row was not finite (VehicleModel's
 * ValueError; likewise). violation: None or (step h, magnet index, 0 contact / 1 over max, gap m,
 * time s). saturated: the bit mask of the last step done (N <= 64). */
static PyObject *plan_solve(PyObject *self, PyObject *args)
{
    PyObject *params_o, *o[13];
    double dt, tol;
    Py_ssize_t cars, horizon, steps, substeps, max_it;
    int single_update, flags_in;
    if (!PyArg_ParseTuple(args, "OnOdOOOOnnndnpOOiOOOOOO", &params_o, &cars, &o[0], &dt, &o[1], &o[2], &o[3],
                          &o[4], &horizon, &steps, &substeps, &tol, &max_it, &single_update, &o[5], &o[6],
                          &flags_in, &o[7], &o[8], &o[9], &o[10], &o[11], &o[12])) {
        return NULL;
    }
    if (cars < 1 || horizon < 1 || steps < 1 || steps > horizon) {
        PyErr_Format(PyExc_ValueError, "plan_solve: cars = %zd, horizon = %zd, steps = %zd; expected cars >= 1, "
                     "1 <= steps <= horizon", cars, horizon, steps);
        return NULL;
    }
    if (check_substeps(substeps) < 0) return NULL;
    if (!(dt > 0.0)) {
        PyErr_Format(PyExc_ValueError, "plan_solve: dt = %g; expected > 0", dt);
        return NULL;
    }
    Py_buffer pv, b[13];
    int got[13] = {0};
    Ems e;
    if (parse_params(params_o, &pv, &e) < 0) return NULL;
    const Py_ssize_t n = e.n, N = cars * n, size = 4 * N + 4 * cars, NN = N * N, nsens = 2 * NN + 2 * size * N;
    const Py_ssize_t rows = (horizon + 1) * N, pairs = horizon * (horizon + 1) / 2;
    PyObject *result = NULL;
    double *w = NULL;
    unsigned char *flags = NULL;
    Py_ssize_t *piv = NULL;
    if (N > 64) {
        PyErr_Format(PyExc_ValueError, "plan_solve: %zd magnets; at most 64 (the saturation mask)", N);
        goto done;
    }
    {
        /* y rail rate blocks force last_force sens limits gap_min_run gap_max_run time forces rail_end */
        const struct { Py_ssize_t count; int writable; const char *name; } spec[13] = {
            {size, 1, "y"}, {rows, 0, "rail"}, {rows, 0, "rate"}, {pairs * 2 * NN, 0, "blocks"}, {N, 0, "force"},
            {N, 1, "last_force"}, {nsens, 1, "sens"}, {2, 0, "limits"}, {N, 1, "gap_min_run"},
            {N, 1, "gap_max_run"}, {1, 1, "time"}, {steps * N, 1, "forces"}, {2 * N, 1, "rail_end"},
        };
        for (int i = 0; i < 13; i++) {
            if (get_view(o[i], &b[i], spec[i].count, spec[i].writable, spec[i].name) < 0) goto done;
            got[i] = 1;
        }
    }
    w = malloc((size_t)(2 * rows + 2 * size + 8 * N + STRONG_SCRATCH(n, cars)) * sizeof(double));
    flags = calloc((size_t)(2 * N), 1);
    piv = malloc((size_t)N * sizeof(Py_ssize_t));
    if (!w || !flags || !piv) {
        PyErr_NoMemory();
        goto done;
    }
    {
        double *R = w, *V = R + rows, *y1 = V + rows, *yk = y1 + size, *d = yk + size, *held = d + N;
        double *f = held + N, *defl = f + N, *rate = defl + N, *r1 = rate + N, *v1 = r1 + N, *gmin = v1 + N;
        double *gmax = gmin + N, *core = gmax + N;
        double *forces = b[11].buf, *rail_end = b[12].buf;
        const double *blocks = b[3].buf, *fm = b[4].buf;
        StrongRun sr = {
            .y = b[0].buf, .last = b[5].buf, .sens = b[6].buf, .run_min = b[8].buf, .run_max = b[9].buf,
            .time = b[10].buf, .limits = b[7].buf, .have_last = flags_in & 1, .have_sens = (flags_in >> 1) & 1,
            .violation_step = -1,
        };
        int code = 0;
        Py_ssize_t h = 1, done_steps = 0;
        memcpy(R, b[1].buf, (size_t)rows * sizeof(double));
        memcpy(V, b[2].buf, (size_t)rows * sizeof(double));
        memcpy(held, fm, (size_t)N * sizeof(double));
        Py_BEGIN_ALLOW_THREADS
        for (h = 1; h <= steps; h++) {
            const double *r0 = R + (h - 1) * N, *v0 = V + (h - 1) * N;
            int finite = 1;
            for (Py_ssize_t a = 0; a < N; a++) if (!isfinite(r0[a]) || !isfinite(v0[a])) finite = 0;
            if (!finite) { code = 3; break; }
            const double *S = blocks + ((h * (h - 1) / 2 + h - 1) * 2) * NN, *Sp = S + NN;
            for (Py_ssize_t a = 0; a < N; a++) d[a] = held[a] - fm[a];
            affine(N, R + h * N, S, d, defl);
            affine(N, V + h * N, Sp, d, rate);
            if (!strong_run_step(&e, cars, &sr, dt, r0, v0, held, defl, rate, S, Sp, substeps, tol, max_it,
                                 single_update, h, f, yk, y1, r1, v1, gmin, gmax, flags, core, piv)) {
                code = 2;
                break;
            }
            memcpy(forces + (h - 1) * N, f, (size_t)N * sizeof(double));
            memcpy(rail_end, r1, (size_t)N * sizeof(double));
            memcpy(rail_end + N, v1, (size_t)N * sizeof(double));
            done_steps = h;
            /* the rows h .. H take F_{m+h} in (ForecastSteps.choose: the product, then the sum) */
            for (Py_ssize_t a = 0; a < N; a++) d[a] = f[a] - fm[a];
            for (Py_ssize_t h2 = h; h2 <= horizon; h2++) {
                const double *S2 = blocks + ((h2 * (h2 - 1) / 2 + h - 1) * 2) * NN;
                affine(N, R + h2 * N, S2, d, R + h2 * N);
                affine(N, V + h2 * N, S2 + NN, d, V + h2 * N);
            }
            memcpy(held, f, (size_t)N * sizeof(double));
            if (sr.violation_step >= 0) {
                if (h < steps) code = 1;
                break;
            }
        }
        Py_END_ALLOW_THREADS
        PyObject *mask = mask_of(flags, N);
        PyObject *viol = sr.violation_step < 0 ? (Py_INCREF(Py_None), Py_None)
                         : Py_BuildValue("(Lnidd)", sr.violation_step, sr.violation_magnet, sr.violation_kind,
                                         sr.violation_gap, sr.violation_time);
        if (mask && viol) {
            result = Py_BuildValue("(ninndOiO)", done_steps, code, sr.iterations, sr.last_iterations, sr.last_update,
                                   mask, sr.have_last | (sr.have_sens << 1), viol);
        }
        Py_XDECREF(mask);
        Py_XDECREF(viol);
    }
done:
    free(w);
    free(flags);
    free(piv);
    for (int i = 0; i < 13; i++) if (got[i]) PyBuffer_Release(&b[i]);
    PyBuffer_Release(&pv);
    return result;
}

#ifndef MAGLEV_KERNEL_CORES_ONLY
static PyMethodDef methods[] = {
    {"integrate", integrate, METH_VARARGS,
     "integrate(params, y, dt, zr0, vr, substeps) -> (y1, gap_min, gap_max, saturated): EmsDynamics.integrate."},
    {"integrate_ramp", integrate_ramp, METH_VARARGS,
     "integrate_ramp(params, y, dt, r0, v0, r1, v1, substeps) -> (y1, gap_min, gap_max, saturated): "
     "EmsDynamics.integrate_ramp."},
    {"strong_solve", strong_solve, METH_VARARGS,
     "strong_solve(params, y, dt, r0, v0, force, deflection, rate, S, S', substeps, guess, sens, tol, "
     "max_iterations, single_update, out, sens_out) -> (y1, gap_min, gap_max, saturated, iterations, update, "
     "fresh, converged): strong.solve_strong_step."},
    {"train_strong_solve", train_strong_solve, METH_VARARGS,
     "train_strong_solve(params, cars, y, dt, r0, v0, force, deflection, rate, S, S', substeps, guess, sens, tol, "
     "max_iterations, single_update, out, sens_out) -> as strong_solve: strong.solve_strong_step of a TrainDynamics "
     "of `cars` cars of the car `params` packs."},
    {"plan_solve", plan_solve, METH_VARARGS,
     "plan_solve(params, cars, y, dt, rail, rate, blocks, force, horizon, steps, substeps, tol, max_iterations, "
     "single_update, last_force, sens, flags_in, limits, gap_min_run, gap_max_run, time, forces, rail_end) -> "
     "(steps_done, code, iterations, last_iterations, last_update, saturated, flags_out, violation): a lockstep "
     "load plan's strong steps against a rail forecast."},
    {"outputs", outputs, METH_VARARGS,
     "outputs(params, y, zr, vr, out, flags): the algebraic outputs of EmsDynamics.outputs, rows in EmsOutputs' "
     "order."},
    {"rail_forces", rail_forces, METH_VARARGS,
     "rail_forces(params, y, zr, vr) -> list of N per magnet: EmsDynamics.rail_force_list."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ems_kernels", "Compiled twin of the EMS vehicle's integration.", -1, methods,
};

PyMODINIT_FUNC PyInit__ems_kernels(void)
{
    return PyModule_Create(&module);
}
#endif  /* MAGLEV_KERNEL_CORES_ONLY */
