/*
 * sim2d/_armstep.h: what the C loops of sim2d._armstep share (sim2d/_armstep.c: the
 * tipping arm and the bench's replay; sim2d/_chainstep.c: the serpentine chain;
 * sim2d/_followstep.c: World.follow, the dynamic twin's loop).
 */
#ifndef SIM2D_ARMSTEP_H
#define SIM2D_ARMSTEP_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    double x, y;
} Vect; /* Chipmunk's cpVect with cpFloat = double (checked by the Python side) */

typedef void (*StepFn)(void *space, double dt);
typedef void (*ArbiterFn)(void *arbiter, void *data);
typedef void (*EachArbiterFn)(void *space, ArbiterFn fn, void *data);
typedef void (*BodiesFn)(void *arbiter, void **a, void **b);
typedef Vect (*ArbiterVectFn)(void *arbiter);
typedef int (*CountFn)(void *arbiter);
typedef Vect (*PointFn)(void *arbiter, int i);
typedef Vect (*BodyVectFn)(void *body);
typedef double (*BodyFloatFn)(void *body);
typedef void (*SetVectFn)(void *body, Vect v);
typedef void (*SetFloatFn)(void *body, double v);

/* An address passed from Python as an int (None: NULL). */
static inline void *as_pointer(PyObject *o) {
    if (o == Py_None) return NULL;
    return PyLong_AsVoidPtr(o);
}

/* Python's min(a, b) and max(a, b) of two floats: the first unless the second is
 * strictly smaller (larger). */
static inline double fmin_py(double a, double b) { return (b < a) ? b : a; }
static inline double fmax_py(double a, double b) { return (b > a) ? b : a; }

/* sim2d/_chainstep.c */
extern const char chain_doc[];
PyObject *py_chain_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs);
int chain_constants(PyObject *module);

/* sim2d/_followstep.c */
extern const char follow_doc[];
PyObject *py_follow_steps(PyObject *self, PyObject *const *args, Py_ssize_t nargs);
int follow_constants(PyObject *module);

#endif
