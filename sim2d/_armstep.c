/*
 * sim2d._armstep: the twins' C loops. This file: the tipping twin's steps between two
 * motor readings (and the benchmarks' replay of a bare world); sim2d/_chainstep.c: the
 * serpentine chain's step (sim2d.serpentine_native); sim2d/_followstep.c: World.follow.
 *
 * The same arithmetic, in the same order, as sim2d/arm_advance.py (which writes out
 * ArmPlant.step + ArmPlant.state_row, sim2d/arm_plant.py) and the contact parse of
 * sim2d/arm_contacts.py (BatchedContacts.step): the servo arm's drive or the rigid
 * arm's forward kinematics, Chipmunk's step per substep, the object's arbiters read
 * after each substep, τ = −Jᵀ f term by term, the low-pass, and the 36-float row.
 * tests/test_sim_arm_native.py checks every row and the plant's state bit for bit
 * against the Python loop; sim2d/arm_native.py is the Python side and documents the
 * layouts of the context and the state.
 *
 * Chipmunk is not linked: pymunk's own compiled functions are called through the
 * pointers the Python side takes from pymunk's cffi library (the functions pymunk's
 * properties and its batch module call). Compile without FMA contraction
 * (-ffp-contract=off, setup.py) so that every product and sum rounds as Python's.
 */
#include "_armstep.h"

/* Field order = sim2d.arm_native.CONTEXT_FIELDS; every field is 8 bytes. */
typedef struct {
    StepFn space_step;                /* cpSpaceStep */
    EachArbiterFn each_arbiter;       /* cpSpaceEachCachedArbiter (pymunk's extension) */
    BodiesFn arbiter_bodies;          /* cpArbiterGetBodies */
    ArbiterVectFn total_impulse;      /* cpArbiterTotalImpulse */
    ArbiterVectFn normal;             /* cpArbiterGetNormal */
    CountFn count;                    /* cpArbiterGetCount */
    PointFn point_a, point_b;         /* cpArbiterGetPointA / B */
    BodyVectFn position;              /* cpBodyGetPosition */
    BodyFloatFn angle;                /* cpBodyGetAngle */
    SetVectFn set_velocity;           /* cpBodySetVelocity */
    SetFloatFn set_angular_velocity;  /* cpBodySetAngularVelocity */
    SetVectFn set_force;              /* cpBodySetForce */
    void *space, *object, *ee, *static_body, *shaft1, *shaft2, *link;
    int64_t servo, substeps;
    double dt, zero1, zero2, link_m, offset, base_x, base_y, ax, ay, bx, by, alpha;
    double lift_ee_x, lift_ee_y, lift_link_x, lift_link_y;
} Context;

/* State layout = sim2d.arm_native (S_* indices). */
enum {
    S_C1, S_C2, S_TH1, S_TH2, S_RATE1, S_RATE2, S_X, S_Y, S_PSI,
    S_FP, /* 4: finger 1 x, y, finger 2 x, y */
    S_L1 = S_FP + 4, S_L2, S_F1, S_F2,
    S_Q, /* 4: force on finger 1 x, y, finger 2 x, y */
    S_CONTACTS = S_Q + 4, /* 1 if a step was taken (the rows below are the last step's) */
    S_PRESENT,            /* 3: p1, p2, ground touched */
    S_ROWS = S_PRESENT + 3, /* 3 × 6: px, py, nx, ny, fx, fy */
    S_R1 = S_ROWS + 18, S_R2, S_OFF1, S_OFF2, S_FELL, /* rates, open-loop offsets, fell below (m) */
    S_SIZE
};

#define ROW 36

typedef struct {
    double ix, iy, px, py, nx, ny, has;
    int used;
} Acc;

typedef struct {
    const Context *c;
    Acc acc[3];
    double f1x, f1y, f2x, f2y;
    int last; /* the records of the step's last substep */
} Parse;

/* Mean contact point of an arbiter with n (1 or 2) points, as arm_contacts._point. */
static void mean_point(const Context *c, void *arb, int n, double *px, double *py) {
    Vect a1 = c->point_a(arb, 0), b1 = c->point_b(arb, 0);
    double x = a1.x + b1.x, y = a1.y + b1.y;
    if (n == 2) {
        Vect a2 = c->point_a(arb, 1), b2 = c->point_b(arb, 1);
        x += a2.x + b2.x;
        y += a2.y + b2.y;
    }
    *px = x / (double)(2 * n);
    *py = y / (double)(2 * n);
}

/* One arbiter record: BatchedContacts.step's loop body. */
static void on_arbiter(void *arb, void *data) {
    Parse *p = (Parse *)data;
    const Context *c = p->c;
    void *a, *b, *other;
    double sign, px = 0.0, py = 0.0;
    int k;
    c->arbiter_bodies(arb, &a, &b);
    if (a == c->object) {
        other = b;
        sign = 1.0;
    } else if (b == c->object) {
        other = a;
        sign = -1.0;
    } else {
        return;
    }
    int n = c->count(arb);
    if (other == c->ee) {
        if (!n) return; /* no points, no impulse */
        mean_point(c, arb, n, &px, &py);
        double dx1 = px - p->f1x, dy1 = py - p->f1y, dx2 = px - p->f2x, dy2 = py - p->f2y;
        k = (dx1 * dx1 + dy1 * dy1 <= dx2 * dx2 + dy2 * dy2) ? 0 : 1;
    } else if (other == c->static_body) {
        k = 2;
    } else {
        return;
    }
    Acc *s = &p->acc[k];
    if (!s->used) {
        s->ix = s->iy = s->px = s->py = s->nx = s->ny = s->has = 0.0;
        s->used = 1;
    }
    Vect imp = c->total_impulse(arb);
    s->ix += sign * imp.x;
    s->iy += sign * imp.y;
    if (n && (p->last || !s->has)) {
        if (k == 2) mean_point(c, arb, n, &px, &py);
        s->px = px;
        s->py = py;
        Vect nn = c->normal(arb);
        s->nx = -sign * nn.x;
        s->ny = -sign * nn.y;
        s->has = 1.0;
    }
}

/* Python's x ** 2 and x ** 0.5 call libm's pow (CPython's float_pow, on |x|); the
 * compiler would turn pow(x, 2.0) into x * x, which may differ in the last bit. */
static double (*volatile libm_pow)(double, double) = pow;
static double sq(double x) { return libm_pow(fabs(x), 2.0); }

/* Step the world by dt (its substeps), reading the object's arbiters (BatchedContacts.step). */
static void step_and_parse(const Context *c, Parse *p) {
    int64_t n_sub = c->substeps;
    double h = c->dt / (double)n_sub;
    for (int k = 0; k < 3; k++) p->acc[k].used = 0;
    for (int64_t i = 0; i < n_sub; i++) {
        if (c->servo) { /* ServoArm._weightless, the world's one substep hook */
            Vect fe = {c->lift_ee_x, c->lift_ee_y}, fl = {c->lift_link_x, c->lift_link_y};
            c->set_force(c->ee, fe);
            c->set_force(c->link, fl);
        }
        c->space_step(c->space, h);
        p->last = (i == n_sub - 1);
        c->each_arbiter(c->space, on_arbiter, p);
    }
}



static const double NONE_ROW[6] = {NAN, NAN, NAN, NAN, 0.0, 0.0};

/* n steps; returns the steps taken (stops after a step whose object fell). */
static Py_ssize_t advance(const Context *c, double *st, double *out, Py_ssize_t n,
                          const double *tgt1, const double *tgt2) {
    const double dt = c->dt;
    double r1 = st[S_R1], r2 = st[S_R2];
    const double off1 = st[S_OFF1], off2 = st[S_OFF2], fell_below = st[S_FELL];
    double c1 = st[S_C1], c2 = st[S_C2], th1 = st[S_TH1], th2 = st[S_TH2];
    double rate1 = st[S_RATE1], rate2 = st[S_RATE2];
    double x = st[S_X], y = st[S_Y], psi = st[S_PSI];
    double p1x = st[S_FP], p1y = st[S_FP + 1], p2x = st[S_FP + 2], p2y = st[S_FP + 3];
    double l1 = st[S_L1], l2 = st[S_L2], f1 = st[S_F1], f2 = st[S_F2];
    double q1x = st[S_Q], q1y = st[S_Q + 1], q2x = st[S_Q + 2], q2y = st[S_Q + 3];
    double rows[3][6];
    int present[3] = {0, 0, 0};
    Parse p;
    p.c = c;
    Py_ssize_t taken = 0;
    for (Py_ssize_t k = 0; k < n; k++) {
        if (tgt1 != NULL) { /* open loop: the rates that reach the step's targets */
            r1 = (tgt1[k] + off1 - c1) / dt;
            r2 = (tgt2[k] + off2 - c2) / dt;
        }
        c1 = c1 + dt * r1;
        c2 = c2 + dt * r2;
        double t1, t2;
        if (c->servo) { /* ServoArm.drive; the fingers told apart by the last step's centres */
            c->set_angular_velocity(c->shaft1, (c1 + c->zero1 - c->angle(c->shaft1)) / dt);
            c->set_angular_velocity(c->shaft2, (c2 + c->zero2 - c->angle(c->shaft2)) / dt);
            p.f1x = p1x, p.f1y = p1y, p.f2x = p2x, p.f2y = p2y;
            step_and_parse(c, &p);
            t1 = c->angle(c->link) - c->zero1; /* ServoArm.angles */
            t2 = c->angle(c->ee) - c->zero2;
            rate1 = (t1 - th1) / dt;
            rate2 = (t2 - th2) / dt;
            th1 = t1, th2 = t2;
            Vect e = c->position(c->ee); /* ServoArm.pose */
            x = e.x, y = e.y, psi = c->angle(c->ee);
        } else { /* the kinematic end-effector on the commanded angles */
            rate1 = (c1 - th1) / dt;
            rate2 = (c2 - th2) / dt;
            th1 = c1, th2 = c2;
            t1 = c1, t2 = c2;
            double phi1 = c1 + c->zero1; /* ArmPlant._update_pose */
            x = c->base_x + c->link_m * cos(phi1);
            y = c->base_y + c->link_m * sin(phi1);
            psi = c2 + c->zero2 + c->offset;
        }
        double cs = cos(psi), sn = sin(psi);
        p1x = x + cs * c->ax - sn * c->ay;
        p1y = y + sn * c->ax + cs * c->ay;
        p2x = x + cs * c->bx - sn * c->by;
        p2y = y + sn * c->bx + cs * c->by;
        if (!c->servo) { /* World.drive_to, then the step with this step's centres */
            Vect pe = c->position(c->ee);
            Vect v = {(x - pe.x) / dt, (y - pe.y) / dt};
            c->set_velocity(c->ee, v);
            c->set_angular_velocity(c->ee, (psi - c->angle(c->ee)) / dt);
            p.f1x = p1x, p.f1y = p1y, p.f2x = p2x, p.f2y = p2y;
            step_and_parse(c, &p);
        }
        for (int e = 0; e < 3; e++) {
            Acc *s = &p.acc[e];
            present[e] = s->used && s->has != 0.0;
            if (present[e]) {
                double norm = libm_pow(sq(s->nx) + sq(s->ny), 0.5);
                if (1e-300 > norm) norm = 1e-300; /* Python's max(norm, 1e-300) */
                rows[e][0] = s->px, rows[e][1] = s->py;
                rows[e][2] = s->nx / norm, rows[e][3] = s->ny / norm;
                rows[e][4] = s->ix / dt, rows[e][5] = s->iy / dt;
            }
        }
        /* ArmPlant._use_rows: τ = −Jᵀ f, term by term */
        q1x = present[0] ? -rows[0][4] : 0.0;
        q1y = present[0] ? -rows[0][5] : 0.0;
        q2x = present[1] ? -rows[1][4] : 0.0;
        q2y = present[1] ? -rows[1][5] : 0.0;
        double ux = -q1x, uy = -q1y, vx = -q2x, vy = -q2y;
        double m2 = 0.0;
        m2 += (p1x - x) * uy - (p1y - y) * ux;
        m2 += (p2x - x) * vy - (p2y - y) * vx;
        double sx = 0.0 + ux + vx;
        double sy = 0.0 + uy + vy;
        l1 = (x - c->base_x) * sy - (y - c->base_y) * sx;
        l2 = m2;
        f1 = f1 + c->alpha * (l1 - f1); /* ArmPlant._filter */
        f2 = f2 + c->alpha * (l2 - f2);
        Vect o = c->position(c->object); /* ArmPlant.state_row */
        double *row = out + k * ROW;
        row[0] = o.x, row[1] = o.y, row[2] = c->angle(c->object);
        row[3] = x, row[4] = y, row[5] = psi;
        row[6] = p1x, row[7] = p1y, row[8] = psi;
        row[9] = p2x, row[10] = p2y, row[11] = psi;
        for (int e = 0; e < 3; e++) {
            const double *src = present[e] ? rows[e] : NONE_ROW;
            for (int j = 0; j < 6; j++) row[12 + 6 * e + j] = src[j];
        }
        row[30] = t1, row[31] = rate1, row[32] = l1;
        row[33] = t2, row[34] = rate2, row[35] = l2;
        taken++;
        if (!(isfinite(o.x) && isfinite(o.y)) || o.y < fell_below) break;
    }
    st[S_C1] = c1, st[S_C2] = c2, st[S_TH1] = th1, st[S_TH2] = th2;
    st[S_RATE1] = rate1, st[S_RATE2] = rate2;
    st[S_X] = x, st[S_Y] = y, st[S_PSI] = psi;
    st[S_FP] = p1x, st[S_FP + 1] = p1y, st[S_FP + 2] = p2x, st[S_FP + 3] = p2y;
    st[S_L1] = l1, st[S_L2] = l2, st[S_F1] = f1, st[S_F2] = f2;
    st[S_Q] = q1x, st[S_Q + 1] = q1y, st[S_Q + 2] = q2x, st[S_Q + 3] = q2y;
    st[S_R1] = r1, st[S_R2] = r2;
    if (taken) {
        st[S_CONTACTS] = 1.0;
        for (int e = 0; e < 3; e++) {
            st[S_PRESENT + e] = present[e] ? 1.0 : 0.0;
            const double *src = present[e] ? rows[e] : NONE_ROW;
            for (int j = 0; j < 6; j++) st[S_ROWS + 6 * e + j] = src[j];
        }
    }
    return taken;
}


PyDoc_STRVAR(advance_doc,
             "advance(context, state, rows, n, targets1, targets2) -> steps taken\n\n"
             "Addresses (int) of the context and state (sim2d.arm_native) and of the rows\n"
             "(n x 36 float64, C order); targets1/2 the open loop's n target angles per motor\n"
             "(float64 addresses) or None for the state's constant rates.");

static PyObject *py_advance(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError, "advance takes 6 arguments");
        return NULL;
    }
    const Context *c = (const Context *)as_pointer(args[0]);
    double *st = (double *)as_pointer(args[1]);
    double *out = (double *)as_pointer(args[2]);
    Py_ssize_t n = PyLong_AsSsize_t(args[3]);
    const double *t1 = (const double *)as_pointer(args[4]);
    const double *t2 = (const double *)as_pointer(args[5]);
    if (PyErr_Occurred()) return NULL;
    if (c == NULL || st == NULL || out == NULL || n < 0 || ((t1 == NULL) != (t2 == NULL))) {
        PyErr_SetString(PyExc_ValueError, "advance: null address, negative n or one target");
        return NULL;
    }
    return PyLong_FromSsize_t(advance(c, st, out, n, t1, t2));
}

/* The physics alone, for benchmarks/bench_sim.py: a captured world's substeps in one C
 * loop, with the kinematic velocities and body forces it recorded before each substep. */
static void replay(StepFn step, SetVectFn set_velocity, SetFloatFn set_angular_velocity,
                   SetVectFn set_force, SetFloatFn set_torque, void *space, double h,
                   Py_ssize_t n, void *const *kin, Py_ssize_t n_kin, const double *vel,
                   void *const *dyn, Py_ssize_t n_dyn, const double *force) {
    for (Py_ssize_t k = 0; k < n; k++) {
        for (Py_ssize_t i = 0; i < n_kin; i++) {
            const double *v = vel + 3 * (k * n_kin + i);
            Vect lin = {v[0], v[1]};
            set_velocity(kin[i], lin);
            set_angular_velocity(kin[i], v[2]);
        }
        for (Py_ssize_t i = 0; i < n_dyn; i++) {
            const double *f = force + 3 * (k * n_dyn + i);
            if (f[0] != 0.0 || f[1] != 0.0 || f[2] != 0.0) {
                Vect lin = {f[0], f[1]};
                set_force(dyn[i], lin);
                set_torque(dyn[i], f[2]);
            }
        }
        step(space, h);
    }
}

PyDoc_STRVAR(replay_doc,
             "replay(step, set_velocity, set_angular_velocity, set_force, set_torque, space, h,\n"
             "       n, kinematic, n_kinematic, velocities, dynamic, n_dynamic, forces)\n\n"
             "Step a space n substeps of h s in one C loop (benchmarks only): addresses of the\n"
             "Chipmunk functions, the space, the body pointer arrays and the float64 arrays\n"
             "(n, n_kinematic, 3) velocities (vx, vy, w) and (n, n_dynamic, 3) forces (fx, fy, t).");

static PyObject *py_replay(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 14) {
        PyErr_SetString(PyExc_TypeError, "replay takes 14 arguments");
        return NULL;
    }
    void *a[14];
    for (int i = 0; i < 14; i++) {
        if (i == 6) continue;
        a[i] = (i == 7 || i == 9 || i == 12) ? NULL : as_pointer(args[i]);
    }
    double h = PyFloat_AsDouble(args[6]);
    Py_ssize_t n = PyLong_AsSsize_t(args[7]), n_kin = PyLong_AsSsize_t(args[9]);
    Py_ssize_t n_dyn = PyLong_AsSsize_t(args[12]);
    if (PyErr_Occurred()) return NULL;
    if (!a[0] || !a[1] || !a[2] || !a[3] || !a[4] || !a[5] || n < 0 || n_kin < 0 || n_dyn < 0 ||
        (n_kin && (!a[8] || !a[10])) || (n_dyn && (!a[11] || !a[13]))) {
        PyErr_SetString(PyExc_ValueError, "replay: null address or negative count");
        return NULL;
    }
#define FN(T, p) ((T)(uintptr_t)(p))
    replay(FN(StepFn, a[0]), FN(SetVectFn, a[1]), FN(SetFloatFn, a[2]), FN(SetVectFn, a[3]),
           FN(SetFloatFn, a[4]),
           a[5], h, n, (void *const *)a[8], n_kin, (const double *)a[10],
           (void *const *)a[11], n_dyn, (const double *)a[13]);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"advance", (PyCFunction)(void (*)(void))py_advance, METH_FASTCALL, advance_doc},
    {"replay", (PyCFunction)(void (*)(void))py_replay, METH_FASTCALL, replay_doc},
    {"chain_step", (PyCFunction)(void (*)(void))py_chain_step, METH_FASTCALL, chain_doc},
    {"follow_steps", (PyCFunction)(void (*)(void))py_follow_steps, METH_FASTCALL, follow_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_armstep",
    "The tipping twin's steps between two motor readings, in C (sim2d.arm_native).", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__armstep(void) {
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    if (PyModule_AddIntConstant(m, "CONTEXT_SIZE", (long)sizeof(Context)) < 0 ||
        PyModule_AddIntConstant(m, "STATE_SIZE", (long)S_SIZE) < 0 ||
        PyModule_AddIntConstant(m, "ROW", ROW) < 0 || chain_constants(m) < 0 ||
        follow_constants(m) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
