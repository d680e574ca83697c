/*
 * What the compiled kernels (agents/_norm_kernel.c, agents/_step_kernel.c) share:
 * numpy's element-wise semantics, so that they round and select as the numpy path does,
 * and the check of their buffers. Each defines KERNEL_NAME (its module's name, for
 * error messages) before including this file.
 */
#ifndef CROWDNAV_KERNEL_COMMON_H
#define CROWDNAV_KERNEL_COMMON_H

#include <Python.h>
#include <math.h>

/* Whether buffer ``buf`` holds n items of ``size`` bytes (of type ``kind``); a ValueError
 * naming it if not. */
static int check_len(const char *name, Py_buffer *buf, Py_ssize_t n, Py_ssize_t size,
                     const char *kind)
{
    if (buf->len != n * size) {
        PyErr_Format(PyExc_ValueError, KERNEL_NAME ": %s holds %zd bytes; expected %zd %s", name,
                     buf->len, n, kind);
        return 0;
    }
    return 1;
}

#define check_floats(name, buf, n) check_len(name, buf, n, (Py_ssize_t)sizeof(double), "float64")
#define check_flags(name, buf, n) check_len(name, buf, n, 1, "bool")

/* numpy's float remainder (np.remainder, the % of wrap_angle): the sign of the divisor,
 * +-0 for an exact multiple. */
static double np_remainder(double a, double b)
{
    double mod = fmod(a, b);
    if (!b) {
        return mod;
    }
    if (mod) {
        if ((b < 0) != (mod < 0)) {
            mod += b;
        }
    }
    else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* numpy's minimum and maximum: NaN wins. */
static double np_min(double a, double b)
{
    return (a < b || isnan(a)) ? a : b;
}

static double np_max(double a, double b)
{
    return (a > b || isnan(a)) ? a : b;
}

/* crowdnav_gym.geometry.wrap_angle: into [-pi, pi). */
static double np_wrap(double a, double pi, double two_pi)
{
    return np_remainder(a + pi, two_pi) - pi;
}

/* agents.lookahead.Lookahead.horizons for one agent of preferred speed vp: the horizon
 * itself, or (per_agent) the time to travel horizon_distance, in whole norm intervals
 * within [fewest, most]. */
static double horizon_of(double vp, int per_agent, double horizon, double horizon_distance,
                         double norm_interval, double fewest, double most)
{
    if (!per_agent) {
        return horizon;
    }
    double steps = rint(horizon_distance / (vp * norm_interval));
    steps = np_min(np_max(steps, fewest), most);
    return steps * norm_interval;
}

#endif
