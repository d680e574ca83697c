/*
 * numpy's element-wise semantics in C, for the compiled kernels of both packages
 * (crowdnav_gym/_vehicle_kernel.c; agents/_norm_kernel.c and agents/_step_kernel.c
 * through agents/_kernel_common.h), so that they round and select as their numpy paths
 * do, and the check of their buffers. A kernel defines KERNEL_NAME (its module's name,
 * for error messages) before including this file.
 */
#ifndef CROWDNAV_NUMPY_SEMANTICS_H
#define CROWDNAV_NUMPY_SEMANTICS_H

#include <Python.h>
#include <math.h>

/* Whether buffer ``buf`` holds n items of ``size`` bytes (of type ``kind``); a ValueError
 * naming it if not. */
static inline int check_len(const char *name, Py_buffer *buf, Py_ssize_t n, Py_ssize_t size,
                     const char *kind)
{
    if (buf->len != n * size) {
        PyErr_Format(PyExc_ValueError, KERNEL_NAME ": %s holds %zd bytes; expected %zd %s", name,
                     buf->len, n, kind);
        return 0;
    }
    return 1;
}

/* Whether dimensions a, b, c are non-negative and a * b * c float64 fit in a buffer:
 * checked before the products that size the buffers, which could wrap otherwise. */
static inline int dims_fit(Py_ssize_t a, Py_ssize_t b, Py_ssize_t c)
{
    const Py_ssize_t most = PY_SSIZE_T_MAX / (Py_ssize_t)sizeof(double);
    if (a < 0 || b < 0 || c < 0) {
        return 0;
    }
    if (a == 0 || b == 0 || c == 0) {
        return 1;
    }
    return a <= most / b && a * b <= most / c;
}

#define check_floats(name, buf, n) check_len(name, buf, n, (Py_ssize_t)sizeof(double), "float64")
#define check_flags(name, buf, n) check_len(name, buf, n, 1, "bool")

/* numpy's float remainder (np.remainder, the % of wrap_angle): the sign of the divisor,
 * +-0 for an exact multiple. */
static inline double np_remainder(double a, double b)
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

/* numpy's minimum and maximum: NaN wins; a tie gives the second operand. */
static inline double np_min(double a, double b)
{
    return (a < b || isnan(a)) ? a : b;
}

static inline double np_max(double a, double b)
{
    return (a > b || isnan(a)) ? a : b;
}

/* crowdnav_gym.geometry.wrap_angle: into [-pi, pi). */
static inline double np_wrap(double a, double pi, double two_pi)
{
    return np_remainder(a + pi, two_pi) - pi;
}

#endif
