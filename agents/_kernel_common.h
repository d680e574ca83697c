/*
 * What the compiled kernels of agents (agents/_norm_kernel.c, agents/_step_kernel.c)
 * share: numpy's element-wise semantics and the check of their buffers, from the
 * crowdnav_gym header below (the lower layer, whose vehicle kernel uses them too), the
 * checks of a call's dimensions, and the lookahead's horizon. Each defines KERNEL_NAME (its module's name, for error
 * messages) before including this file.
 */
#ifndef CROWDNAV_KERNEL_COMMON_H
#define CROWDNAV_KERNEL_COMMON_H

#include <Python.h>
#include <math.h>

#include "../crowdnav_gym/_numpy_semantics.h"

/*
 * The checks of a call's dimensions, made before any buffer size or offset is computed
 * from them (a direct call with huge, negative or inconsistent ones could otherwise wrap
 * a size, pass the buffers' checks and read or write out of bounds); each refuses with a
 * ValueError naming what it refuses.
 */

/* Whether shape's dimension ``name`` is at least ``least``. */
static int at_least(const char *name, Py_ssize_t value, Py_ssize_t least)
{
    if (value < least) {
        PyErr_Format(PyExc_ValueError, KERNEL_NAME ": shape's %s must be >= %zd; got %zd", name,
                     least, value);
        return 0;
    }
    return 1;
}

/* Whether a * b * c float64 (non-negative dimensions, their product named by ``product``)
 * fit in a buffer: dims_fit, so that the products below cannot wrap. */
static int fits(const char *product, Py_ssize_t a, Py_ssize_t b, Py_ssize_t c)
{
    if (!dims_fit(a, b, c)) {
        PyErr_Format(PyExc_ValueError,
                     KERNEL_NAME ": shape too large: %s float64 must fit in %zd bytes", product,
                     PY_SSIZE_T_MAX);
        return 0;
    }
    return 1;
}

/* Whether a joint state's D is ego_dim + K * other_dim, with ego_dim, other_dim >= 0
 * (and K >= 1), the sum formed only where it cannot wrap. */
static int width_is(Py_ssize_t D, Py_ssize_t K, Py_ssize_t ego, Py_ssize_t other)
{
    if (!at_least("ego_dim", ego, 0) || !at_least("other_dim", other, 0)) {
        return 0;
    }
    if (other > 0 && K > (PY_SSIZE_T_MAX - ego) / other) {
        PyErr_Format(PyExc_ValueError,
                     KERNEL_NAME ": inconsistent shape: D = %zd; ego_dim + K * other_dim "
                                 "(%zd + %zd * %zd) overflows Py_ssize_t",
                     D, ego, K, other);
        return 0;
    }
    if (D != ego + K * other) {
        PyErr_Format(PyExc_ValueError,
                     KERNEL_NAME ": inconsistent shape: D = %zd; expected ego_dim + K * "
                                 "other_dim = %zd",
                     D, ego + K * other);
        return 0;
    }
    return 1;
}

/* Whether the offsets fields[first .. last) of argument ``name`` all index a block of
 * ``width`` (``block`` names it). */
static int offsets_within(const char *name, const Py_ssize_t *fields, int first, int last,
                          Py_ssize_t width, const char *block)
{
    for (int i = first; i < last; i++) {
        if (fields[i] < 0 || fields[i] >= width) {
            PyErr_Format(PyExc_ValueError,
                         KERNEL_NAME ": %s[%d] = %zd is not an offset in the %s (0 <= offset "
                                     "< %zd)",
                         name, i, fields[i], block, width);
            return 0;
        }
    }
    return 1;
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
