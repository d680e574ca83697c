/*
 * The differential drive's stopping paths for the action mask, compiled: the same
 * arithmetic as the numpy path of crowdnav_gym.vehicle.DiffDriveVehicle.stopping_paths
 * (the controller _track, accelerate_all and the first-order body step, substep by
 * substep, then the closed-form braking of DiffDriveVehicle._braking), row by row
 * instead of array by array.
 *
 * Why compiled: the mask simulates a few dozen candidate actions for some forty substeps
 * each, and numpy's cost per operation on arrays that small (about 1-3 us, some thirty
 * operations a substep) is nearly all of the mask's time. The loops below do the same
 * IEEE operations in the same order on each element (built with -ffp-contract=off, so
 * no fused multiply-adds), with numpy's semantics where C's differ (np.remainder,
 * np.minimum / np.maximum, np.sign), and call the libm functions numpy's float64 loops
 * call (cos, sin, atan2, hypot); so every value is the numpy path's. The tests hold the
 * two paths to that. Where this module is not built, the numpy path runs instead.
 *
 * Only the Python C API is used (buffers of float64), so building needs no numpy
 * headers.
 */
#define PY_SSIZE_T_CLEAN
#define KERNEL_NAME "_vehicle_kernel"
#include "_numpy_semantics.h"

/* np.sign: +-1, 0 for +-0, NaN for NaN. */
static double np_sign(double a)
{
    return a > 0.0 ? 1.0 : (a < 0.0 ? -1.0 : (a == 0.0 ? 0.0 : a));
}

/* The vehicle's constants, derived from its limits and substep as the numpy path
 * derives them (see crowdnav_gym.vehicle._kernel_params). */
typedef struct {
    double h, dt, pi, two_pi;
    double alpha;      /* max_angular_accel */
    double quarter_hh; /* 0.25 * h * h */
    double half_h;     /* 0.5 * h */
    double bound;      /* the turn-rate bound of clip_command */
    double half_b;     /* wheel_base / 2 */
    double max_wheel_speed, max_speed;
    double step_w, step_v; /* the acceleration limits times h */
    double least_speed;    /* below this a velocity is the stop command */
} Params;

/*
 * hold(velocities, hold_steps, path, end, (A, K), (x, y, theta, v, omega), params)
 *     -> float
 *
 * velocities (A, 2) world velocities; hold_steps (A,) each row's substeps of steering
 * (whole numbers as floats); path (A, K + 1, 2) receives the positions, where the
 * vehicle is and after each of the K substeps (the most substeps of any row; rows past
 * their hold steer with the stop command meanwhile); end (5, A) receives x, y, theta,
 * v and omega after them. (x, y, theta, v, omega) is the vehicle's state, params as
 * Params. Returns the largest |v| at the end (0 for no rows).
 */
static PyObject *hold(PyObject *self, PyObject *args)
{
    Py_buffer vel_b, steps_b, path_b, end_b;
    Py_ssize_t A, K;
    double x0, y0, theta0, v0, omega0;
    Params p;
    if (!PyArg_ParseTuple(args, "y*y*w*w*(nn)(ddddd)(dddddddddddddd)", &vel_b, &steps_b,
                          &path_b, &end_b, &A, &K, &x0, &y0, &theta0, &v0, &omega0, &p.h,
                          &p.dt, &p.pi, &p.two_pi, &p.alpha, &p.quarter_hh, &p.half_h,
                          &p.bound, &p.half_b, &p.max_wheel_speed, &p.max_speed, &p.step_w,
                          &p.step_v, &p.least_speed)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (K == PY_SSIZE_T_MAX || !dims_fit(A, K + 1, 5) ||
        !check_floats("velocities", &vel_b, 2 * A) ||
        !check_floats("hold_steps", &steps_b, A) ||
        !check_floats("path", &path_b, A * (K + 1) * 2) || !check_floats("end", &end_b, 5 * A)) {
        if (!PyErr_Occurred()) {
            PyErr_SetString(PyExc_ValueError, "_vehicle_kernel: inconsistent shape");
        }
        goto done;
    }
    const double *vel = vel_b.buf, *steps = steps_b.buf;
    double *path = path_b.buf, *end = end_b.buf;
    double fastest = 0.0;
    for (Py_ssize_t a = 0; a < A; a++) {
        const double ux = vel[2 * a], uy = vel[2 * a + 1], hold_steps = steps[a];
        const double head = atan2(uy, ux);
        double speed = hypot(ux, uy);
        double on = (double)(speed >= p.least_speed);
        speed = speed * on;
        double x = x0, y = y0, theta = theta0, v = v0, omega = omega0;
        double *out = path + a * (K + 1) * 2;
        out[0] = x, out[1] = y;
        for (Py_ssize_t k = 0; k < K; k++) {
            /* Past its hold, a row brakes: the stop command, as for a zero velocity. */
            on = on * (double)((double)k < hold_steps);
            speed = speed * on;
            /* _track: the controller's command. */
            const double e = np_remainder(head - theta + p.pi, p.two_pi) - p.pi;
            const double abs_e = fabs(e);
            const double brake =
                p.alpha * (sqrt(p.quarter_hh + 2.0 * abs_e / p.alpha) - p.half_h);
            const double rate = np_min(np_min(abs_e / p.dt, brake), p.bound) * on;
            const double top = np_min(p.max_wheel_speed - rate * p.half_b, p.max_speed);
            const double v_cmd = np_min(np_max(cos(e), 0.0) * speed, top);
            const double w_cmd = copysign(rate, e);
            /* accelerate_all: toward the command, within the wheel diamond. */
            double w_new = omega + np_min(np_max(w_cmd - omega, -p.step_w), p.step_w);
            double v_new = v + np_min(np_max(v_cmd - v, -p.step_v), p.step_v);
            if (fabs(v_new) + fabs(w_new) * p.half_b > p.max_wheel_speed) {
                const double allowed = p.max_wheel_speed - fabs(w_new) * p.half_b;
                const double lowest = np_max(fabs(v) - p.step_v, 0.0);
                const double sign = v_new >= 0.0 ? 1.0 : -1.0;
                const int fits = allowed >= lowest;
                v_new = sign * (fits ? allowed : lowest);
                if (!fits) {
                    const double cap = (p.max_wheel_speed - lowest) / p.half_b;
                    w_new = np_min(np_max(w_new, -cap), cap);
                }
            }
            v = v_new, omega = w_new;
            /* The body moves along the heading at the start of the substep. */
            x = x + v * cos(theta) * p.h;
            y = y + v * sin(theta) * p.h;
            theta = theta + omega * p.h;
            out[2 * (k + 1)] = x, out[2 * (k + 1) + 1] = y;
        }
        end[a] = x, end[A + a] = y, end[2 * A + a] = theta, end[3 * A + a] = v;
        end[4 * A + a] = omega;
        fastest = np_max(fastest, fabs(v));
    }
    result = PyFloat_FromDouble(fastest);
done:
    PyBuffer_Release(&vel_b);
    PyBuffer_Release(&steps_b);
    PyBuffer_Release(&path_b);
    PyBuffer_Release(&end_b);
    return result;
}

/*
 * brake(end, paths, (A, S, first, KB), (h, step_v, step_w)) -> None
 *
 * end (5, A) the states hold() left; paths (A, S, 2) receives, at substeps first ..
 * first + KB - 1, the positions while braking from them under the command (0, 0): v and
 * omega move toward 0 by their acceleration steps (in closed form, as
 * DiffDriveVehicle._braking), the positions by running sums.
 */
static PyObject *brake(PyObject *self, PyObject *args)
{
    Py_buffer end_b, paths_b;
    Py_ssize_t A, S, first, KB;
    double h, sv, sw;
    if (!PyArg_ParseTuple(args, "y*w*(nnnn)(ddd)", &end_b, &paths_b, &A, &S, &first, &KB, &h,
                          &sv, &sw)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (!dims_fit(A, S, 5) || KB < 0 || first < 0 || KB > S || first > S - KB ||
        !check_floats("end", &end_b, 5 * A) ||
        !check_floats("paths", &paths_b, A * S * 2)) {
        if (!PyErr_Occurred()) {
            PyErr_SetString(PyExc_ValueError, "_vehicle_kernel: inconsistent shape");
        }
        goto done;
    }
    const double *end = end_b.buf;
    double *paths = paths_b.buf;
    for (Py_ssize_t a = 0; a < A; a++) {
        const double x = end[a], y = end[A + a], theta = end[2 * A + a];
        const double v = end[3 * A + a], omega = end[4 * A + a];
        const double sign_v = np_sign(v), abs_v = fabs(v);
        const double sign_w = np_sign(omega), abs_w = fabs(omega);
        double *out = paths + (a * S + first) * 2;
        /* np.cumsum's running sums: the first term as it is, then one addition each. */
        double turned = 0.0, dx = 0.0, dy = 0.0;
        for (Py_ssize_t j = 0; j < KB; j++) {
            const double k = (double)(j + 1);
            const double vk = sign_v * np_max(abs_v - k * sv, 0.0);
            const double wk = sign_w * np_max(abs_w - k * sw, 0.0);
            /* The heading at the start of the substep: theta + 0 for the first. */
            const double th = theta + (j == 0 ? 0.0 : turned);
            const double step_x = vk * cos(th) * h, step_y = vk * sin(th) * h;
            dx = j == 0 ? step_x : dx + step_x;
            dy = j == 0 ? step_y : dy + step_y;
            out[2 * j] = x + dx, out[2 * j + 1] = y + dy;
            turned = j == 0 ? wk * h : turned + wk * h;
        }
    }
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&end_b);
    PyBuffer_Release(&paths_b);
    return result;
}

/* The least distance from (px, py) to the edges numbered in which[:n], or a value
 * <= radius as soon as one is
 * that close (NaN included, as numpy's min and > count it): point_edge_distance's
 * arithmetic for each edge whose bounding box is nearer than the least so far. */
static double least_distance(double px, double py, const double *edges,
                             const Py_ssize_t *which, Py_ssize_t n, double radius)
{
    double best = INFINITY;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *edge = edges + 4 * which[i];
        const double ax = edge[0], ay = edge[1], bx = edge[2], by = edge[3];
        /* The distance to the edge's bounding box bounds the distance to the edge from
         * below (up to roundings of 1e-13 m at coordinates within the config's +-1000 m):
         * an edge whose box is farther than the least so far cannot lower it. */
        const double gx = px < fmin(ax, bx) ? fmin(ax, bx) - px : px - fmax(ax, bx);
        const double gy = py < fmin(ay, by) ? fmin(ay, by) - py : py - fmax(ay, by);
        if (gx > best + 1e-9 || gy > best + 1e-9) {
            continue;
        }
        const double ex = bx - ax, ey = by - ay;
        double t = ((px - ax) * ex + (py - ay) * ey) / np_max(ex * ex + ey * ey, 1e-12);
        t = np_min(np_max(t, 0.0), 1.0);
        const double d = hypot(ax + ex * t - px, ay + ey * t - py);
        if (!(d > radius)) {
            return d;
        }
        if (d < best) {
            best = d;
        }
    }
    return best;
}

/*
 * clear(paths, edges, out, (A, S, E), radius) -> None
 *
 * paths (A, S, 2) positions; edges (E, 4) rows x1, y1, x2, y2; out (A,) bytes receives
 * 1 where every point of the row is farther than radius from every edge, else 0: the
 * test of crowdnav_gym.raycast.paths_clear, with point_edge_distance's arithmetic.
 *
 * A row is given up at its first point that touches. After a point at distance d, the
 * points the path reaches within d - radius (less a margin for roundings) along itself
 * are clear without a test, the distance to the edges changing no faster than the path
 * goes; at the mask's few centimetres a substep, most points are passed so.
 */
static PyObject *clear(PyObject *self, PyObject *args)
{
    Py_buffer paths_b, edges_b, out_b;
    Py_ssize_t A, S, E;
    double radius;
    if (!PyArg_ParseTuple(args, "y*y*w*(nnn)d", &paths_b, &edges_b, &out_b, &A, &S, &E,
                          &radius)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (!dims_fit(A, S, 2) || !dims_fit(E, 4, 1)) {
        PyErr_SetString(PyExc_ValueError, "_vehicle_kernel: inconsistent shape");
        goto done;
    }
    if (!check_floats("paths", &paths_b, A * S * 2) || !check_floats("edges", &edges_b, E * 4)) {
        goto done;
    }
    if (out_b.len != A) {
        PyErr_Format(PyExc_ValueError, "_vehicle_kernel: out holds %zd bytes; expected %zd",
                     out_b.len, A);
        goto done;
    }
    const double *paths = paths_b.buf, *edges = edges_b.buf;
    unsigned char *out = out_b.buf;
    Py_ssize_t *which = PyMem_Malloc((size_t)(E > 0 ? E : 1) * sizeof(Py_ssize_t));
    if (which == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double grow = radius + 1e-9;
    for (Py_ssize_t a = 0; a < A; a++) {
        const double *row = paths + 2 * a * S;
        /* Only the edges meeting the row's bounding box, grown by the radius, can come
         * that close to one of its points. */
        double lox = INFINITY, loy = INFINITY, hix = -INFINITY, hiy = -INFINITY;
        for (Py_ssize_t k = 0; k < S; k++) {
            lox = fmin(lox, row[2 * k]);
            hix = fmax(hix, row[2 * k]);
            loy = fmin(loy, row[2 * k + 1]);
            hiy = fmax(hiy, row[2 * k + 1]);
        }
        Py_ssize_t n = 0;
        for (Py_ssize_t e = 0; e < E; e++) {
            const double *edge = edges + 4 * e;
            if (fmax(edge[0], edge[2]) >= lox - grow && fmin(edge[0], edge[2]) <= hix + grow &&
                fmax(edge[1], edge[3]) >= loy - grow && fmin(edge[1], edge[3]) <= hiy + grow) {
                which[n++] = e;
            }
        }
        int ok = 1;
        Py_ssize_t k = n ? 0 : S;
        while (k < S) {
            const double d = least_distance(row[2 * k], row[2 * k + 1], edges, which, n, radius);
            if (!(d > radius)) {
                ok = 0;
                break;
            }
            const double budget = d - radius - 1e-9;
            double travelled = 0.0;
            for (k++; k < S; k++) {
                travelled += hypot(row[2 * k] - row[2 * k - 2], row[2 * k + 1] - row[2 * k - 1]);
                if (!(travelled < budget)) {
                    break; /* this point needs its own test */
                }
            }
        }
        out[a] = (unsigned char)ok;
    }
    PyMem_Free(which);
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&paths_b);
    PyBuffer_Release(&edges_b);
    PyBuffer_Release(&out_b);
    return result;
}

static PyMethodDef methods[] = {
    {"clear", clear, METH_VARARGS,
     "Which paths keep a disc clear of every edge; see crowdnav_gym.raycast.paths_clear."},
    {"hold", hold, METH_VARARGS,
     "Positions while steering toward each velocity for its hold; see crowdnav_gym.vehicle."},
    {"brake", brake, METH_VARARGS,
     "Positions while braking to a halt from hold()'s end states; see crowdnav_gym.vehicle."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_vehicle_kernel",
    "The differential drive's stopping paths for the action mask, compiled (optional).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__vehicle_kernel(void)
{
    return PyModule_Create(&module);
}
