/*
 * R_norm's sample counts for the lookahead, compiled: the same arithmetic as the numpy
 * path of agents.lookahead.Lookahead._norm_over_horizon (the penalty sets of eq. 6-8,
 * crowdnav_gym.norms.violations_of), element by element instead of array by array.
 *
 * Why compiled: a query's R_norm is a few hundred elements, and numpy's cost per array
 * operation (about 1-3 us, some fifty operations) is most of the norm policies' time
 * above SA-CADRL(none)'s. The loops below do the same IEEE operations in the same order
 * on each element (built with -ffp-contract=off, so no fused multiply-adds), so every
 * set test, and hence every count, is the numpy path's bit for bit; the tests hold the
 * two paths to that. Where this module is not built, the numpy path runs instead.
 *
 * Only the Python C API is used (buffers of float64), so building needs no numpy
 * headers.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define KERNEL_NAME "_norm_kernel"
#include "_kernel_common.h"

typedef struct {
    double pass_lo, pass_hi, ovtk_lo, ovtk_hi; /* strict bounds on p~y, per side */
    double cross_lo, cross_hi;                 /* strict bounds on phi~ - psi (eq. 8) */
    double three_quarter_pi, quarter_pi, pi, two_pi;
    double goal_margin, norm_reach;
    double rounding; /* |p~y|, |dv~y| this small are a rotation's rounding: 0 */
} Consts;

/* One call's arrays and sizes for count_core. */
typedef struct {
    const double *js, *heading, *ux, *uy, *times, *dt;
    double *out;
    Py_ssize_t B, A, K, T, D, ego, other;
    Py_ssize_t fpx, fpy, fovx, fovy, fda, fphi, fbon, fdg;
    double side, horizon;
    int per_agent, filter_slots;
} Query;

/* The counts of `counts` into q->out; their total, or -1 when out of memory. */
static long count_core(const Query *q, const Consts *cp)
{
    const double *js = q->js, *heading = q->heading, *ux = q->ux, *uy = q->uy;
    const double *times = q->times, *dt = q->dt;
    double *out = q->out;
    const Py_ssize_t B = q->B, A = q->A, K = q->K, T = q->T, D = q->D, ego = q->ego;
    const Py_ssize_t other = q->other, fpx = q->fpx, fpy = q->fpy, fovx = q->fovx;
    const Py_ssize_t fovy = q->fovy, fda = q->fda, fphi = q->fphi, fbon = q->fbon;
    const Py_ssize_t fdg = q->fdg;
    const double side = q->side, horizon = q->horizon;
    const int per_agent = q->per_agent, filter_slots = q->filter_slots;
    const Consts c = *cp;
    unsigned char *keep = PyMem_Malloc((size_t)K);
    if (!keep) {
        return -1;
    }
#define NB(b, k, f) js[(b) * D + ego + (k) * other + (f)]
    for (Py_ssize_t k = 0; k < K; k++) {
        keep[k] = 1;
    }
    if (filter_slots) {
        /* Only slots that can come within reach of a set over the horizon matter. */
        double top = -INFINITY, ovtop = -INFINITY;
        for (Py_ssize_t i = 0; i < B * A; i++) {
            double s2 = ux[i] * ux[i] + uy[i] * uy[i];
            if (s2 > top || isnan(s2)) {
                top = s2;
            }
        }
        for (Py_ssize_t k = 0; k < K; k++) {
            for (Py_ssize_t b = 0; b < B; b++) {
                double h = hypot(NB(b, k, fovx), NB(b, k, fovy));
                if (h > ovtop || isnan(h)) {
                    ovtop = h;
                }
            }
        }
        double reach = c.norm_reach + horizon * (sqrt(top) + ovtop);
        int any = 0;
        for (Py_ssize_t k = 0; k < K; k++) {
            keep[k] = 0;
            for (Py_ssize_t b = 0; b < B; b++) {
                if (NB(b, k, fda) < reach) {
                    keep[k] = 1;
                }
            }
            any |= keep[k];
        }
        if (!any) {
            for (Py_ssize_t i = 0; i < B * A; i++) {
                out[i] = 0.0;
            }
            PyMem_Free(keep);
            return 0;
        }
    }
    const double reach2 = c.norm_reach * c.norm_reach;
    int within = 0; /* some slot within reach of a set at some sample */
    long total = 0;
    for (Py_ssize_t b = 0; b < B; b++) {
        const double dg = js[b * D + fdg];
        for (Py_ssize_t a = 0; a < A; a++) {
            const Py_ssize_t i = b * A + a;
            const double u = ux[i], v = uy[i], speed2 = u * u + v * v;
            long count = 0;
            for (Py_ssize_t j = 0; j < T; j++) {
                const double t = times[j];
                const double qx = u * t, qy = v * t;
                /* The closest kept slot: numpy's argmin, the first least (or NaN). */
                Py_ssize_t pick = -1;
                double rxc = 0.0, ryc = 0.0, da2 = 0.0;
                for (Py_ssize_t k = 0; k < K; k++) {
                    if (!keep[k]) {
                        continue;
                    }
                    const double rx = (NB(b, k, fpx) + NB(b, k, fovx) * t) - qx;
                    const double ry = (NB(b, k, fpy) + NB(b, k, fovy) * t) - qy;
                    const double d2 = rx * rx + ry * ry;
                    if (d2 < reach2) {
                        within = 1;
                    }
                    if (pick < 0 || (!isnan(da2) && (d2 < da2 || isnan(d2)))) {
                        pick = k, rxc = rx, ryc = ry, da2 = d2;
                    }
                }
                if (per_agent && !(t <= dt[b])) {
                    continue;
                }
                /* Each set needs a real closest neighbour with the agent beyond the goal
                 * margin; the tests run in an order that skips what cannot matter, each
                 * one as violations_of computes it. */
                const double cbon = NB(b, pick, fbon);
                if (!(cbon > 0.5)) {
                    continue;
                }
                const double gx = dg - qx;
                const double dgt = hypot(gx, qy); /* the goal frame of time t */
                if (!(dgt > c.goal_margin)) {
                    continue;
                }
                double cs = 1.0, sn = 0.0;
                if (!(dgt == 0.0)) {
                    cs = gx / dgt;
                    sn = -qy / dgt;
                }
                const double px = cs * rxc + sn * ryc;
                const int ahead = (px > 0) & (px < 4);
                /* sqrt(d2) < 2 needs d2 < 4: sqrt is monotone and sqrt(4) = 2. */
                if (!ahead && !(da2 < 4)) {
                    continue;
                }
                const double cvx = NB(b, pick, fovx), cvy = NB(b, pick, fovy);
                const double cphi = NB(b, pick, fphi);
                const double wx = cvx - u, wy = cvy - v;
                const double py_raw = cs * ryc - sn * rxc;
                /* As violations_of: py_raw * (|py_raw| > rounding), signed zero included. */
                const double py = py_raw * (double)(fabs(py_raw) > c.rounding);
                const double dphi = np_remainder((cphi - heading[i]) + c.pi, c.two_pi) - c.pi;
                const double adphi = fabs(dphi);
                const int passing = ahead & (px > 1) & (py > c.pass_lo) & (py < c.pass_hi) &
                                    (adphi > c.three_quarter_pi);
                const int overtaking = ahead & (px < 3) & (py > c.ovtk_lo) &
                                       (py < c.ovtk_hi) & (adphi < c.quarter_pi) &
                                       (speed2 > cvx * cvx + cvy * cvy);
                int crossing = (da2 < 4) && (sqrt(da2) < 2) && (dphi > c.cross_lo) &&
                               (dphi < c.cross_hi);
                if (crossing) {
                    /* phi~_rot > 0 (the neighbour's velocity relative to the agent's, as
                     * violations_of forms it with v = 0, signed zeros included). */
                    const double ovx = cs * wx + sn * wy, ovy = cs * wy - sn * wx;
                    const double dvy = side > 0 ? ovy - 0.0 : 0.0 - ovy;
                    crossing = (fabs(dvy) > c.rounding) && ((ovx - 0.0) / dvy > 0);
                }
                count += passing | overtaking | crossing;
            }
            out[i] = (double)count;
            total += count;
        }
    }
#undef NB
    if (!within && total) {
        /* The numpy path returns no penalty when nobody comes within reach. */
        for (Py_ssize_t i = 0; i < B * A; i++) {
            out[i] = 0.0;
        }
        total = 0;
    }
    PyMem_Free(keep);
    return total;
}

/*
 * counts(js, heading, ux, uy, times, dt, out, shape, fields, side, per_agent,
 *        filter_slots, horizon, consts) -> number of (state, action, sample) triples in
 * a penalty set.
 *
 * js (B, D) joint states; heading, ux, uy (B, A) each action's heading and velocity;
 * times (T,) the sample times; dt (B,) each agent's horizon, read only with per_agent
 * (else any buffer); out (B, A) receives the counts. shape = (B, A, K, T, D, ego_dim,
 * other_dim); fields = the offsets of p~x, p~y, v~x, v~y, d~a, phi~, b~on within a
 * neighbour block and of d_g in the ego block. filter_slots: drop the slots that cannot
 * come within reach of a set over ``horizon``, as the numpy path does for many slots.
 */
static PyObject *counts(PyObject *self, PyObject *args)
{
    Py_buffer js_b, head_b, ux_b, uy_b, t_b, dt_b, out_b;
    Py_ssize_t B, A, K, T, D, ego, other;
    Py_ssize_t fpx, fpy, fovx, fovy, fda, fphi, fbon, fdg;
    double side, horizon;
    int per_agent, filter_slots;
    Consts c;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*w*(nnnnnnn)(nnnnnnnn)dppd(ddddddddddddd)", &js_b,
                          &head_b, &ux_b, &uy_b, &t_b, &dt_b, &out_b, &B, &A, &K, &T, &D,
                          &ego, &other, &fpx, &fpy, &fovx, &fovy, &fda, &fphi, &fbon, &fdg,
                          &side, &per_agent, &filter_slots, &horizon, &c.pass_lo, &c.pass_hi,
                          &c.ovtk_lo, &c.ovtk_hi, &c.cross_lo, &c.cross_hi,
                          &c.three_quarter_pi, &c.quarter_pi, &c.pi, &c.two_pi,
                          &c.goal_margin, &c.norm_reach, &c.rounding)) {
        return NULL;
    }
    PyObject *result = NULL;
    const Py_ssize_t fields[] = {fpx, fpy, fovx, fovy, fda, fphi, fbon, fdg};
    /* Every offset count_core forms is within B * D, B * A or T. */
    if (!at_least("B", B, 0) || !at_least("A", A, 0) || !at_least("K", K, 1) ||
        !at_least("T", T, 0) || !width_is(D, K, ego, other) ||
        !offsets_within("fields", fields, 0, 7, other, "neighbour block (other_dim)") ||
        !offsets_within("fields", fields, 7, 8, ego, "ego block (ego_dim)") ||
        !fits("B * D", B, D, 1) || !fits("B * A", B, A, 1) || !fits("T", T, 1, 1) ||
        !check_floats("js", &js_b, B * D) || !check_floats("heading", &head_b, B * A) ||
        !check_floats("ux", &ux_b, B * A) || !check_floats("uy", &uy_b, B * A) ||
        !check_floats("times", &t_b, T) || (per_agent && !check_floats("dt", &dt_b, B)) ||
        !check_floats("out", &out_b, B * A)) {
        goto done;
    }
    Query q = {js_b.buf, head_b.buf, ux_b.buf, uy_b.buf, t_b.buf, dt_b.buf, out_b.buf,
               B, A, K, T, D, ego, other, fpx, fpy, fovx, fovy, fda, fphi, fbon, fdg,
               side, horizon, per_agent, filter_slots};
    const long total = count_core(&q, &c);
    if (total < 0) {
        PyErr_NoMemory();
        goto done;
    }
    result = PyLong_FromLong(total);
done:
    PyBuffer_Release(&js_b);
    PyBuffer_Release(&head_b);
    PyBuffer_Release(&ux_b);
    PyBuffer_Release(&uy_b);
    PyBuffer_Release(&t_b);
    PyBuffer_Release(&dt_b);
    PyBuffer_Release(&out_b);
    return result;
}

/*
 * penalties(js, ax, ay, heading, moving, times, out, shape, fields, side, per_agent,
 *           filter_slots, horizons, charge, consts) -> number of (state, action, sample)
 * triples in a penalty set.
 *
 * Lookahead.norm_penalty over every candidate action: R_norm (B, A) into out, from joint
 * states js (B, D) and the unit actions ax, ay (A,) with their headings and whether they
 * move (A,) bool; each action's velocity, heading (standing still keeps the agent's) and
 * horizon, and the number of samples, as the Python side derives them for `counts`.
 * times (>= T,) the norm sample times; shape = (B, A, K, D, ego_dim, other_dim, v_pref's
 * and psi's offsets); fields as for counts; horizons = (horizon, horizon_distance, norm
 * interval, fewest and most intervals, samples in the norm window or 0 for none);
 * charge: what one sample in a set pays.
 */
static PyObject *penalties(PyObject *self, PyObject *args)
{
    Py_buffer js_b, ax_b, ay_b, head_b, mov_b, t_b, out_b;
    Py_ssize_t B, A, K, D, ego, other, fvp, fpsi;
    Py_ssize_t fpx, fpy, fovx, fovy, fda, fphi, fbon, fdg;
    double side, horizon, distance, interval, fewest, most, window, charge;
    int per_agent, filter_slots;
    Consts c;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*w*(nnnnnnnn)(nnnnnnnn)dpp(dddddd)d(ddddddddddddd)",
                          &js_b, &ax_b, &ay_b, &head_b, &mov_b, &t_b, &out_b, &B, &A, &K, &D,
                          &ego, &other, &fvp, &fpsi, &fpx, &fpy, &fovx, &fovy, &fda, &fphi,
                          &fbon, &fdg, &side, &per_agent, &filter_slots, &horizon, &distance,
                          &interval, &fewest, &most, &window, &charge, &c.pass_lo, &c.pass_hi,
                          &c.ovtk_lo, &c.ovtk_hi, &c.cross_lo, &c.cross_hi,
                          &c.three_quarter_pi, &c.quarter_pi, &c.pi, &c.two_pi,
                          &c.goal_margin, &c.norm_reach, &c.rounding)) {
        return NULL;
    }
    PyObject *result = NULL;
    double *work = NULL;
    const Py_ssize_t times_held = t_b.len / (Py_ssize_t)sizeof(double);
    const Py_ssize_t ego_fields[] = {fvp, fpsi};
    const Py_ssize_t fields[] = {fpx, fpy, fovx, fovy, fda, fphi, fbon, fdg};
    /* Every offset below is within B * D or B * A, and the work holds 3 B A + B + 1
     * float64: at most 4 B A + 1, or B + 1 (within B * D) where A = 0. */
    if (!at_least("B", B, 0) || !at_least("A", A, 0) || !at_least("K", K, 1) ||
        !width_is(D, K, ego, other) ||
        !offsets_within("shape's (v_pref, psi) offsets", ego_fields, 0, 2, ego,
                        "ego block (ego_dim)") ||
        !offsets_within("fields", fields, 0, 7, other, "neighbour block (other_dim)") ||
        !offsets_within("fields", fields, 7, 8, ego, "ego block (ego_dim)") ||
        !fits("A", A, 1, 1) || !fits("B * D", B, D, 1) || !fits("B * A", B, A, 1) ||
        !fits("4 * B * A (the work)", 4, B, A) || !check_floats("js", &js_b, B * D) ||
        !check_floats("ax", &ax_b, A) || !check_floats("ay", &ay_b, A) ||
        !check_floats("heading", &head_b, A) || !check_floats("out", &out_b, B * A)) {
        goto done;
    }
    if (!check_flags("moving", &mov_b, A)) {
        goto done;
    }
    const double *js = js_b.buf, *ax = ax_b.buf, *ay = ay_b.buf, *head = head_b.buf;
    const unsigned char *moving = mov_b.buf;
    double *out = out_b.buf;
    work = PyMem_Malloc((size_t)(3 * B * A + B + 1) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    double *ux = work, *uy = work + B * A, *heading = work + 2 * B * A, *dt = work + 3 * B * A;
    double longest = -INFINITY;
    for (Py_ssize_t b = 0; b < B; b++) {
        const double vp = js[b * D + fvp], psi = js[b * D + fpsi];
        dt[b] = horizon_of(vp, per_agent, horizon, distance, interval, fewest, most);
        longest = np_max(longest, dt[b]);
        for (Py_ssize_t a = 0; a < A; a++) {
            ux[b * A + a] = ax[a] * vp;
            uy[b * A + a] = ay[a] * vp;
            heading[b * A + a] = moving[a] ? head[a] : psi;
        }
    }
    /* Lookahead._sample_count. */
    Py_ssize_t T = 0;
    if (B > 0) {
        if (per_agent) {
            /* Converted only within Py_ssize_t's range (else the conversion is undefined,
             * a NaN or an infinity included); any other is no count of samples. */
            const double steps = rint(longest / interval);
            if (!(steps > -0x1p63 && steps < 0x1p63)) {
                char given[32]; /* PyErr_Format has no %g */
                PyOS_snprintf(given, sizeof given, "%g", steps);
                PyErr_Format(PyExc_ValueError,
                             "_norm_kernel: horizons give %s samples; expected 0 to %zd (the "
                             "times held)",
                             given, times_held);
                goto done;
            }
            T = (Py_ssize_t)steps;
        }
        else {
            T = times_held;
        }
        if (window > 0 && (double)T > window) {
            T = (Py_ssize_t)window;
        }
    }
    if (T < 0 || T > times_held) {
        PyErr_Format(PyExc_ValueError, "_norm_kernel: %zd samples; times holds %zd", T,
                     times_held);
        goto done;
    }
    Query q = {js, heading, ux, uy, t_b.buf, dt, out, B, A, K, T, D, ego, other,
               fpx, fpy, fovx, fovy, fda, fphi, fbon, fdg, side, horizon, per_agent,
               filter_slots};
    const long total = count_core(&q, &c);
    if (total < 0) {
        PyErr_NoMemory();
        goto done;
    }
    /* As Python scales the counts (count * charge), or zeros where none is in a set. */
    for (Py_ssize_t i = 0; i < B * A; i++) {
        out[i] = total ? out[i] * charge : 0.0;
    }
    result = PyLong_FromLong(total);
done:
    PyMem_Free(work);
    PyBuffer_Release(&js_b);
    PyBuffer_Release(&ax_b);
    PyBuffer_Release(&ay_b);
    PyBuffer_Release(&head_b);
    PyBuffer_Release(&mov_b);
    PyBuffer_Release(&t_b);
    PyBuffer_Release(&out_b);
    return result;
}

/* crowdnav_gym.geometry._band_times: when p + rate t enters and leaves [lo, hi]. */
static void band_times(double p, double rate, double lo, double hi, double rest,
                       double *enter, double *leave)
{
    const double inv = 1.0 / (rate + copysign(rest, rate));
    const double a = (lo - p) * inv, b = (hi - p) * inv;
    *enter = np_min(a, b);
    *leave = np_max(a, b);
}

/* crowdnav_gym.norms.straight_run_meets_sets for one neighbour. */
static int run_meets_sets(double dg, double vp, double px, double py, double ovx, double ovy,
                          double phi, double bon, double side, double rest, const Consts *c)
{
    const int far = (dg > c->goal_margin) & (bon > 0.5);
    const double run = np_max(dg - c->goal_margin, 0.0) / vp;
    const double wx = ovx - vp;
    const double dphi = np_remainder(phi + c->pi, c->two_pi) - c->pi;
    const double adphi = fabs(dphi);
    const int passing = adphi >= c->three_quarter_pi;
    int boxed = far & (passing | ((adphi <= c->quarter_pi) & (vp * vp >= ovx * ovx + ovy * ovy)));
    if (boxed) {
        const double pf = passing ? 1.0 : 0.0;
        const double x_lo = pf * 1.0, x_hi = 3.0 + pf * 1.0;
        const double y_lo = c->ovtk_lo + pf * (c->pass_lo - c->ovtk_lo);
        const double y_hi = c->ovtk_hi + pf * (c->pass_hi - c->ovtk_hi);
        double enter_x, leave_x, enter_y, leave_y;
        band_times(px, wx, x_lo, x_hi, rest, &enter_x, &leave_x);
        band_times(py, ovy, y_lo, y_hi, rest, &enter_y, &leave_y);
        const double enter = np_max(np_max(enter_x, enter_y), 0.0);
        boxed = enter <= np_min(np_min(leave_x, leave_y), run);
    }
    int crossing = far & (dphi >= c->cross_lo) & (dphi <= c->cross_hi) & (wx * ovy * side >= 0.0);
    if (crossing) {
        /* crowdnav_gym.geometry.min_distance_over_step over the run. */
        const double a = wx * wx + ovy * ovy, b = px * wx + py * ovy;
        const double t = np_min(np_max(-b / np_max(a, rest), 0.0), run);
        const double x = px + wx * t, y = py + ovy * t;
        crossing = sqrt(x * x + y * y) <= 2.0;
    }
    return boxed | crossing;
}

/*
 * free_runs_meet_sets(nxt, dist, clear, shape, fields, side, rest, consts) -> how many
 * free runs it struck off.
 *
 * The norm's part of agents.lookahead.Lookahead.free_run_values: a run still clear
 * (clear (N,) bool, updated in place) is not free where it may meet a real neighbour in
 * a penalty set while the agent is beyond the goal margin, tested only for neighbours
 * whose least centre distance to the run, dist (N, K), is within NORM_REACH. nxt (N, D)
 * joint states; shape = (N, K, D, ego_dim, other_dim); fields = the offsets of p~x, p~y,
 * v~x, v~y, phi~, b~on in a neighbour block and of d_g, v_pref in the ego block.
 */
static PyObject *free_runs_meet_sets(PyObject *self, PyObject *args)
{
    Py_buffer nxt_b, dist_b, clear_b;
    Py_ssize_t N, K, D, ego, other;
    Py_ssize_t fpx, fpy, fovx, fovy, fphi, fbon, fdg, fvp;
    double side, rest;
    Consts c;
    if (!PyArg_ParseTuple(args, "y*y*w*(nnnnn)(nnnnnnnn)dd(ddddddddddddd)", &nxt_b, &dist_b,
                          &clear_b, &N, &K, &D, &ego, &other, &fpx, &fpy, &fovx, &fovy, &fphi,
                          &fbon, &fdg, &fvp, &side, &rest, &c.pass_lo, &c.pass_hi, &c.ovtk_lo,
                          &c.ovtk_hi, &c.cross_lo, &c.cross_hi, &c.three_quarter_pi,
                          &c.quarter_pi, &c.pi, &c.two_pi, &c.goal_margin, &c.norm_reach, &c.rounding)) {
        return NULL;
    }
    PyObject *result = NULL;
    const Py_ssize_t fields[] = {fpx, fpy, fovx, fovy, fphi, fbon, fdg, fvp};
    /* Every offset below is within N * D or N * K (K <= D). */
    if (!at_least("N", N, 0) || !at_least("K", K, 1) || !width_is(D, K, ego, other) ||
        !offsets_within("fields", fields, 0, 6, other, "neighbour block (other_dim)") ||
        !offsets_within("fields", fields, 6, 8, ego, "ego block (ego_dim)") ||
        !fits("N * D", N, D, 1) || !check_floats("nxt", &nxt_b, N * D) ||
        !check_floats("dist", &dist_b, N * K)) {
        goto done;
    }
    if (!check_flags("clear", &clear_b, N)) {
        goto done;
    }
    const double *nxt = nxt_b.buf, *dist = dist_b.buf;
    unsigned char *clear = clear_b.buf;
    long struck = 0;
    for (Py_ssize_t i = 0; i < N; i++) {
        if (!clear[i]) {
            continue;
        }
        const double *row = nxt + i * D;
        const double dg = row[fdg], vp = row[fvp];
        if (!(dg > c.goal_margin)) {
            continue;
        }
        for (Py_ssize_t k = 0; k < K; k++) {
            const double *o = row + ego + k * other;
            /* Within NORM_REACH of the run, and not virtual (b~on <= 0.5). */
            if (!(dist[i * K + k] < c.norm_reach) || o[fbon] <= 0.5) {
                continue;
            }
            if (run_meets_sets(dg + 0.0, vp + 0.0, o[fpx], o[fpy], o[fovx], o[fovy], o[fphi],
                               o[fbon], side, rest, &c)) {
                clear[i] = 0;
                struck++;
                break;
            }
        }
    }
    result = PyLong_FromLong(struck);
done:
    PyBuffer_Release(&nxt_b);
    PyBuffer_Release(&dist_b);
    PyBuffer_Release(&clear_b);
    return result;
}

static PyMethodDef methods[] = {
    {"counts", counts, METH_VARARGS,
     "R_norm's sample counts per (state, action); see agents.lookahead."},
    {"penalties", penalties, METH_VARARGS,
     "R_norm of every candidate action of every joint state; see agents.lookahead."},
    {"free_runs_meet_sets", free_runs_meet_sets, METH_VARARGS,
     "Strike off the free runs that may meet a neighbour in a penalty set."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_norm_kernel",
    "The norm's tests of agents.lookahead, compiled (optional).", -1, methods,
};

PyMODINIT_FUNC PyInit__norm_kernel(void)
{
    return PyModule_Create(&module);
}
