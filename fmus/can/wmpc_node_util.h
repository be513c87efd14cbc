/*
 * wmpc_node_util.h - small numerics the network nodes share, written to give the same doubles as the
 * Python nodes (wmpc_fmi.can.nodes).
 */
#ifndef WMPC_NODE_UTIL_H
#define WMPC_NODE_UTIL_H

#include <math.h>

#define WMPC_PI 3.141592653589793 /* Python's math.pi, the same double */

/* Python's float %: the result has the sign of y */
static inline double wmpc_py_mod(double x, double y) {
    double m = fmod(x, y);
    if (m != 0.0) {
        if ((y < 0) != (m < 0)) m += y;
    } else {
        m = copysign(0.0, y);
    }
    return m;
}

/* a wrapped to [-pi, pi), as wmpc_fmi.can.nodes.wrap_angle */
static inline double wmpc_wrap_angle(double a) { return wmpc_py_mod(a + WMPC_PI, 2.0 * WMPC_PI) - WMPC_PI; }

#endif
