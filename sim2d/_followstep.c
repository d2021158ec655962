/*
 * sim2d/_followstep.c: World.follow's steps (sim2d/world_native.py follow), part of the
 * sim2d._armstep extension.
 *
 * Per step: the kinematic body's velocity that reaches the next pose (World.drive_to),
 * the substeps, pymunk's own batch query of the arbiters after each substep into the
 * world's ArbiterLog buffer (cleared per step without a history), and with a history
 * the step's record counts and pymunk's own body query into the history's BodyLog
 * buffer. The same calls in the same order as the Python loop, so the buffers hold the
 * same records bit for bit (tests/test_sim_follow.py).
 */
#include "_armstep.h"

typedef struct {
    int num, max;
    void *arr;
} AnyArr; /* pymunk's pmIntArray / pmFloatArray: only the counts are touched here */

/* Field order = sim2d.world_native._FOLLOW; every field 8 bytes. */
typedef struct {
    StepFn space_step;
    EachArbiterFn each_arbiter;   /* cpSpaceEachCachedArbiter */
    ArbiterFn arbiter_iterator;   /* pmSpaceArbiterIteratorFuncBatched */
    EachArbiterFn each_body;      /* cpSpaceEachBody (same shape: fn(item, data)) */
    ArbiterFn body_iterator;      /* pmSpaceBodyGetIteratorFuncBatched */
    BodyVectFn position;
    BodyFloatFn angle;
    SetVectFn set_velocity;
    SetFloatFn set_angular_velocity;
    void *space, *body, *arb_request, *arb_ints, *arb_floats, *body_request;
    int64_t substeps, history, is;
    double dt, h;
} FollowContext;

const char follow_doc[] =
    "follow_steps(context, tx, ty, ttheta, n, offsets, lasts) -> (start, last)\n\n"
    "World.follow's n steps (sim2d.world_native.follow): addresses of the context, of\n"
    "the n target poses (float64 x, y, θ) and, with a history, of two int64 arrays of n\n"
    "that get each step's record count and its last substep's first record. Returns the\n"
    "last step's first record and its last substep's first record.";

PyObject *py_follow_steps(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "follow_steps takes 7 arguments");
        return NULL;
    }
    const FollowContext *c = (const FollowContext *)as_pointer(args[0]);
    const double *tx = (const double *)as_pointer(args[1]);
    const double *ty = (const double *)as_pointer(args[2]);
    const double *tth = (const double *)as_pointer(args[3]);
    Py_ssize_t n = PyLong_AsSsize_t(args[4]);
    int64_t *offsets = (int64_t *)as_pointer(args[5]);
    int64_t *lasts = (int64_t *)as_pointer(args[6]);
    if (PyErr_Occurred()) return NULL;
    if (c == NULL || tx == NULL || ty == NULL || tth == NULL || n < 0 ||
        (c->history && (offsets == NULL || lasts == NULL))) {
        PyErr_SetString(PyExc_ValueError, "follow_steps: null address or negative n");
        return NULL;
    }
    AnyArr *ints = (AnyArr *)c->arb_ints, *floats = (AnyArr *)c->arb_floats;
    const double dt = c->dt;
    int64_t start = 0, last = 0;
    for (Py_ssize_t k = 0; k < n; k++) {
        Vect p = c->position(c->body);
        Vect v = {(tx[k] - p.x) / dt, (ty[k] - p.y) / dt};
        c->set_velocity(c->body, v);
        c->set_angular_velocity(c->body, (tth[k] - c->angle(c->body)) / dt);
        if (!c->history) {
            ints->num = 0, floats->num = 0; /* ArbiterLog.clear */
        } else {
            start = ints->num / c->is;
        }
        for (int64_t i = 0; i < c->substeps; i++) {
            if (i == c->substeps - 1) last = ints->num / c->is;
            c->space_step(c->space, c->h);
            c->each_arbiter(c->space, c->arbiter_iterator, c->arb_request);
        }
        if (c->history) { /* History.end_step */
            offsets[k] = ints->num / c->is;
            lasts[k] = last;
            c->each_body(c->space, c->body_iterator, c->body_request);
        }
    }
    return Py_BuildValue("(LL)", (long long)start, (long long)last);
}

int follow_constants(PyObject *m) {
    return PyModule_AddIntConstant(m, "FOLLOW_CONTEXT_SIZE", (long)sizeof(FollowContext));
}
