/*
 * The monolithic coupled run of maglev_guideway.studies.coupled (CoupledRun.step, strong scheme) as
 * one C loop over the steps: the guideway's compiled strong-coupling side (model/_kernels.c) and
 * the EMS vehicle's compiled strong step (vehicle/_ems_kernels.c), called on C arrays with no
 * Python between them. No ROS, no numpy C API (plain CPython buffers).
 *
 * Why: one strong step of the shipped car costs ~70 us in those kernels, and the Python around
 * them (the layers of CoupledRun.step, VehicleModel.strong_step, EmsController.strong_step,
 * InterfaceJacobian.predict / step_strong / rail, the records and list conversions) another
 * ~150 us (bench/strong_step.py, cProfile of run_coupled). This loop does what those layers do,
 * in the same order and with the same floating-point operations, so its results are theirs
 * (test/test_coupled_kernels.py compares the two paths).
 *
 * The two kernel files are compiled into this module as well (a unity build: their cores are
 * static functions; MAGLEV_KERNEL_CORES_ONLY leaves out their Python module tables), so the
 * model and the vehicle stay separate extensions that do not depend on each other.
 *
 *   coupled_run(plan, update_t, load_rows, work, features, ems, y, substeps, tol, max_iterations,
 *               single_update, x, v, force, last_force, sens, flags_in, irregularity, mid_rows,
 *               times, gap_min_run, gap_max_run, limits, stop_on_violation, k0, k_end,
 *               mids, forces, states, rails, rail_end)
 *     -> (k, code, iterations, last_iterations, last_update, saturated, flags_out, violation)
 *
 * One step t_k -> t_{k+1} (k = k0 .. k_end - 1, k >= 1; CoupledRun.step's strong branch):
 *   1. r_k, rdot_k under the magnets at x_k (InterfaceJacobian.rail: rail_core's series from the
 *      footprints' polynomials at x_k, which step k - 1 computed at its x_{k+1}), plus the
 *      irregularity row k (RailUnderMagnets.rail);
 *   2. the prediction (predict_core: x_{k+1}, r_hat, rdot_hat, S, S', from the footprints at
 *      x_{k+1} and s(t_k) = U_k F_k of step k - 1), plus the irregularity row k + 1
 *      (RailUnderMagnets.predict);
 *   3. the vehicle's strong step (EmsController.strong_step: the guess 2 F_k - F_{k-1}, or F_k after
 *      a reset; strong_core; its sensitivities kept while it converges in <= 3 evaluations or were
 *      fresh), the gap bookkeeping of VehicleModel._stepped and _check_gaps (the first violation);
 *   4. the guideway's strong step (interface_features' sums: s(t_k) from step k - 1, s(t_{k+1});
 *      then advance: ExactStepper.step_features);
 *   5. the records of run_coupled at k + 1: the probe rows times q, F_{k+1}, y_{k+1}, r_{k+1}.
 *
 * Arguments (float64 C-contiguous buffers unless said): plan, update_t, load_rows as the model's
 * kernels take them; work ([q; qdot; f_k; f_k+1], written), features (2 x nf, written: s(t_k),
 * s(t_k+1) of the last step); ems: EmsDynamics.kernel_parameters; y (size, in/out); x (n, in/out:
 * x_k); v (n); force (n, in/out: F_k); last_force (n, in/out: F_{k-1}); sens (2n^2 + 2 size n,
 * in/out: D_r, D_v, Y_r, Y_v); flags_in: int, bit 0 = last_force is set, bit 1 = sens is set;
 * irregularity: None, or rows (k_end + 1 rows, 2n: u-bar, v du-bar/dx at x_k); mid_rows (P x nq);
 * times (2, in/out: the vehicle's and the stepper's time, each advanced by += dt as they do);
 * gap_min_run, gap_max_run (n, in/out: VehicleModel's running extremes); limits (2: the gap limits,
 * m; NaN: none); mids (rows x P), forces (rows x n), states (rows x size), rails (rows x n): the
 * records, row k + 1 written for each step; rail_end (2n, written): r_{k+1}, rdot_{k+1} of the last
 * step done (VehicleModel's rail estimate).
 *
 * code: 0 all steps done, 1 stopped after the step with the first gap violation (stop_on_violation),
 * 2 the strong step did not converge (k = the last completed step; the arrays hold t_k), 3 a rail
 * value under the magnets was not finite (VehicleModel's ValueError; likewise). iterations: the sum
 * over the steps done; last_iterations, last_update: the last strong step's (the update, N, names a
 * step that did not converge); saturated: the bit mask of the last step (n <= 64); flags_out: as flags_in
 * after the run; violation: None or (step, magnet index, kind 0 contact / 1 over max, gap m,
 * vehicle time s).
 */
#pragma GCC diagnostic ignored "-Wunused-function"    /* the two files' Python wrappers, not used here */
#define MAGLEV_KERNEL_CORES_ONLY
#include "../model/_kernels.c"
#include "../vehicle/_ems_kernels.c"
#undef MAGLEV_KERNEL_CORES_ONLY

enum { RUN_DONE, RUN_VIOLATION, RUN_NOT_CONVERGED, RUN_NOT_FINITE };

/* The writable float64 buffer `obj` of exactly `count` doubles (ValueError naming it otherwise). */
static int get_sized(PyObject *obj, Py_buffer *view, Py_ssize_t count, int writable, const char *name)
{
    if (get_array(obj, view, writable, 0, name) < 0) return -1;
    if (count_of(view, 0) != count) {
        PyErr_Format(PyExc_ValueError, "coupled_run: %s has %zd values; expected %zd", name, count_of(view, 0),
                     count);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* What the step loop reads and writes (coupled_run's buffers, unpacked). */
typedef struct {
    const Plan *p;
    const Ems *e;
    const StepSizes *z;
    Py_ssize_t n, size, nn, nf, nq, probes, substeps, max_it, k0, k_end;
    double tol;
    int single_update, stop_on_violation;
    int phi_shared;         /* update_t's state rows are the plan's Phi^T, bit for bit */
    double *ws;
    unsigned char *flags;
    Py_ssize_t *piv;
    double *y, *x, *force, *last, *sens, *times, *run_min, *run_max, *mids, *forces, *states, *rails, *rail_end;
    double *work, *features;
    const double *v, *mid_rows, *limits, *irr, *update_t, *load_rows;
    /* in and out */
    int have_last, have_sens;
    /* out */
    int code, violation_kind;
    Py_ssize_t k, iterations, last_iterations;
    long long violation_step, violation_magnet;
    double violation_gap, violation_time, last_update;
} Loop;

/* The steps k0 .. k_end - 1 (the module docstring's 1.-5.), run without the GIL. (An AVX2 clone
 * of it, as model/_kernels.c's MULTIVERSION, measured no faster side by side: its time is in the
 * kernels it calls, which have their own.) */
static void step_loop(Loop *L)
{
    const Plan *pp = L->p;
    const Ems *ep = L->e;
    const Py_ssize_t n = L->n, size = L->size, nn = L->nn, nf = L->nf, nq = L->nq, probes = L->probes;
    const Py_ssize_t substeps = L->substeps, max_it = L->max_it, k0 = L->k0, k_end = L->k_end;
    const double tol = L->tol;
    const int single_update = L->single_update, stop_on_violation = L->stop_on_violation;
    double *ws = L->ws;
    unsigned char *flags = L->flags;
    Py_ssize_t *piv = L->piv;
    const Py_ssize_t n4 = round4(n), m = 2 * n4, width = pp->width;
    double *rail_ws = ws, *pred_ws = rail_ws + rail_series_scratch(pp, n);
    double *adv = pred_ws + predict_from_scratch(pp, n);
    double *y1 = adv + L->z->n_state, *y0 = y1 + size, *rk = y0 + size, *r1 = rk + 2 * n, *v1 = r1 + n;
    double *gmin = v1 + n, *gmax = gmin + n, *f = gmax + n, *pred = f + n, *edges = pred + 3 * n + 2 * nn;
    double *t_now = edges + m, *t_next = t_now + width * m, *u1 = t_next + width * m, *sk = u1 + nf * n4;
    double *core = sk + nf;
    double *y = L->y, *x = L->x, *force = L->force, *last = L->last, *sens = L->sens;
    const double *v = L->v, *mid_rows = L->mid_rows, *limits = L->limits;
    double *times = L->times, *run_min = L->run_min, *run_max = L->run_max;
    double *mids = L->mids, *forces = L->forces, *states = L->states, *rails = L->rails, *rail_end = L->rail_end;
    const double *irr = L->irr;
    double *work = L->work, *features = L->features;
    const double *update_t = L->update_t, *load_rows = L->load_rows;
    const double dt = pp->dt;
    StrongRun sr = {
        .y = y, .last = last, .sens = sens, .run_min = run_min, .run_max = run_max, .time = times, .limits = limits,
        .have_last = L->have_last, .have_sens = L->have_sens, .violation_step = -1,
    };
    int code = RUN_DONE;
    Py_ssize_t k = k0;
    /* The footprints at x_k0: their polynomials and s(t_k0) = U_k0 F_k0. Each step leaves those of
     * x_{k+1} (t_next, s(t_{k+1})) to the next, which would compute the same doubles from x_{k+1}. */
    footprint_polynomials(pp, n, x, width, edges, t_now);
    footprint_differences(n4, nf, t_now, u1);
    unit_features(pp, n4, u1, u1);
    load_features(u1, n4, force, n, nf, sk);
    for (k = k0; k < k_end; k++) {
        const double *q = work, *qd = work + nq;
        /* 1. the rail under the magnets at t_k (+ the irregularity at x_k) */
        rail_series(pp, n, q, qd, x, v, t_now, rk, rail_ws);
        if (irr) {
            const double *u = irr + k * 2 * n;
            for (Py_ssize_t j = 0; j < 2 * n; j++) rk[j] = rk[j] + u[j];
        }
        int finite = 1;
        for (Py_ssize_t j = 0; j < 2 * n; j++) if (!isfinite(rk[j])) finite = 0;
        if (!finite) { code = RUN_NOT_FINITE; break; }
        /* 2. the prediction of the step with F_k held (+ the irregularity at x_{k+1}) */
        for (Py_ssize_t i = 0; i < n; i++) pred[i] = x[i] + v[i] * dt;          /* x_{k+1} */
        footprint_polynomials(pp, n, pred, width, edges, t_next);
        predict_from(pp, n, pred, v, force, q, qd, t_next, sk, u1, pred, adv, pred_ws);
        if (irr) {
            const double *u = irr + (k + 1) * 2 * n;
            for (Py_ssize_t j = 0; j < 2 * n; j++) pred[n + j] = pred[n + j] + u[j];
        }
        /* 3. the vehicle's strong step, its bookkeeping (VehicleModel._stepped, _check_gaps) */
        if (!strong_run_step(ep, 1, &sr, dt, rk, rk + n, force, pred + n, pred + 2 * n, pred + 3 * n,
                             pred + 3 * n + nn, substeps, tol, max_it, single_update, k + 1, f, y0, y1, r1, v1, gmin,
                             gmax, flags, core, piv)) {
            code = RUN_NOT_CONVERGED;
            break;
        }
        /* 4. the guideway's strong step: features of F_k at x_k and F_{k+1} at x_{k+1}, the update */
        memcpy(features, sk, (size_t)nf * sizeof(double));
        load_features(u1, n4, f, n, nf, features + nf);
        memcpy(sk, features + nf, (size_t)nf * sizeof(double));
        advance_core(update_t, load_rows, work, features, L->z, L->phi_shared, adv);
        double *t = t_now;
        t_now = t_next;
        t_next = t;
        times[1] += dt;
        memcpy(x, pred, (size_t)n * sizeof(double));
        memcpy(force, f, (size_t)n * sizeof(double));
        /* 5. the records at t_{k+1} */
        const Py_ssize_t row = k + 1;
        for (Py_ssize_t i = 0; i < probes; i++) {
            const double *r = mid_rows + i * nq;
            double acc = 0.0;
            for (Py_ssize_t j = 0; j < nq; j++) acc += r[j] * work[j];
            mids[row * probes + i] = acc;
        }
        memcpy(forces + row * n, f, (size_t)n * sizeof(double));
        memcpy(states + row * size, y1, (size_t)size * sizeof(double));
        memcpy(rails + row * n, r1, (size_t)n * sizeof(double));
        memcpy(rail_end, r1, (size_t)n * sizeof(double));
        memcpy(rail_end + n, v1, (size_t)n * sizeof(double));
        if (sr.violation_step >= 0 && stop_on_violation) {
            k++;
            code = RUN_VIOLATION;
            break;
        }
    }
    L->have_last = sr.have_last;
    L->have_sens = sr.have_sens;
    L->code = code;
    L->k = k;
    L->iterations = sr.iterations;
    L->last_iterations = sr.last_iterations;
    L->violation_step = sr.violation_step;
    L->violation_magnet = (long long)sr.violation_magnet;
    L->violation_kind = sr.violation_kind;
    L->violation_gap = sr.violation_gap;
    L->violation_time = sr.violation_time;
    L->last_update = sr.last_update;
}

#define N_BUFFERS 22

static PyObject *coupled_run(PyObject *self, PyObject *args)
{
    PyObject *o[N_BUFFERS], *irr_o;
    Py_ssize_t substeps, max_it, k0, k_end;
    double tol;
    int single_update, flags_in, stop_on_violation;
    /* plan update_t load_rows work features ems y | substeps tol max_it single | x v force last sens |
     * flags | irr mid_rows times gmin gmax limits | stop k0 k_end | mids forces states rails */
    if (!PyArg_ParseTuple(args, "OOOOOOOndnpOOOOOiOOOOOOpnnOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &substeps, &tol, &max_it, &single_update, &o[7], &o[8], &o[9], &o[10], &o[11],
                          &flags_in, &irr_o, &o[12], &o[13], &o[14], &o[15], &o[16], &stop_on_violation, &k0,
                          &k_end, &o[17], &o[18], &o[19], &o[20], &o[21])) {
        return NULL;
    }
    if (check_substeps(substeps) < 0) return NULL;
    Py_buffer pv, ev, b[N_BUFFERS], iv;
    int got[N_BUFFERS] = {0}, have_iv = 0, have_pv = 0, have_ev = 0;
    PyObject *result = NULL;
    double *ws = NULL;
    unsigned char *flags = NULL;
    Py_ssize_t *piv = NULL;
    Plan p;
    Ems e;
    StepSizes z;
    if (get_plan(o[0], &pv, &p) < 0) goto done;
    have_pv = 1;
    if (parse_params(o[5], &ev, &e) < 0) goto done;
    have_ev = 1;
    const Py_ssize_t n = e.n, size = 4 * n + 4, nn = n * n, nsens = 2 * nn + 2 * size * n, nq = p.nq;
    const Py_ssize_t nf = p.nf;
    {
        static const char *const names[3] = {"update_t", "load_rows", "work"};
        static const int writable[3] = {0, 0, 1};
        if (get_arrays(o + 1, b + 1, 3, names, writable, NULL) < 0) goto done;
        got[1] = got[2] = got[3] = 1;
    }
    if (get_sized(o[4], &b[4], 2 * nf, 1, "features") < 0) goto done;
    got[4] = 1;
    if (step_sizes(&b[1], &b[2], &b[3], &b[4], &z) < 0) goto done;
    if (z.n_state != 2 * nq || z.n_features != nf || z.n_loaded != p.nl) {
        PyErr_SetString(PyExc_ValueError, "coupled_run: the stepper's arrays do not match the plan");
        goto done;
    }
    const Py_ssize_t rows = k_end + 1;
    if (k0 < 1 || k_end < k0) {
        PyErr_Format(PyExc_ValueError, "coupled_run: steps k0 = %zd .. k_end = %zd; expected 1 <= k0 <= k_end", k0,
                     k_end);
        goto done;
    }
    {
        const struct { Py_ssize_t count; int writable; const char *name; } spec[] = {
            {size, 1, "y"}, {n, 1, "x"}, {n, 0, "v"}, {n, 1, "force"}, {n, 1, "last_force"}, {nsens, 1, "sens"},
        };
        for (int i = 0; i < 6; i++) {
            if (get_sized(o[6 + i], &b[6 + i], spec[i].count, spec[i].writable, spec[i].name) < 0) goto done;
            got[6 + i] = 1;
        }
    }
    /* (b[6] = y, b[7..11] = x, v, force, last_force, sens) */
    if (get_array(o[12], &b[12], 0, 0, "mid_rows") < 0) goto done;
    got[12] = 1;
    const Py_ssize_t probes = count_of(&b[12], 0) / nq;
    if (probes * nq != count_of(&b[12], 0)) {
        PyErr_SetString(PyExc_ValueError, "coupled_run: mid_rows is not (P x nq)");
        goto done;
    }
    {
        const struct { Py_ssize_t count; int writable; const char *name; } spec[] = {
            {2, 1, "times"}, {n, 1, "gap_min_run"}, {n, 1, "gap_max_run"}, {2, 0, "limits"},
            {rows * probes, 1, "mids"}, {rows * n, 1, "forces"}, {rows * size, 1, "states"}, {rows * n, 1, "rails"},
            {2 * n, 1, "rail_end"},
        };
        for (int i = 0; i < 9; i++) {
            const int slot = i < 4 ? 13 + i : 17 + (i - 4);
            if (get_sized(o[slot], &b[slot], spec[i].count, spec[i].writable, spec[i].name) < 0) goto done;
            got[slot] = 1;
        }
    }
    if (irr_o != Py_None) {
        if (get_sized(irr_o, &iv, rows * 2 * n, 0, "irregularity") < 0) goto done;
        have_iv = 1;
    }
    {
        const Py_ssize_t m = 2 * round4(n);
        const size_t scratch_doubles = rail_series_scratch(&p, n) + predict_from_scratch(&p, n) + (size_t)z.n_state
                                       + (size_t)(2 * size + 10 * n + 2 * nn + m + 2 * p.width * m
                                                  + nf * round4(n) + nf)
                                       + (size_t)STRONG_SCRATCH(n, 1);
        ws = malloc(scratch_doubles * sizeof(double));
        flags = calloc((size_t)(2 * n), 1);
        piv = malloc((size_t)n * sizeof(Py_ssize_t));
        if (!ws || !flags || !piv) {
            PyErr_NoMemory();
            goto done;
        }
    }
    {
        Loop L = {
            .p = &p, .e = &e, .z = &z, .n = n, .size = size, .nn = nn, .nf = nf, .nq = nq, .probes = probes,
            .substeps = substeps, .max_it = max_it, .k0 = k0, .k_end = k_end, .tol = tol,
            .single_update = single_update, .stop_on_violation = stop_on_violation,
            .phi_shared = memcmp(b[1].buf, p.phi_t, (size_t)(p.ns * p.ns) * sizeof(double)) == 0, .ws = ws, .flags = flags,
            .piv = piv, .y = b[6].buf, .x = b[7].buf, .force = b[9].buf, .last = b[10].buf, .sens = b[11].buf,
            .times = b[13].buf, .run_min = b[14].buf, .run_max = b[15].buf, .mids = b[17].buf, .forces = b[18].buf,
            .states = b[19].buf, .rails = b[20].buf, .rail_end = b[21].buf, .work = b[3].buf, .features = b[4].buf,
            .v = b[8].buf, .mid_rows = b[12].buf, .limits = b[16].buf, .irr = have_iv ? iv.buf : NULL,
            .update_t = b[1].buf, .load_rows = b[2].buf, .have_last = flags_in & 1, .have_sens = (flags_in >> 1) & 1,
        };
        Py_BEGIN_ALLOW_THREADS
        step_loop(&L);
        Py_END_ALLOW_THREADS
        unsigned long long mask = 0;
        for (Py_ssize_t j = 0; j < n && j < 64; j++) if (flags[j]) mask |= 1ULL << j;
        PyObject *viol = L.violation_step < 0 ? (Py_INCREF(Py_None), Py_None)
                         : Py_BuildValue("(LLidd)", L.violation_step, L.violation_magnet, L.violation_kind,
                                         L.violation_gap, L.violation_time);
        if (viol) {
            result = Py_BuildValue("(ninndKiN)", L.k, L.code, L.iterations, L.last_iterations, L.last_update, mask,
                                   L.have_last | (L.have_sens << 1), viol);
        }
    }
done:
    free(ws);
    free(flags);
    free(piv);
    if (have_iv) PyBuffer_Release(&iv);
    for (int i = 0; i < N_BUFFERS; i++) if (got[i]) PyBuffer_Release(&b[i]);
    if (have_ev) PyBuffer_Release(&ev);
    if (have_pv) PyBuffer_Release(&pv);
    return result;
}

static PyMethodDef coupled_methods[] = {
    {"coupled_run", coupled_run, METH_VARARGS,
     "coupled_run(...): steps k0 .. k_end of the monolithic strong coupled run (studies.coupled)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef coupled_module = {
    PyModuleDef_HEAD_INIT, "_coupled_kernels", "The monolithic coupled run of maglev_guideway.studies in C.", -1,
    coupled_methods,
};

PyMODINIT_FUNC PyInit__coupled_kernels(void)
{
    return PyModule_Create(&coupled_module);
}
