/*
 * sim2d/_chainstep.c: the serpentine chain's step, part of the sim2d._armstep extension.
 */
#include "_armstep.h"

/* The serpentine chain's step (sim2d/serpentine_chain.py ChainPlant.advance, the batched
 * readout of sim2d/serpentine_world.py): the servo, the substeps with the tendon torque
 * and the pushes, pymunk's own batch query after each substep (the records stay in the
 * world's buffer), the pair sums, the pad forces, the release levers and the body
 * readings. Same arithmetic in the same order; Python's math.hypot is called for the
 * normals' norms (CPython's own algorithm, not libm's hypot). A lock that must open is
 * reported (the Python side opens it: it changes the space). Layouts: sim2d.serpentine_native.
 */

typedef struct {
    int num, max;
    uintptr_t *arr;
} IntArr; /* pymunk's pmIntArray */
typedef struct {
    int num, max;
    double *arr;
} FloatArr; /* pymunk's pmFloatArray */

typedef void (*ForceAtFn)(void *body, Vect force, Vect point);

#define MAX_LABELS 32
#define MAX_BODIES 32
#define MAX_PUSH 8

/* Field order = sim2d.serpentine_native (_HEAD, _TABLES, _PUSH); every field 8 bytes. */
typedef struct {
    StepFn space_step;
    EachArbiterFn each_arbiter;       /* cpSpaceEachCachedArbiter */
    ArbiterFn batch_iterator;         /* pmSpaceArbiterIteratorFuncBatched */
    BodyVectFn position;              /* cpBodyGetPosition */
    BodyFloatFn angle;                /* cpBodyGetAngle */
    BodyFloatFn angular_velocity;     /* cpBodyGetAngularVelocity */
    SetFloatFn set_torque;            /* cpBodySetTorque */
    ForceAtFn force_at;               /* cpBodyApplyForceAtWorldPoint */
    void *space, *request, *ints, *floats, *last_link;
    int64_t substeps, n_links, n_objects, n_labels, n_bodies, n_push;
    int64_t is, fs, ia, ib, in, fi, fn;        /* the batch record layout */
    double dt, hns, open_angle, kp, kd, limit, rate, ramp_s, lever_gain, unlock;
    void *bodies[MAX_BODIES];                  /* the reading order: links, then objects */
    uintptr_t label_id[MAX_LABELS];            /* body id of each label, labels sorted */
    int64_t label_link[MAX_LABELS];            /* its link index or -1 */
    int64_t label_object[MAX_LABELS];          /* its object index or -1 */
    void *push_body[MAX_PUSH];
    double push_force[2 * MAX_PUSH];
} ChainContext;

/* State layout = sim2d.serpentine_native (C_* indices). */
enum {
    C_CLOSE, C_SET_POINT, C_SET_RATE, C_CLOSE_TIME, C_TORQUE, C_RELEASE, C_ERROR,
    C_LOCKED,                      /* n: 1 if hinge k is "locked" */
    C_LEVER = C_LOCKED + 16,       /* n */
    C_PADS = C_LEVER + 16,         /* n */
    C_PER_OBJ = C_PADS + 16,       /* n_obj × n */
    C_BODIES = C_PER_OBJ + 128,    /* 4 × n_bodies */
    C_ROWS_N = C_BODIES + 4 * MAX_BODIES, /* body rows written into the recording */
    C_SIZE
};

typedef struct {
    double ix, iy, nx, ny, cnt;
    int used;
} PairAcc;

static int label_of(const ChainContext *c, uintptr_t id) {
    for (int64_t i = 0; i < c->n_labels; i++)
        if (c->label_id[i] == id) return (int)i;
    return -1;
}

/* One step; returns 0, or -1 with C_ERROR set (an arbiter of an unlabelled body: 1;
 * math.hypot failed: 2) and a Python exception for 2. With ``rows`` (room for ``cap``
 * rows of 4 × n_bodies floats) the body readings are also appended there. */
static int chain_step(const ChainContext *c, double *st, PyObject *hypot, double *rows,
                      Py_ssize_t cap) {
    const int64_t n = c->n_links;
    const double dt = c->dt;
    /* ChainPlant._servo */
    double angle = c->open_angle - c->angle(c->last_link);
    double set_point = st[C_SET_POINT], set_rate;
    if (st[C_CLOSE] != 0.0) {
        st[C_CLOSE_TIME] += dt;
        double ramp = c->ramp_s == 0 ? 1.0 : fmin_py(1.0, st[C_CLOSE_TIME] / c->ramp_s);
        double rate = c->rate * ramp;
        double ahead = angle + c->limit / c->kp;
        set_point = fmin_py(set_point + rate * dt, ahead);
        set_rate = rate;
    } else {
        set_rate = 0.0;
    }
    double err = set_point - angle;
    double derr = set_rate - (-c->angular_velocity(c->last_link));
    double tau = c->kp * err + c->kd * derr;
    double torque = fmin_py(fmax_py(tau, 0.0), c->limit);
    st[C_SET_POINT] = set_point, st[C_SET_RATE] = set_rate, st[C_TORQUE] = torque;
    /* BatchedWorld.step with ChainPlant._apply_loads as its substep hook */
    IntArr *ints = (IntArr *)c->ints;
    FloatArr *floats = (FloatArr *)c->floats;
    ints->num = 0, floats->num = 0;
    double h = dt / (double)c->substeps;
    for (int64_t i = 0; i < c->substeps; i++) {
        for (int64_t p = 0; p < c->n_push; p++) {
            Vect f = {c->push_force[2 * p], c->push_force[2 * p + 1]};
            c->force_at(c->push_body[p], f, c->position(c->push_body[p]));
        }
        c->set_torque(c->last_link, -torque);
        c->space_step(c->space, h);
        c->each_arbiter(c->space, c->batch_iterator, c->request);
    }
    /* BatchedWorld.pair_sums */
    static PairAcc acc[MAX_LABELS][MAX_LABELS];
    const int64_t L = c->n_labels;
    for (int64_t a = 0; a < L; a++)
        for (int64_t b = 0; b < L; b++) acc[a][b].used = 0;
    const int64_t records = c->is ? ints->num / c->is : 0;
    for (int64_t r = 0; r < records; r++) {
        const uintptr_t *ir = ints->arr + r * c->is;
        const double *fr = floats->arr + r * c->fs;
        int la = label_of(c, ir[c->ia]), lb = label_of(c, ir[c->ib]);
        if (la < 0 || lb < 0) {
            st[C_ERROR] = 1.0;
            return -1;
        }
        PairAcc *s = &acc[la][lb];
        if (!s->used) {
            s->ix = s->iy = s->nx = s->ny = s->cnt = 0.0;
            s->used = 1;
        }
        s->ix += fr[c->fi];
        s->iy += fr[c->fi + 1];
        if (ir[c->in]) {
            s->nx = fr[c->fn];
            s->ny = fr[c->fn + 1];
            s->cnt += 1.0;
        }
    }
    /* ChainPlant._batched_forces: pairs in sorted order of their names */
    double *pads = st + C_PADS, *per_obj = st + C_PER_OBJ;
    for (int64_t k = 0; k < n; k++) pads[k] = 0.0;
    for (int64_t k = 0; k < n * c->n_objects; k++) per_obj[k] = 0.0;
    for (int64_t a = 0; a < L; a++) {
        for (int64_t b = 0; b < L; b++) {
            const PairAcc *s = &acc[a][b];
            if (!s->used || s->cnt == 0.0) continue;
            int64_t ka = c->label_link[a], ja = c->label_object[a];
            int64_t kb = c->label_link[b], jb = c->label_object[b];
            if (ka < 0 && kb < 0) continue;
            PyObject *hv = PyObject_CallFunction(hypot, "dd", s->nx, s->ny);
            if (hv == NULL) {
                st[C_ERROR] = 2.0;
                return -1;
            }
            double hyp = PyFloat_AsDouble(hv);
            Py_DECREF(hv);
            double norm = (1e-300 > hyp) ? 1e-300 : hyp;
            double v = -(s->ix / c->hns * s->nx + s->iy / c->hns * s->ny) / norm;
            double fn = (v > 0.0) ? v : 0.0; /* max(0.0, v) */
            if (ka >= 0) {
                pads[ka] += fn;
                if (jb >= 0) per_obj[jb * n + ka] += fn;
            }
            if (kb >= 0) {
                pads[kb] += fn;
                if (ja >= 0) per_obj[ja * n + kb] += fn;
            }
        }
    }
    /* ChainPlant._release_locks: the levers, and whether a lock opens now */
    double *lever = st + C_LEVER;
    for (int64_t k = 0; k < n; k++) lever[k] += c->lever_gain * (pads[k] - lever[k]);
    st[C_RELEASE] = 0.0;
    for (int64_t k = 1; k < n; k++)
        if (st[C_LOCKED + k] != 0.0 && !(lever[k - 1] < c->unlock)) st[C_RELEASE] = 1.0;
    /* BodyReader.read */
    double *out = st + C_BODIES;
    for (int64_t i = 0; i < c->n_bodies; i++) {
        void *b = c->bodies[i];
        Vect p = c->position(b);
        out[4 * i] = c->angle(b), out[4 * i + 1] = p.x, out[4 * i + 2] = p.y;
        out[4 * i + 3] = c->angular_velocity(b);
    }
    Py_ssize_t r = (Py_ssize_t)st[C_ROWS_N];
    if (rows != NULL && r < cap) {
        memcpy(rows + r * 4 * c->n_bodies, out, sizeof(double) * 4 * (size_t)c->n_bodies);
        st[C_ROWS_N] = (double)(r + 1);
    }
    return 0;
}

const char chain_doc[] =
             "chain_step(context, state, hypot, rows, capacity) -> (torque, set_point,\n"
             "    set_rate, close_time, release, bodies, pads, object_forces)\n\n"
             "One step of the serpentine chain (sim2d.serpentine_native): addresses (int) of the\n"
             "context and the state, math.hypot, and the address of a float64 recording with\n"
             "room for capacity body rows (or None); the lists are RawStep's. Raises\n"
             "RuntimeError for an arbiter of a body without a part name.";

PyObject *py_chain_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 5) {
        PyErr_SetString(PyExc_TypeError, "chain_step takes 5 arguments");
        return NULL;
    }
    const ChainContext *c = (const ChainContext *)as_pointer(args[0]);
    double *st = (double *)as_pointer(args[1]);
    double *rows = (double *)as_pointer(args[3]);
    Py_ssize_t cap = PyLong_AsSsize_t(args[4]);
    if (PyErr_Occurred()) return NULL;
    if (c == NULL || st == NULL || cap < 0) {
        PyErr_SetString(PyExc_ValueError, "chain_step: null address or negative capacity");
        return NULL;
    }
    if (chain_step(c, st, args[2], rows, cap) < 0) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_RuntimeError, "chain_step: an arbiter of an unnamed body");
        return NULL;
    }
    /* (torque, set point, set rate, close time, release, bodies, pads, per-object rows) */
    const Py_ssize_t n = (Py_ssize_t)c->n_links, nb = (Py_ssize_t)(4 * c->n_bodies);
    PyObject *bodies = PyList_New(nb), *pads = PyList_New(n);
    PyObject *per = PyList_New((Py_ssize_t)c->n_objects);
    if (bodies == NULL || pads == NULL || per == NULL) goto fail;
    for (Py_ssize_t i = 0; i < nb; i++) {
        PyObject *v = PyFloat_FromDouble(st[C_BODIES + i]);
        if (v == NULL) goto fail;
        PyList_SET_ITEM(bodies, i, v);
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *v = PyFloat_FromDouble(st[C_PADS + k]);
        if (v == NULL) goto fail;
        PyList_SET_ITEM(pads, k, v);
    }
    for (Py_ssize_t j = 0; j < (Py_ssize_t)c->n_objects; j++) {
        PyObject *row = PyList_New(n);
        if (row == NULL) goto fail;
        PyList_SET_ITEM(per, j, row);
        for (Py_ssize_t k = 0; k < n; k++) {
            PyObject *v = PyFloat_FromDouble(st[C_PER_OBJ + j * n + k]);
            if (v == NULL) goto fail;
            PyList_SET_ITEM(row, k, v);
        }
    }
    return Py_BuildValue("(ddddNNNN)", st[C_TORQUE], st[C_SET_POINT], st[C_SET_RATE],
                         st[C_CLOSE_TIME], PyBool_FromLong(st[C_RELEASE] != 0.0), bodies, pads,
                         per);
fail:
    Py_XDECREF(bodies);
    Py_XDECREF(pads);
    Py_XDECREF(per);
    return NULL;
}


int chain_constants(PyObject *m) {
    if (PyModule_AddIntConstant(m, "CHAIN_CONTEXT_SIZE", (long)sizeof(ChainContext)) < 0) return -1;
    return PyModule_AddIntConstant(m, "CHAIN_STATE_SIZE", (long)C_SIZE);
}
