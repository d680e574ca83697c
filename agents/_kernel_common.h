/*
 * What the compiled kernels of agents (agents/_norm_kernel.c, agents/_step_kernel.c)
 * share: numpy's element-wise semantics and the check of their buffers, from the
 * crowdnav_gym header below (the lower layer, whose vehicle kernel uses them too), and
 * the lookahead's horizon. Each defines KERNEL_NAME (its module's name, for error
 * messages) before including this file.
 */
#ifndef CROWDNAV_KERNEL_COMMON_H
#define CROWDNAV_KERNEL_COMMON_H

#include <Python.h>
#include <math.h>

#include "../crowdnav_gym/_numpy_semantics.h"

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
