/*
 * The lookahead's step and free runs for the query path, compiled: the same arithmetic
 * as the numpy path of agents.lookahead.Lookahead._step_numpy (next joint states, R_col
 * with arrival, near misses and contact over the horizon, discounts) and of
 * Lookahead.free_run_values (which next states are free runs, and what they are worth),
 * element by element instead of array by array.
 *
 * Why compiled: a query's step is a few hundred elements through some hundred numpy
 * operations, and numpy's cost per operation (about 1-3 us) is most of a query's time
 * beside the network. The loops below do the same IEEE operations in the same order on
 * each element (built with -ffp-contract=off, so no fused multiply-adds) and call the
 * same libm functions numpy's float64 loops call (atan2, cos, sin, hypot, pow), and the
 * choices numpy makes for a whole batch (which terms to compute at all) are made for the
 * whole batch here too; so every value is the numpy path's. The tests hold the two
 * paths to that. Where this module is not built, the numpy path runs instead.
 *
 * Only the Python C API is used (buffers of float64), so building needs no numpy
 * headers.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define KERNEL_NAME "_step_kernel"
#include "_kernel_common.h"

/* The lookahead's constants (agents.lookahead.Lookahead and the env's config). */
typedef struct {
    double horizon;          /* every agent's horizon, or the longest (per_agent) */
    double horizon_distance; /* per_agent: the distance each agent looks ahead (m) */
    double norm_interval, fewest_steps, most_steps;
    double max_speed, goal_tol, arrive_margin, comfort, penalty_interval;
    double reward_goal, reward_collision, gamma, rest, pi, two_pi;
} Params;

/* rewards.collision_reward with a float ``reached`` flag. */
static double collision_reward(double min_gap, double reached, double duration, int monotone,
                               const Params *p)
{
    const double share = duration / p->penalty_interval;
    const double collided = min_gap < 0.0, close = min_gap < p->comfort;
    double gap = np_min(np_max(min_gap, 0.0), p->comfort);
    if (monotone) {
        gap = p->comfort - gap;
    }
    double r = close * (-0.1 - gap / 2.0) * share;
    r = r + reached * (p->reward_goal - r);
    return r + collided * (p->reward_collision - r);
}

/*
 * step(js, ax, ay, heading, moving, nxt, reward, discount, terminal, shape, ego_fields,
 *      nb_fields, flags, params) -> None
 *
 * js (B, D) joint states; ax, ay, heading (A,) the unit actions and their headings,
 * moving (A,) bool; nxt (B, A, D), reward, discount (B, A) and terminal (B, A) bool
 * receive Lookahead.step's results without R_norm. shape = (B, A, K, D, ego_dim,
 * other_dim); ego_fields = the offsets of d_g, v_pref, v_x, v_y, psi, r; nb_fields = of
 * p~x, p~y, v~x, v~y, r~, d~a, phi~, b~on; flags = (per_agent, long, monotone); params
 * as Params.
 */
static PyObject *step(PyObject *self, PyObject *args)
{
    Py_buffer js_b, ax_b, ay_b, head_b, mov_b, nxt_b, rew_b, disc_b, term_b;
    Py_ssize_t B, A, K, D, ego, other;
    Py_ssize_t fdg, fvp, fvx, fvy, fpsi, fr, fpx, fpy, fovx, fovy, for_, fda, fphi, fbon;
    int per_agent, is_long, monotone;
    Params p;
    if (!PyArg_ParseTuple(args,
                          "y*y*y*y*y*w*w*w*w*(nnnnnn)(nnnnnn)(nnnnnnnn)(ppp)"
                          "(dddddddddddddddd)",
                          &js_b, &ax_b, &ay_b, &head_b, &mov_b, &nxt_b, &rew_b, &disc_b,
                          &term_b, &B, &A, &K, &D, &ego, &other, &fdg, &fvp, &fvx, &fvy, &fpsi,
                          &fr, &fpx, &fpy, &fovx, &fovy, &for_, &fda, &fphi, &fbon, &per_agent,
                          &is_long, &monotone, &p.horizon, &p.horizon_distance,
                          &p.norm_interval, &p.fewest_steps, &p.most_steps, &p.max_speed,
                          &p.goal_tol, &p.arrive_margin, &p.comfort, &p.penalty_interval,
                          &p.reward_goal, &p.reward_collision, &p.gamma, &p.rest, &p.pi,
                          &p.two_pi)) {
        return NULL;
    }
    PyObject *result = NULL;
    double *work = NULL;
    const Py_ssize_t ego_fields[] = {fdg, fvp, fvx, fvy, fpsi, fr};
    const Py_ssize_t nb_fields[] = {fpx, fpy, fovx, fovy, for_, fda, fphi, fbon};
    /* Every offset below is within B * A * D, and the work holds 4 B A + B + 1 float64:
     * at most 5 B A + 1, or B + 1 (within B * D) where A = 0. */
    if (!at_least("B", B, 0) || !at_least("A", A, 0) || !at_least("K", K, 1) ||
        !width_is(D, K, ego, other) || !offsets_within("ego_fields", ego_fields, 0, 6, ego,
                                                       "ego block (ego_dim)") ||
        !offsets_within("nb_fields", nb_fields, 0, 8, other, "neighbour block (other_dim)") ||
        !fits("A", A, 1, 1) || !fits("B * D", B, D, 1) || !fits("B * A * D", B, A, D) ||
        !fits("5 * B * A (the work)", 5, B, A) || !check_floats("js", &js_b, B * D) ||
        !check_floats("ax", &ax_b, A) || !check_floats("ay", &ay_b, A) ||
        !check_floats("heading", &head_b, A) || !check_flags("moving", &mov_b, A) ||
        !check_floats("nxt", &nxt_b, B * A * D) || !check_floats("reward", &rew_b, B * A) ||
        !check_floats("discount", &disc_b, B * A) ||
        !check_flags("terminal", &term_b, B * A)) {
        goto done;
    }
    const double *js = js_b.buf, *ax = ax_b.buf, *ay = ay_b.buf, *heading = head_b.buf;
    const unsigned char *moving = mov_b.buf;
    double *nxt = nxt_b.buf, *reward = rew_b.buf, *discount = disc_b.buf;
    unsigned char *terminal = term_b.buf;
    /* Per (state, action): the least gap, the time its gaps count until, the fraction of
     * the step at which it enters the goal tolerance and whether it arrives. */
    work = PyMem_Malloc((size_t)(4 * B * A + B + 1) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    double *min_gap = work, *until = work + B * A, *entry = work + 2 * B * A;
    double *arrives = work + 3 * B * A, *dts = work + 4 * B * A;
#define ROW(b) (js + (b) * D)
#define OLD(b, k, f) js[(b) * D + ego + (k) * other + (f)]
    /* What numpy decides for the whole batch: whether every slot is real (then masking
     * out virtual ones is skipped), and whether any agent is near enough its goal for
     * some action to arrive (Lookahead._arrival). */
    int every = 1, may_arrive = 0;
    for (Py_ssize_t b = 0; b < B; b++) {
        const double vp = ROW(b)[fvp], dg = ROW(b)[fdg];
        dts[b] = horizon_of(vp, per_agent, p.horizon, p.horizon_distance, p.norm_interval,
                            p.fewest_steps, p.most_steps);
        if (!(dg - vp * (p.max_speed * dts[b]) > p.arrive_margin)) {
            may_arrive = 1;
        }
        for (Py_ssize_t k = 0; k < K; k++) {
            every &= OLD(b, k, fbon) > 0.5;
        }
    }
    int any_close = 0, any_reached = 0, any_collided = 0, all_moving = 1;
    for (Py_ssize_t b = 0; b < B; b++) {
        const double *row = ROW(b);
        const double vp = row[fvp], dg = row[fdg], r = row[fr], psi = row[fpsi], dt = dts[b];
        for (Py_ssize_t a = 0; a < A; a++) {
            const Py_ssize_t i = b * A + a;
            double *out = nxt + i * D;
            const double ux = ax[a] * vp, uy = ay[a] * vp;
            const double qx = ux * dt, qy = uy * dt;
            const double gx = dg - qx;
            const double theta = atan2(-qy, gx); /* the new goal frame's angle */
            const double c = cos(theta), s = sin(theta);
            out[fdg] = hypot(gx, qy);
            out[fvp] = vp;
            out[fr] = r;
            out[fvx] = c * ux + s * uy;
            out[fvy] = c * uy - s * ux;
            out[fpsi] = np_wrap((moving[a] ? heading[a] : psi) - theta, p.pi, p.two_pi);
            /* Arrival as the world judges it, and where the tolerance disc is entered. */
            double arrive = 0.0, frac = 0.0;
            if (may_arrive) {
                const double dd = qx * qx + qy * qy;
                const double seg = np_min(
                    np_max(((dg - 0.0) * qx + 0.0 * qy) / np_max(dd, 1e-18), 0.0), 1.0);
                arrive = hypot(qx * seg - dg, qy * seg) <= p.goal_tol;
                const double rx = dg - 0.0, dd2 = np_max(qx * qx + qy * qy, 1e-18);
                const double along = rx * qx + 0.0 * qy;
                const double disc = np_max(
                    along * along - dd2 * ((rx * rx + 0.0) - p.goal_tol * p.goal_tol), 0.0);
                frac = np_min(np_max((along - sqrt(disc)) / dd2, 0.0), 1.0);
            }
            const double till = (is_long && arrive) ? frac * dt : dt;
            double least = 0.0;
            for (Py_ssize_t k = 0; k < K; k++) {
                const double px = OLD(b, k, fpx), py = OLD(b, k, fpy);
                const double ovx = OLD(b, k, fovx), ovy = OLD(b, k, fovy);
                const double rx = (px + ovx * dt) - qx, ry = (py + ovy * dt) - qy;
                double *o = out + ego + k * other;
                o[fpx] = c * rx + s * ry;
                o[fpy] = c * ry - s * rx;
                o[fovx] = c * ovx + s * ovy;
                o[fovy] = c * ovy - s * ovx;
                o[for_] = OLD(b, k, for_);
                o[fbon] = OLD(b, k, fbon);
                o[fda] = hypot(rx, ry);
                o[fphi] = np_wrap(OLD(b, k, fphi) - theta, p.pi, p.two_pi);
                /* geometry.min_distance_over_step until `till`. */
                const double wx = ovx - ux, wy = ovy - uy;
                const double ma = wx * wx + wy * wy, mb = px * wx + py * wy;
                all_moving &= ma > p.rest;
                const double t = np_min(np_max(-mb / np_max(ma, p.rest), 0.0), till);
                const double x = px + wx * t, y = py + wy * t;
                const double reach = OLD(b, k, for_) + r;
                const double mask = (every || OLD(b, k, fbon) > 0.5) ? reach : -INFINITY;
                const double gap = sqrt(x * x + y * y) - mask;
                least = k == 0 ? gap : np_min(least, gap);
            }
            min_gap[i] = least;
            until[i] = till;
            entry[i] = frac;
            const int collided = least < 0.0;
            arrives[i] = arrive && !collided;
            any_close |= least < p.comfort;
            any_reached |= arrives[i] != 0.0;
            any_collided |= collided;
            terminal[i] = arrives[i] != 0.0 || collided;
        }
    }
    for (Py_ssize_t b = 0; b < B; b++) {
        const double *row = ROW(b);
        const double vp = row[fvp], r = row[fr], dt = dts[b];
        for (Py_ssize_t a = 0; a < A; a++) {
            const Py_ssize_t i = b * A + a;
            const double ux = ax[a] * vp, uy = ay[a] * vp, till = until[i];
            const int collided = min_gap[i] < 0.0;
            double close_for = dt, contact = 0.0;
            for (Py_ssize_t k = 0; k < K; k++) {
                const int want_near = is_long && any_close;
                const int want_contact = want_near && any_collided;
                if (!want_near) {
                    break;
                }
                const double px = OLD(b, k, fpx), py = OLD(b, k, fpy);
                const double wx = OLD(b, k, fovx) - ux, wy = OLD(b, k, fovy) - uy;
                const double ma = wx * wx + wy * wy, mb = px * wx + py * wy;
                const double p2 = px * px + py * py, b2 = mb * mb;
                const double reach = OLD(b, k, for_) + r;
                const int real = every || OLD(b, k, fbon) > 0.5;
                /* geometry.time_within the comfort distance, until `till`. */
                const double rc = reach + p.comfort;
                const double cc = p2 - rc * rc, disc = b2 - ma * cc;
                const double half = sqrt(np_max(disc, 0.0));
                const double q = -(mb + copysign(half, mb));
                const double r1 = q / np_max(ma, p.rest), r2 = cc / (q + copysign(p.rest, q));
                const double enter = np_min(np_max(np_min(r1, r2), 0.0), till);
                const double leave = np_min(np_max(np_max(r1, r2), 0.0), till);
                const int mov = ma > p.rest;
                double within = (leave - enter) * (double)(mov && disc > 0.0);
                if (!all_moving) {
                    within = within + till * (double)(!mov && cc < 0.0);
                }
                within = real ? within : 0.0;
                close_for = k == 0 ? within : np_max(close_for, within);
                if (want_contact) {
                    /* geometry.time_to_contact, until `till`. */
                    const double c0 = p2 - reach * reach, d0 = b2 - ma * c0;
                    const double root = c0 / np_max(-mb + sqrt(np_max(d0, 0.0)), p.rest);
                    const int hit = (d0 >= 0.0) & (mb < 0.0) & (root <= till);
                    const double never = till + 1.0;
                    double t = root * (double)hit + never * (double)!hit;
                    t = t * (double)(c0 > 0.0);
                    t = real ? t : dt + 1.0;
                    contact = k == 0 ? t : np_min(contact, t);
                }
            }
            double rew;
            if (is_long) {
                rew = any_close ? collision_reward(min_gap[i], 0.0, close_for, monotone, &p) : 0.0;
                if (any_reached) {
                    rew = rew + arrives[i] * (p.reward_goal * pow(p.gamma, entry[i] * dt * vp));
                }
            }
            else if (any_close || any_reached) {
                rew = collision_reward(min_gap[i], arrives[i], close_for, monotone, &p);
            }
            else {
                rew = 0.0;
            }
            if (is_long && any_close && any_collided) {
                rew = rew * (1.0 + (double)collided * (pow(p.gamma, contact * vp) - 1.0));
            }
            reward[i] = rew;
            discount[i] = pow(p.gamma, dt * vp);
        }
    }
#undef ROW
#undef OLD
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyMem_Free(work);
    PyBuffer_Release(&js_b);
    PyBuffer_Release(&ax_b);
    PyBuffer_Release(&ay_b);
    PyBuffer_Release(&head_b);
    PyBuffer_Release(&mov_b);
    PyBuffer_Release(&nxt_b);
    PyBuffer_Release(&rew_b);
    PyBuffer_Release(&disc_b);
    PyBuffer_Release(&term_b);
    return result;
}

/*
 * free_runs(nxt, clear, values, dist, shape, fields, params) -> whether any run starts
 * clear (else ``dist`` is not written).
 *
 * nxt (N, D) joint states; clear (N,) bool receives whether each straight run to the
 * goal keeps the clearance from every real neighbour (Lookahead.free_run_values before
 * the norm's test), values (N,) the run's value (Lookahead.value_bound) and dist (N, K)
 * each neighbour's least centre distance to the run. shape = (N, K, D, ego_dim,
 * other_dim); fields = the offsets of d_g, v_pref, r in the ego block and of p~x, p~y,
 * v~x, v~y, r~, d~a, b~on in a neighbour block; params = (goal tolerance, clearance,
 * gamma).
 */
static PyObject *free_runs(PyObject *self, PyObject *args)
{
    Py_buffer nxt_b, clear_b, val_b, dist_b;
    Py_ssize_t N, K, D, ego, other;
    Py_ssize_t fdg, fvp, fr, fpx, fpy, fovx, fovy, for_, fda, fbon;
    double tol, clearance, gamma;
    if (!PyArg_ParseTuple(args, "y*w*w*w*(nnnnn)(nnnnnnnnnn)(ddd)", &nxt_b, &clear_b, &val_b,
                          &dist_b, &N, &K, &D, &ego, &other, &fdg, &fvp, &fr, &fpx, &fpy,
                          &fovx, &fovy, &for_, &fda, &fbon, &tol, &clearance, &gamma)) {
        return NULL;
    }
    PyObject *result = NULL;
    const Py_ssize_t fields[] = {fdg, fvp, fr, fpx, fpy, fovx, fovy, for_, fda, fbon};
    /* Every offset below is within N * D or N * K (K <= D). */
    if (!at_least("N", N, 0) || !at_least("K", K, 1) || !width_is(D, K, ego, other) ||
        !offsets_within("fields", fields, 0, 3, ego, "ego block (ego_dim)") ||
        !offsets_within("fields", fields, 3, 10, other, "neighbour block (other_dim)") ||
        !fits("N * D", N, D, 1) || !check_floats("nxt", &nxt_b, N * D) ||
        !check_flags("clear", &clear_b, N) || !check_floats("values", &val_b, N) ||
        !check_floats("dist", &dist_b, N * K)) {
        goto done;
    }
    const double *nxt = nxt_b.buf;
    unsigned char *clear = clear_b.buf;
    double *values = val_b.buf, *dist = dist_b.buf;
    /* Whether each run starts clear; numpy stops here when none does. */
    int any_start = 0;
    for (Py_ssize_t i = 0; i < N; i++) {
        const double *row = nxt + i * D;
        values[i] = pow(gamma, np_max(row[fdg] - tol, 0.0));
        int starts = 1;
        for (Py_ssize_t k = 0; k < K; k++) {
            const double *o = row + ego + k * other;
            const double reach = (clearance + o[for_]) + row[fr];
            starts &= (o[fda] >= reach) | (o[fbon] <= 0.5);
        }
        clear[i] = (unsigned char)starts;
        any_start |= starts;
    }
    if (any_start) {
        for (Py_ssize_t i = 0; i < N; i++) {
            const double *row = nxt + i * D;
            const double vp = row[fvp], run = np_max(row[fdg] - tol, 0.0);
            int all = 1;
            for (Py_ssize_t k = 0; k < K; k++) {
                const double *o = row + ego + k * other;
                const double px = o[fpx], py = o[fpy], wx = o[fovx] - vp, wy = o[fovy];
                double t = np_max(-(px * wx + py * wy) / np_max(wx * wx + wy * wy, 1e-18), 0.0);
                t = np_min(t, run / vp);
                const double x = px + wx * t, y = py + wy * t;
                const double d = sqrt(x * x + y * y);
                dist[i * K + k] = d;
                all &= (d >= (clearance + o[for_]) + row[fr]) | (o[fbon] <= 0.5);
            }
            clear[i] = (unsigned char)all;
        }
    }
    result = PyBool_FromLong(any_start);
done:
    PyBuffer_Release(&nxt_b);
    PyBuffer_Release(&clear_b);
    PyBuffer_Release(&val_b);
    PyBuffer_Release(&dist_b);
    return result;
}

/*
 * smoothness_cost(js, heading, moves, speed, out, shape, fields, params) -> None
 *
 * agents.value_policy.ValuePolicy.smoothness_cost: out (B, A) receives each candidate's
 * turning plus speed-change cost from joint states js (B, D); heading, moves, speed (A,)
 * are each unit action's heading, 1.0 where it moves (else 0.0) and its speed in units of
 * v_pref. shape = (B, A, D); fields = the offsets of v_x, v_y, psi, v_pref, d_g; params
 * = (turn_cost, speed_cost, free turn, free speed change, value rate per metre, gamma,
 * pi, 2 pi).
 */
static PyObject *smoothness_cost(PyObject *self, PyObject *args)
{
    Py_buffer js_b, head_b, mov_b, speed_b, out_b;
    Py_ssize_t B, A, D, fvx, fvy, fpsi, fvp, fdg;
    double turn_cost, speed_cost, free_turn, free_speed, rate, gamma, pi, two_pi;
    if (!PyArg_ParseTuple(args, "y*y*y*y*w*(nnn)(nnnnn)(dddddddd)", &js_b, &head_b, &mov_b,
                          &speed_b, &out_b, &B, &A, &D, &fvx, &fvy, &fpsi, &fvp, &fdg,
                          &turn_cost, &speed_cost, &free_turn, &free_speed, &rate, &gamma, &pi,
                          &two_pi)) {
        return NULL;
    }
    PyObject *result = NULL;
    const Py_ssize_t fields[] = {fvx, fvy, fpsi, fvp, fdg};
    if (!at_least("B", B, 0) || !at_least("A", A, 0) || !at_least("D", D, 1) ||
        !offsets_within("fields", fields, 0, 5, D, "joint state (D)") ||
        !fits("B * D", B, D, 1) || !fits("B * A", B, A, 1) || !fits("A", A, 1, 1) ||
        !check_floats("js", &js_b, B * D) ||
        !check_floats("heading", &head_b, A) || !check_floats("moves", &mov_b, A) ||
        !check_floats("speed", &speed_b, A) || !check_floats("out", &out_b, B * A)) {
        goto done;
    }
    const double *js = js_b.buf, *heading = head_b.buf, *moves = mov_b.buf;
    const double *speed = speed_b.buf;
    double *out = out_b.buf;
    for (Py_ssize_t b = 0; b < B; b++) {
        const double *row = js + b * D;
        const double now = hypot(row[fvx], row[fvy]);
        const double per_second = rate * row[fvp] * pow(gamma, row[fdg]);
        const double ratio = now / row[fvp], moving_now = now > 1e-3;
        for (Py_ssize_t a = 0; a < A; a++) {
            double seconds = 0.0;
            if (turn_cost != 0.0) {
                const double turn = fabs(np_wrap(heading[a] - row[fpsi], pi, two_pi));
                seconds = turn_cost * ((np_max(turn, free_turn) - free_turn) * moves[a] *
                                       moving_now);
            }
            if (speed_cost != 0.0) {
                const double change = fabs(speed[a] - ratio) - free_speed;
                seconds = seconds + speed_cost * (np_max(change, 1e-9) - 1e-9);
            }
            out[b * A + a] = seconds * per_second;
        }
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyBuffer_Release(&js_b);
    PyBuffer_Release(&head_b);
    PyBuffer_Release(&mov_b);
    PyBuffer_Release(&speed_b);
    PyBuffer_Release(&out_b);
    return result;
}

/*
 * asked(nxt, terminal, clear, rows, index, shape) -> how many states go to the network.
 *
 * The next states (N, D) of Lookahead.action_values that are neither terminal nor free
 * runs, in order, cast to float32 into rows (N, D) float32, and their flat indices into
 * index (N,) int64. shape = (N, D).
 */
static PyObject *asked(PyObject *self, PyObject *args)
{
    Py_buffer nxt_b, term_b, clear_b, rows_b, idx_b;
    Py_ssize_t N, D;
    if (!PyArg_ParseTuple(args, "y*y*y*w*w*(nn)", &nxt_b, &term_b, &clear_b, &rows_b, &idx_b, &N,
                          &D)) {
        return NULL;
    }
    PyObject *result = NULL;
    /* N * D float64 fitting, N * D float32 and N int64 do too. */
    if (!at_least("N", N, 0) || !at_least("D", D, 1) || !fits("N * D", N, D, 1) ||
        !check_floats("nxt", &nxt_b, N * D) ||
        !check_flags("terminal", &term_b, N) || !check_flags("clear", &clear_b, N) ||
        !check_len("rows", &rows_b, N * D, sizeof(float), "float32") ||
        !check_len("index", &idx_b, N, sizeof(long long), "int64")) {
        goto done;
    }
    const double *nxt = nxt_b.buf;
    const unsigned char *terminal = term_b.buf, *clear = clear_b.buf;
    float *rows = rows_b.buf;
    long long *index = idx_b.buf;
    Py_ssize_t m = 0;
    for (Py_ssize_t i = 0; i < N; i++) {
        if (terminal[i] || clear[i]) {
            continue;
        }
        for (Py_ssize_t j = 0; j < D; j++) {
            rows[m * D + j] = (float)nxt[i * D + j];
        }
        index[m++] = (long long)i;
    }
    result = PyLong_FromSsize_t(m);
done:
    PyBuffer_Release(&nxt_b);
    PyBuffer_Release(&term_b);
    PyBuffer_Release(&clear_b);
    PyBuffer_Release(&rows_b);
    PyBuffer_Release(&idx_b);
    return result;
}

/*
 * scores(reward, discount, terminal, bound, index, estimates, q, n) -> None
 *
 * Lookahead.action_values' reward + (not terminal) discount V(s_next) into q (N,): V the
 * free-run value bound (N,), and for the n states of index (n,) int64 the network's
 * estimates (n,) float64 (its float32 values, exactly), capped at that bound.
 */
static PyObject *scores(PyObject *self, PyObject *args)
{
    Py_buffer rew_b, disc_b, term_b, bound_b, idx_b, est_b, q_b;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*w*n", &rew_b, &disc_b, &term_b, &bound_b, &idx_b,
                          &est_b, &q_b, &n)) {
        return NULL;
    }
    PyObject *result = NULL;
    /* N from reward's length (a whole number of float64), and 0 <= n <= N: no size below
     * can wrap. */
    const Py_ssize_t N = rew_b.len / (Py_ssize_t)sizeof(double);
    if (!check_floats("reward", &rew_b, N)) {
        goto done;
    }
    if (n < 0 || n > N) {
        PyErr_Format(PyExc_ValueError,
                     "_step_kernel: n = %zd; expected 0 <= n <= %zd (the states of reward)", n,
                     N);
        goto done;
    }
    if (!check_floats("discount", &disc_b, N) || !check_flags("terminal", &term_b, N) ||
        !check_floats("bound", &bound_b, N) ||
        idx_b.len < n * (Py_ssize_t)sizeof(long long) ||
        !check_floats("estimates", &est_b, n) ||
        !check_floats("q", &q_b, N)) {
        if (!PyErr_Occurred()) {
            PyErr_SetString(PyExc_ValueError, "_step_kernel: index holds fewer than n states");
        }
        goto done;
    }
    const double *reward = rew_b.buf, *discount = disc_b.buf, *bound = bound_b.buf;
    const unsigned char *terminal = term_b.buf;
    const long long *index = idx_b.buf;
    const double *est = est_b.buf;
    double *q = q_b.buf;
    for (Py_ssize_t i = 0; i < N; i++) {
        q[i] = bound[i];
    }
    for (Py_ssize_t j = 0; j < n; j++) {
        const long long i = index[j];
        if (i < 0 || i >= N) {
            PyErr_SetString(PyExc_ValueError, "_step_kernel: index out of range");
            goto done;
        }
        q[i] = np_min(est[j], bound[i]);
    }
    for (Py_ssize_t i = 0; i < N; i++) {
        q[i] = reward[i] + ((double)!terminal[i] * discount[i]) * q[i];
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyBuffer_Release(&rew_b);
    PyBuffer_Release(&disc_b);
    PyBuffer_Release(&term_b);
    PyBuffer_Release(&bound_b);
    PyBuffer_Release(&idx_b);
    PyBuffer_Release(&est_b);
    PyBuffer_Release(&q_b);
    return result;
}

/*
 * scan(q, stand, best, shape) -> (standing may win somewhere, some row has tied bests)
 *
 * The greedy choice's look at its scores q (B, A): each row's argmax into best (B,)
 * int64 (numpy's: the first largest, or the first NaN); whether standing (action
 * ``stand``, -1 for none) scores the row's best or the best is at most 0 in some row
 * (ValuePolicy._rescore_standing's test), and whether some row's best is shared
 * (ValuePolicy._break_ties' test). shape = (B, A).
 */
static PyObject *scan(PyObject *self, PyObject *args)
{
    Py_buffer q_b, best_b;
    Py_ssize_t stand, B, A;
    if (!PyArg_ParseTuple(args, "y*nw*(nn)", &q_b, &stand, &best_b, &B, &A)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (!at_least("B", B, 0) || !at_least("A", A, 1) || !fits("B * A", B, A, 1)) {
        goto done;
    }
    if (stand < -1 || stand >= A) {
        PyErr_Format(PyExc_ValueError,
                     "_step_kernel: stand is not an action: %zd; expected 0 <= stand < A = %zd, "
                     "or -1 for none",
                     stand, A);
        goto done;
    }
    if (!check_floats("q", &q_b, B * A) ||
        !check_len("best", &best_b, B, sizeof(long long), "int64")) {
        goto done;
    }
    const double *q = q_b.buf;
    long long *best = best_b.buf;
    int may_win = 0, tied = 0;
    for (Py_ssize_t b = 0; b < B; b++) {
        const double *row = q + b * A;
        Py_ssize_t arg = 0;
        double top = row[0];
        for (Py_ssize_t a = 1; a < A && !isnan(top); a++) {
            if (row[a] > top || isnan(row[a])) {
                top = row[a], arg = a;
            }
        }
        best[b] = arg;
        Py_ssize_t shared = 0;
        for (Py_ssize_t a = 0; a < A; a++) {
            shared += row[a] == top;
        }
        tied |= shared > 1;
        if (stand >= 0) {
            may_win |= (row[stand] == top) | (top <= 0.0);
        }
    }
    result = Py_BuildValue("(OO)", may_win ? Py_True : Py_False, tied ? Py_True : Py_False);
done:
    PyBuffer_Release(&q_b);
    PyBuffer_Release(&best_b);
    return result;
}

static PyMethodDef methods[] = {
    {"scan", scan, METH_VARARGS,
     "Each row's best action, and whether standing may win or bests are tied."},
    {"asked", asked, METH_VARARGS,
     "The next states the network must value, as float32 rows; see agents.lookahead."},
    {"scores", scores, METH_VARARGS,
     "Each action's reward plus its discounted next-state value; see agents.lookahead."},
    {"smoothness_cost", smoothness_cost, METH_VARARGS,
     "Each candidate's turning and speed-change cost; see agents.value_policy."},
    {"step", step, METH_VARARGS,
     "Next joint states, R_col, discounts and terminal flags; see agents.lookahead."},
    {"free_runs", free_runs, METH_VARARGS,
     "Which straight runs to the goal are clear, their values and the gaps to them."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_step_kernel",
    "The lookahead's step and free runs, compiled (optional).", -1, methods,
};

PyMODINIT_FUNC PyInit__step_kernel(void)
{
    return PyModule_Create(&module);
}
