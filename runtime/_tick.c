/*
 * costream_runtime._tick — the 1 kHz control tick, compiled.
 *
 * The same computation as the Python reference path (runtime/tick.py, `PythonTick`, built
 * from composer.py and controllers.py), without the interpreter: one call senses the wrench,
 * one call composes the command and computes the safe torque. tests/runtime/test_tick.py
 * checks the two against each other tick by tick.
 *
 *   sense:  JJt_inv = (J J^T + 1e-6 I)^-1;  F = JJt_inv J tau_ext;  F_filt += a (F - F_filt)
 *           (a non-finite F is dropped: the filter holds its last value)
 *   step:   T_W_nom = sample(world trajectory, t)                          (Eq. 1)
 *           xi      = residual twist in F at the TCP: projected, masked, clamped, slewed
 *           T_W_cmd = T_W_nom (R_F exp(xi_r) R_F^T, R_F xi_t)               (Eq. 2)
 *           x       = admittance step on F_F = blockdiag(R_W_F^T) (F_filt - F_bias)
 *           T_cmd   = (exp(R_W_F x_r) R_cmd, p_cmd + R_W_F x_t)
 *           e       = clip([p_cmd - p; log(R_cmd R^T)])
 *           I_F     = clamp(R_W_F^T I_W + g_F (R_W_F^T e) dt, -+I_max)  unless |F_rel| > freeze
 *           tau     = J^T (K_W e - D_W (J dq - v_ff) + I_W) + nle + N (k_ns (q_ns - q) - d_ns dq)
 *           user    = clamp(tau - g, last_user -+ dtau);  total = clamp(user + g, -+tau_max)
 *           margin  = min_i min(q_i - q_min_i, q_max_i - q_i)       (the joint-limit guard)
 *
 * All numbers live in three float64 arrays owned by Python (params, state, out); their
 * layout is defined once, here, and exported as `LAYOUT` {name: (offset, size)}.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ---- layout ------------------------------------------------------------------------- */
#define PARAMS(X)                                                                          \
    X(KW, 36) X(DW, 36) X(q_ns, 7) X(clip_m, 1) X(clip_rad, 1) X(k_ns, 1) X(d_ns, 1)     \
    X(frame_mode, 1) X(R_I, 9) X(R_tcp_tool, 9) X(R_W_F, 9) X(z_I, 3) X(p_W_I, 3)          \
    X(t_tcp_tool, 3) X(res_mask, 6) X(res_max_m, 1) X(res_max_rad, 1) X(rate_t, 1)         \
    X(rate_r, 1) X(adm_active, 1) X(adm_axes, 6) X(adm_inv_m, 6) X(adm_D, 6) X(adm_K, 6)   \
    X(adm_xmax, 6) X(adm_Ft, 6) X(adm_db, 6) X(dt, 1) X(tau_max, 7) X(dtau_max, 1) X(alpha, 1)        \
    X(q_min, 7) X(q_max, 7) X(t_tool_meas, 3) X(int_gain, 6) X(int_max, 6) X(int_freeze, 1)

#define STATE(X)                                                                           \
    X(F_filt, 6) X(F_bias, 6) X(JJt_inv, 36) X(last_user, 7) X(xi_applied, 6) X(t_last, 1)  \
    X(last_res, 6) X(adm_x, 6) X(adm_v, 6) X(last_cmd_R, 9) X(last_cmd_p, 3)               \
    X(has_last_cmd, 1) X(last_nom_R, 9) X(last_nom_p, 3) X(has_last_nom, 1) X(seg_k, 1)    \
    X(res_R, 9) X(res_t, 3) X(int_W, 6)

/* the first 34 entries are the recorder's columns p_cmd .. tau, in its order */
#define OUT(X)                                                                             \
    X(p_cmd, 3) X(p_meas, 3) X(rot_err, 3) X(F_rel, 6) X(xi, 6) X(adm, 6) X(tau, 7)        \
    X(F_F, 6) X(progress, 1) X(lag, 1) X(pose_err, 1) X(fmag, 1) X(p_nom, 3) X(R_cmd, 9)   \
    X(R_nom, 9) X(saturated, 1) X(joint_margin, 1) X(integral, 6)

#define ENUM_OFF(name, n) P_##name, P_##name##_end = P_##name + (n) - 1,
enum { PARAMS(ENUM_OFF) P_SIZE };
#undef ENUM_OFF
#define ENUM_OFF(name, n) S_##name, S_##name##_end = S_##name + (n) - 1,
enum { STATE(ENUM_OFF) S_SIZE };
#undef ENUM_OFF
#define ENUM_OFF(name, n) O_##name, O_##name##_end = O_##name + (n) - 1,
enum { OUT(ENUM_OFF) O_SIZE };
#undef ENUM_OFF

/* residual modes (chosen per tick by the caller from the stream's freshness) */
enum { RES_ZERO = 0, RES_PROJECT = 1, RES_HOLD = 2, RES_SAFE_STOP = 3 };

/* ---- small linear algebra (row-major) ------------------------------------------------ */
static void mat3_mul(const double *A, const double *B, double *C) { /* C = A B */
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            T[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
    memcpy(C, T, sizeof T);
}
static void mat3_mul_bt(const double *A, const double *B, double *C) { /* C = A B^T */
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            T[3 * i + j] =
                A[3 * i] * B[3 * j] + A[3 * i + 1] * B[3 * j + 1] + A[3 * i + 2] * B[3 * j + 2];
    memcpy(C, T, sizeof T);
}
static void mat3_mul_at(const double *A, const double *B, double *C) { /* C = A^T B */
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            T[3 * i + j] = A[i] * B[j] + A[3 + i] * B[3 + j] + A[6 + i] * B[6 + j];
    memcpy(C, T, sizeof T);
}
static void mat3_vec(const double *A, const double *v, double *out) {
    double o[3];
    for (int i = 0; i < 3; i++) o[i] = A[3 * i] * v[0] + A[3 * i + 1] * v[1] + A[3 * i + 2] * v[2];
    memcpy(out, o, sizeof o);
}
static void mat3t_vec(const double *A, const double *v, double *out) {
    double o[3];
    for (int i = 0; i < 3; i++) o[i] = A[i] * v[0] + A[3 + i] * v[1] + A[6 + i] * v[2];
    memcpy(out, o, sizeof o);
}
static double norm3(const double *v) { return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

/* Rodrigues, as costream_plan.se3.so3_exp */
static void so3_exp(const double *w, double *R) {
    double x = w[0], y = w[1], z = w[2], th2 = x * x + y * y + z * z, a, b;
    if (th2 < 1e-16) {
        a = 1.0 - th2 / 6.0;
        b = 0.5 - th2 / 24.0;
    } else {
        double th = sqrt(th2);
        a = sin(th) / th;
        b = (1.0 - cos(th)) / th2;
    }
    R[0] = 1.0 - b * (y * y + z * z); R[1] = -a * z + b * x * y; R[2] = a * y + b * x * z;
    R[3] = a * z + b * x * y; R[4] = 1.0 - b * (x * x + z * z); R[5] = -a * x + b * y * z;
    R[6] = -a * y + b * x * z; R[7] = a * x + b * y * z; R[8] = 1.0 - b * (x * x + y * y);
}

/* as costream_plan.se3.so3_log (|w| <= pi; axis from the symmetric part near pi) */
static void so3_log(const double *R, double *w) {
    double c = (R[0] + R[4] + R[8] - 1.0) * 0.5;
    c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c);
    double th = acos(c);
    double vx = R[7] - R[5], vy = R[2] - R[6], vz = R[3] - R[1];
    if (th < 1e-6) {
        w[0] = 0.5 * vx; w[1] = 0.5 * vy; w[2] = 0.5 * vz;
        return;
    }
    if (M_PI - th >= 1e-4) {
        double k = th / (2.0 * sin(th));
        w[0] = k * vx; w[1] = k * vy; w[2] = k * vz;
        return;
    }
    double B[9], ax[3];
    for (int i = 0; i < 9; i++) B[i] = 0.5 * R[i];
    B[0] += 0.5; B[4] += 0.5; B[8] += 0.5;
    int imax = 0;
    for (int i = 0; i < 3; i++) {
        double d = B[4 * i];
        ax[i] = sqrt(d > 0.0 ? d : 0.0);
        if (ax[i] > ax[imax]) imax = i;
    }
    double s = ax[imax] > 1e-9 ? ax[imax] : 1e-9;
    double a[3] = {B[3 * imax] / s, B[3 * imax + 1] / s, B[3 * imax + 2] / s};
    double n = norm3(a);
    a[0] /= n; a[1] /= n; a[2] /= n;
    if (a[0] * vx + a[1] * vy + a[2] * vz < 0) { a[0] = -a[0]; a[1] = -a[1]; a[2] = -a[2]; }
    w[0] = th * a[0]; w[1] = th * a[1]; w[2] = th * a[2];
}

/* as costream_plan.se3.quat_wxyz_to_matrix */
static void quat_to_R(const double *q, double *R) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    R[0] = 1 - 2 * (y * y + z * z); R[1] = 2 * (x * y - w * z); R[2] = 2 * (x * z + w * y);
    R[3] = 2 * (x * y + w * z); R[4] = 1 - 2 * (x * x + z * z); R[5] = 2 * (y * z - w * x);
    R[6] = 2 * (x * z - w * y); R[7] = 2 * (y * z + w * x); R[8] = 1 - 2 * (x * x + y * y);
}

/* Inverse of a symmetric positive definite 6x6 matrix by Cholesky; 0 on failure. */
static int spd6_inverse(const double *A, double *Ainv) {
    double L[36] = {0}, Linv[36] = {0};
    for (int j = 0; j < 6; j++) {
        double d = A[6 * j + j];
        for (int k = 0; k < j; k++) d -= L[6 * j + k] * L[6 * j + k];
        if (!(d > 0.0)) return 0;
        L[6 * j + j] = sqrt(d);
        for (int i = j + 1; i < 6; i++) {
            double s = A[6 * i + j];
            for (int k = 0; k < j; k++) s -= L[6 * i + k] * L[6 * j + k];
            L[6 * i + j] = s / L[6 * j + j];
        }
    }
    for (int j = 0; j < 6; j++) { /* forward substitution: L Linv = I */
        Linv[6 * j + j] = 1.0 / L[6 * j + j];
        for (int i = j + 1; i < 6; i++) {
            double s = 0.0;
            for (int k = j; k < i; k++) s -= L[6 * i + k] * Linv[6 * k + j];
            Linv[6 * i + j] = s / L[6 * i + i];
        }
    }
    for (int i = 0; i < 6; i++) /* Ainv = Linv^T Linv */
        for (int j = 0; j <= i; j++) {
            double s = 0.0;
            for (int k = i; k < 6; k++) s += Linv[6 * k + i] * Linv[6 * k + j];
            Ainv[6 * i + j] = Ainv[6 * j + i] = s;
        }
    return 1;
}

/* ---- buffers -------------------------------------------------------------------------- */
/* Copy an n-element float64 array (any strides, 1-D or 2-D row-major semantics) into dst. */
static int read_array(PyObject *obj, double *dst, Py_ssize_t n, const char *what) {
    Py_buffer b;
    if (PyObject_GetBuffer(obj, &b, PyBUF_STRIDES | PyBUF_FORMAT) < 0) return -1;
    int ok = b.format && strcmp(b.format, "d") == 0 && b.itemsize == 8;
    Py_ssize_t total = 1;
    for (int i = 0; i < b.ndim; i++) total *= b.shape[i];
    if (!ok || total != n || b.ndim < 1 || b.ndim > 2) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd float64 values", what, n);
        PyBuffer_Release(&b);
        return -1;
    }
    const char *base = (const char *)b.buf;
    if (b.ndim == 1) {
        for (Py_ssize_t i = 0; i < n; i++) dst[i] = *(const double *)(base + i * b.strides[0]);
    } else {
        Py_ssize_t r = b.shape[0], c = b.shape[1];
        for (Py_ssize_t i = 0; i < r; i++)
            for (Py_ssize_t j = 0; j < c; j++)
                dst[i * c + j] = *(const double *)(base + i * b.strides[0] + j * b.strides[1]);
    }
    PyBuffer_Release(&b);
    return 0;
}

/* A writable, C-contiguous float64 array of at least n elements, held by the kernel. */
static int hold_array(PyObject *obj, Py_buffer *b, Py_ssize_t n, const char *what) {
    if (PyObject_GetBuffer(obj, b, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE | PyBUF_FORMAT) < 0)
        return -1;
    if (!b->format || strcmp(b->format, "d") != 0 || b->len / 8 < n) {
        PyErr_Format(PyExc_ValueError, "%s: expected a writable float64 array of %zd", what, n);
        PyBuffer_Release(b);
        b->obj = NULL;
        return -1;
    }
    return 0;
}

/* ---- the kernel object ---------------------------------------------------------------- */
typedef struct {
    PyObject_HEAD
    Py_buffer pb, sb, ob; /* params, state, out */
    double *P, *S, *O;
    /* world-anchored nominal samples (copied in by set_trajectory) */
    Py_ssize_t n;
    double *times, *pos, *quat, *inv_dt, *dp, *theta, *a_coef, *vel, *omg;
} Kernel;

static void free_traj(Kernel *k) {
    free(k->times);
    k->times = k->pos = k->quat = k->inv_dt = k->dp = k->theta = k->a_coef = k->vel = k->omg =
        NULL;
    k->n = 0;
}

static void Kernel_dealloc(Kernel *k) {
    if (k->pb.obj) PyBuffer_Release(&k->pb);
    if (k->sb.obj) PyBuffer_Release(&k->sb);
    if (k->ob.obj) PyBuffer_Release(&k->ob);
    free_traj(k);
    Py_TYPE(k)->tp_free((PyObject *)k);
}

static int Kernel_init(Kernel *k, PyObject *args, PyObject *kw) {
    PyObject *p, *s, *o;
    if (!PyArg_ParseTuple(args, "OOO:Kernel", &p, &s, &o)) return -1;
    if (k->pb.obj || k->sb.obj || k->ob.obj) {
        PyErr_SetString(PyExc_RuntimeError, "Kernel is already initialised");
        return -1;
    }
    if (hold_array(p, &k->pb, P_SIZE, "params") < 0) return -1;
    if (hold_array(s, &k->sb, S_SIZE, "state") < 0) return -1;
    if (hold_array(o, &k->ob, O_SIZE, "out") < 0) return -1;
    k->P = k->pb.buf;
    k->S = k->sb.buf;
    k->O = k->ob.buf;
    return 0;
}

/* set_trajectory(times, pos, quat, inv_dt, dp, theta, a_coef, v, w): the arrays of a
 * SampledTrajectory (n samples, n-1 segments) */
static PyObject *Kernel_set_trajectory(Kernel *k, PyObject *args) {
    PyObject *a[9];
    if (!PyArg_ParseTuple(args, "OOOOOOOOO", &a[0], &a[1], &a[2], &a[3], &a[4], &a[5], &a[6],
                          &a[7], &a[8]))
        return NULL;
    Py_ssize_t n = PyObject_Length(a[0]);
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "trajectory: at least one sample");
        return NULL;
    }
    Py_ssize_t m = n - 1; /* segments */
    size_t total = (size_t)(n * (1 + 3 + 4) + m * (1 + 3 + 1 + 1 + 3 + 3));
    double *buf = malloc(sizeof(double) * (total > 0 ? total : 1));
    if (!buf) return PyErr_NoMemory();
    double *ptr[9];
    Py_ssize_t sizes[9] = {n, 3 * n, 4 * n, m, 3 * m, m, m, 3 * m, 3 * m};
    const char *names[9] = {"times", "pos", "quat", "inv_dt", "dp", "theta", "a_coef", "v", "w"};
    double *cur = buf;
    for (int i = 0; i < 9; i++) {
        ptr[i] = cur;
        if (sizes[i] > 0 && read_array(a[i], cur, sizes[i], names[i]) < 0) {
            free(buf);
            return NULL;
        }
        cur += sizes[i];
    }
    free_traj(k);
    k->n = n;
    k->times = ptr[0]; k->pos = ptr[1]; k->quat = ptr[2]; k->inv_dt = ptr[3]; k->dp = ptr[4];
    k->theta = ptr[5]; k->a_coef = ptr[6]; k->vel = ptr[7]; k->omg = ptr[8];
    k->S[S_seg_k] = 0.0;
    Py_RETURN_NONE;
}

/* The segment holding t (as SampledTrajectory._segment: hint, next, then bisection). */
static Py_ssize_t segment(Kernel *k, double t) {
    const double *tl = k->times;
    Py_ssize_t n = k->n, s = (Py_ssize_t)k->S[S_seg_k];
    if (!(s >= 0 && s <= n - 2)) s = 0; /* the hint lives in a Python-writable array */
    if (tl[s] <= t && t <= tl[s + 1]) return s;
    if (s + 2 < n && tl[s + 1] <= t && t <= tl[s + 2]) {
        k->S[S_seg_k] = (double)(s + 1);
        return s + 1;
    }
    Py_ssize_t lo = 0, hi = n; /* bisect_right */
    while (lo < hi) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (t < tl[mid]) hi = mid; else lo = mid + 1;
    }
    s = lo - 1;
    if (s > n - 2) s = n - 2;
    if (s < 0) s = 0;
    k->S[S_seg_k] = (double)s;
    return s;
}

static void sample(Kernel *k, double t, double *p, double *q) {
    Py_ssize_t n = k->n;
    if (n == 1 || t <= k->times[0]) {
        memcpy(p, k->pos, 3 * sizeof(double));
        memcpy(q, k->quat, 4 * sizeof(double));
        return;
    }
    if (t >= k->times[n - 1]) {
        memcpy(p, k->pos + 3 * (n - 1), 3 * sizeof(double));
        memcpy(q, k->quat + 4 * (n - 1), 4 * sizeof(double));
        return;
    }
    Py_ssize_t s = segment(k, t);
    double u = (t - k->times[s]) * k->inv_dt[s];
    for (int i = 0; i < 3; i++) p[i] = k->pos[3 * s + i] + u * k->dp[3 * s + i];
    const double *q0 = k->quat + 4 * s, *q1 = q0 + 4;
    double th = k->theta[s];
    if (th < 1e-6) {
        double nn = 0.0;
        for (int i = 0; i < 4; i++) {
            q[i] = (1.0 - u) * q0[i] + u * q1[i];
            nn += q[i] * q[i];
        }
        nn = sqrt(nn);
        for (int i = 0; i < 4; i++) q[i] /= nn;
    } else {
        double c = k->a_coef[s], c0 = sin((1.0 - u) * th) * c, c1 = sin(u * th) * c;
        for (int i = 0; i < 4; i++) q[i] = c0 * q0[i] + c1 * q1[i];
    }
}

static void velocity(Kernel *k, double t, double *v6) {
    Py_ssize_t n = k->n;
    if (n == 1 || t < k->times[0] || t > k->times[n - 1]) {
        memset(v6, 0, 6 * sizeof(double));
        return;
    }
    Py_ssize_t s = segment(k, t);
    memcpy(v6, k->vel + 3 * s, 3 * sizeof(double));
    memcpy(v6 + 3, k->omg + 3 * s, 3 * sizeof(double));
}

/* sense(J, tau_ext): wrench estimate and its low-pass; refreshes JJt_inv for step(). */
static PyObject *Kernel_sense(Kernel *k, PyObject *const *args, Py_ssize_t nargs) {
    double J[42], te[7], A[36], Jt[6], F[6];
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "sense(J, tau_ext)");
        return NULL;
    }
    if (read_array(args[0], J, 42, "J") < 0 || read_array(args[1], te, 7, "tau_ext") < 0)
        return NULL;
    double *S = k->S;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j <= i; j++) {
            double s = 0.0;
            for (int c = 0; c < 7; c++) s += J[7 * i + c] * J[7 * j + c];
            A[6 * i + j] = A[6 * j + i] = s;
        }
    for (int i = 0; i < 6; i++) A[7 * i] += 1e-6;
    if (!spd6_inverse(A, S + S_JJt_inv)) {
        PyErr_SetString(PyExc_FloatingPointError, "J J^T is not positive definite");
        return NULL;
    }
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int c = 0; c < 7; c++) s += J[7 * i + c] * te[c];
        Jt[i] = s;
    }
    double a = k->P[P_alpha], sum = 0.0;
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int j = 0; j < 6; j++) s += S[S_JJt_inv + 6 * i + j] * Jt[j];
        F[i] = s;
        sum += s;
    }
    if (!isfinite(sum)) Py_RETURN_FALSE; /* a broken sample: the filter keeps its value */
    for (int i = 0; i < 6; i++) S[S_F_filt + i] += a * (F[i] - S[S_F_filt + i]);
    Py_RETURN_TRUE;
}

/* The composition frame's rotation seen from the TCP, R_tcp_F (nominal). */
static void frame_in_tcp(const double *P, const double *R_nom, double *R_F) {
    int mode = (int)P[P_frame_mode];
    if (mode == 0) mat3_mul_at(R_nom, P + P_R_I, R_F);        /* task: R_nom^T R_I */
    else if (mode == 1) memcpy(R_F, P + P_R_tcp_tool, 9 * sizeof(double)); /* tool */
    else for (int i = 0; i < 3; i++) for (int j = 0; j < 3; j++) R_F[3 * i + j] = R_nom[3 * j + i];
}

static double clampd(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* step(q, dq, R, p, J, nle, g, t_motion, now, residual_mode, backing) */
static PyObject *Kernel_step(Kernel *k, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 11) {
        PyErr_SetString(PyExc_TypeError,
                        "step(q, dq, R, p, J, nle, g, t_motion, now, residual_mode, backing)");
        return NULL;
    }
    if (k->n < 1) {
        PyErr_SetString(PyExc_RuntimeError, "step before set_trajectory");
        return NULL;
    }
    double q[7], dq[7], R[9], p[3], J[42], nle[7], g[7];
    if (read_array(args[0], q, 7, "q") < 0 || read_array(args[1], dq, 7, "dq") < 0 ||
        read_array(args[2], R, 9, "R") < 0 || read_array(args[3], p, 3, "p") < 0 ||
        read_array(args[4], J, 42, "J") < 0 || read_array(args[5], nle, 7, "nle") < 0 ||
        read_array(args[6], g, 7, "g") < 0)
        return NULL;
    double t = PyFloat_AsDouble(args[7]), now = PyFloat_AsDouble(args[8]);
    long mode = PyLong_AsLong(args[9]);
    int backing = PyObject_IsTrue(args[10]);
    if (PyErr_Occurred()) return NULL;
    const double *P = k->P;
    double *S = k->S, *O = k->O;

    /* --- nominal motion (Eq. 1; samples anchored once per latched anchor) --- */
    double p_nom[3], qn[4], R_nom[9];
    sample(k, t, p_nom, qn);
    quat_to_R(qn, R_nom);

    /* --- residual: projected in F at the TCP, masked, clamped, then slewed --- */
    double R_F[9], xi[6] = {0};
    frame_in_tcp(P, R_nom, R_F);
    if (mode == RES_PROJECT) {
        double Rr[9], tmp[9];
        mat3_mul(S + S_res_R, R_F, tmp);   /* R_res R_F */
        mat3_mul_at(R_F, tmp, Rr);         /* R_F^T R_res R_F */
        mat3t_vec(R_F, S + S_res_t, xi);   /* R_F^T t_res */
        so3_log(Rr, xi + 3);
        for (int i = 0; i < 6; i++) xi[i] *= P[P_res_mask + i];
        double nt = norm3(xi), nr = norm3(xi + 3);
        if (nt > P[P_res_max_m]) for (int i = 0; i < 3; i++) xi[i] *= P[P_res_max_m] / nt;
        if (nr > P[P_res_max_rad]) for (int i = 3; i < 6; i++) xi[i] *= P[P_res_max_rad] / nr;
        memcpy(S + S_last_res, xi, sizeof xi);
    } else if (mode == RES_HOLD) {
        memcpy(xi, S + S_last_res, sizeof xi);
    }
    int safe_stop = mode == RES_SAFE_STOP;
    if (safe_stop) {
        memset(xi, 0, sizeof xi);
    } else if (P[P_rate_t] >= 0.0) {
        double dt = isnan(S[S_t_last]) ? 0.001 : fmax(0.0, now - S[S_t_last]);
        S[S_t_last] = now;
        double *xa = S + S_xi_applied;
        for (int h = 0; h < 2; h++) {
            double d[3], r = h == 0 ? P[P_rate_t] : P[P_rate_r];
            for (int i = 0; i < 3; i++) d[i] = xi[3 * h + i] - xa[3 * h + i];
            double nd = norm3(d), stp = r * dt;
            for (int i = 0; i < 3; i++) xa[3 * h + i] += nd <= stp ? d[i] : d[i] * (stp / nd);
        }
        memcpy(xi, xa, sizeof xi);
    }
    double R_cmd[9], p_cmd[3];
    int any = 0;
    for (int i = 0; i < 6; i++) any |= xi[i] != 0.0;
    if (any) { /* T_nom (R_F E R_F^T, R_F xi_t) */
        double E[9], tmp[9], d[3];
        so3_exp(xi + 3, E);
        mat3_mul(R_F, E, tmp);
        mat3_mul_bt(tmp, R_F, E);
        mat3_mul(R_nom, E, R_cmd);
        mat3_vec(R_F, xi, d);
        mat3_vec(R_nom, d, d);
        for (int i = 0; i < 3; i++) p_cmd[i] = p_nom[i] + d[i];
    } else {
        memcpy(R_cmd, R_nom, sizeof R_cmd);
        memcpy(p_cmd, p_nom, sizeof p_cmd);
    }
    if (safe_stop && S[S_has_last_cmd] != 0.0) {
        memcpy(R_cmd, S + S_last_cmd_R, sizeof R_cmd);
        memcpy(p_cmd, S + S_last_cmd_p, sizeof p_cmd);
    }
    memcpy(S + S_last_cmd_R, R_cmd, sizeof R_cmd);
    memcpy(S + S_last_cmd_p, p_cmd, sizeof p_cmd);
    S[S_has_last_cmd] = 1.0;
    memcpy(S + S_last_nom_R, R_nom, sizeof R_nom);
    memcpy(S + S_last_nom_p, p_nom, sizeof p_nom);
    S[S_has_last_nom] = 1.0;

    /* --- wrench in the composition frame; admittance on its axes --- */
    double F_rel[6], F_F[6];
    for (int i = 0; i < 6; i++) F_rel[i] = S[S_F_filt + i] - S[S_F_bias + i];
    mat3t_vec(P + P_R_W_F, F_rel, F_F);
    mat3t_vec(P + P_R_W_F, F_rel + 3, F_F + 3);
    double *ax = S + S_adm_x, *av = S + S_adm_v;
    double x_full[6] = {0};
    if (P[P_adm_active] != 0.0) {
        double h = P[P_dt];
        for (int i = 0; i < 6; i++) {
            if (P[P_adm_axes + i] == 0.0) continue;
            double f = F_F[i], db = P[P_adm_db + i]; /* deadband (0 on force-target axes) */
            f = f > db ? f - db : (f < -db ? f + db : 0.0);
            double acc = (f + P[P_adm_Ft + i] - P[P_adm_D + i] * av[i] -
                          P[P_adm_K + i] * ax[i]) * P[P_adm_inv_m + i];
            double v = av[i] + acc * h, x = ax[i] + v * h, xm = P[P_adm_xmax + i];
            double c = fmin(fmax(x, -xm), xm);
            av[i] = c != x ? 0.0 : v;
            ax[i] = c;
            x_full[i] = c;
        }
        int moved = 0;
        for (int i = 0; i < 6; i++) moved |= x_full[i] != 0.0;
        if (moved) {
            double dp[3], wr[3], dR[9];
            mat3_vec(P + P_R_W_F, x_full, dp);
            mat3_vec(P + P_R_W_F, x_full + 3, wr);
            so3_exp(wr, dR);
            mat3_mul(dR, R_cmd, R_cmd);
            for (int i = 0; i < 3; i++) p_cmd[i] += dp[i];
        }
    }

    /* --- Cartesian impedance --- */
    double e[6], Rerr[9];
    for (int i = 0; i < 3; i++) e[i] = p_cmd[i] - p[i];
    mat3_mul_bt(R_cmd, R, Rerr);
    so3_log(Rerr, e + 3);
    double n = norm3(e);
    if (n > P[P_clip_m]) for (int i = 0; i < 3; i++) e[i] *= P[P_clip_m] / n;
    n = norm3(e + 3);
    if (n > P[P_clip_rad]) for (int i = 3; i < 6; i++) e[i] *= P[P_clip_rad] / n;
    /* --- tracking integral (friction, payload error), frozen in contact --- */
    double *IW = S + S_int_W;
    if (!(norm3(F_rel) > P[P_int_freeze])) {
        double eF[6], IF[6];
        const double *RF = P + P_R_W_F;
        mat3t_vec(RF, e, eF);
        mat3t_vec(RF, e + 3, eF + 3);
        mat3t_vec(RF, IW, IF);
        mat3t_vec(RF, IW + 3, IF + 3);
        for (int i = 0; i < 6; i++)
            IF[i] = clampd(IF[i] + P[P_int_gain + i] * eF[i] * P[P_dt], -P[P_int_max + i],
                           P[P_int_max + i]);
        mat3_vec(RF, IF, IW);
        mat3_vec(RF, IF + 3, IW + 3);
    }
    double v[6], vff[6], Fc[6];
    velocity(k, t, vff);
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int c = 0; c < 7; c++) s += J[7 * i + c] * dq[c];
        v[i] = s - (backing ? -vff[i] : vff[i]);
    }
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int j = 0; j < 6; j++) s += P[P_KW + 6 * i + j] * e[j] - P[P_DW + 6 * i + j] * v[j];
        Fc[i] = s + IW[i];
    }
    /* nullspace posture: N y = y - J^T JJt_inv J y */
    double y[7], Jy[6], Wy[6], tau[7];
    for (int c = 0; c < 7; c++)
        y[c] = P[P_k_ns] * (P[P_q_ns + c] - q[c]) - P[P_d_ns] * dq[c];
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int c = 0; c < 7; c++) s += J[7 * i + c] * y[c];
        Jy[i] = s;
    }
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int j = 0; j < 6; j++) s += S[S_JJt_inv + 6 * i + j] * Jy[j];
        Wy[i] = s;
    }
    for (int c = 0; c < 7; c++) {
        double s = 0.0;
        for (int i = 0; i < 6; i++) s += J[7 * i + c] * (Fc[i] - Wy[i]);
        tau[c] = s + nle[c] + y[c];
    }

    /* --- torque safety: rate limit on the user torque, saturation of the total --- */
    double user[7], total[7], sum = 0.0;
    int sat = 0;
    for (int c = 0; c < 7; c++) {
        user[c] = tau[c] - g[c];
        sum += user[c];
    }
    if (!isfinite(sum)) memcpy(user, S + S_last_user, sizeof user); /* hold the last safe */
    for (int c = 0; c < 7; c++) {
        double lu = S[S_last_user + c], d = P[P_dtau_max], tm = P[P_tau_max + c];
        double u = clampd(user[c], lu - d, lu + d);
        sat |= u != user[c];
        double tt = clampd(u + g[c], -tm, tm);
        sat |= tt != u + g[c];
        total[c] = tt;
        S[S_last_user + c] = tt - g[c];
    }

    /* --- outputs: log row, guard inputs --- */
    memcpy(O + O_p_cmd, p_cmd, sizeof p_cmd);
    memcpy(O + O_p_meas, p, sizeof p);
    memcpy(O + O_rot_err, e + 3, 3 * sizeof(double));
    memcpy(O + O_F_rel, F_rel, sizeof F_rel);
    memcpy(O + O_xi, xi, sizeof xi);
    memcpy(O + O_adm, x_full, sizeof x_full);
    memcpy(O + O_tau, total, sizeof total);
    memcpy(O + O_F_F, F_F, sizeof F_F);
    const double *z = P + P_z_I, *pI = P + P_p_W_I, *tt = P + P_t_tcp_tool;
    double tool[3], tool_nom[3];
    mat3_vec(R, P + P_t_tool_meas, tool); /* where the part is now (tactile) */
    mat3_vec(R_nom, tt, tool_nom);
    double prog = 0.0, prog_nom = 0.0;
    for (int i = 0; i < 3; i++) {
        prog += z[i] * (p[i] + tool[i] - pI[i]);
        prog_nom += z[i] * (p_nom[i] + tool_nom[i] - pI[i]);
    }
    O[O_progress] = prog;
    O[O_lag] = prog_nom - prog;
    double dpn[3] = {p_nom[0] - p[0], p_nom[1] - p[1], p_nom[2] - p[2]};
    O[O_pose_err] = norm3(dpn);
    O[O_fmag] = norm3(F_rel);
    memcpy(O + O_p_nom, p_nom, sizeof p_nom);
    memcpy(O + O_R_cmd, R_cmd, sizeof R_cmd);
    memcpy(O + O_R_nom, R_nom, sizeof R_nom);
    O[O_saturated] = sat;
    double margin = INFINITY; /* distance of the nearest joint to its limit */
    for (int c = 0; c < 7; c++) {
        margin = fmin(margin, fmin(q[c] - P[P_q_min + c], P[P_q_max + c] - q[c]));
    }
    O[O_joint_margin] = margin;
    memcpy(O + O_integral, IW, 6 * sizeof(double));
    Py_RETURN_NONE;
}

static PyMethodDef Kernel_methods[] = {
    {"set_trajectory", (PyCFunction)Kernel_set_trajectory, METH_VARARGS,
     "set_trajectory(times, pos, quat, inv_dt, dp, theta, a_coef, v, w)"},
    {"sense", (PyCFunction)(void (*)(void))Kernel_sense, METH_FASTCALL,
     "sense(J, tau_ext) -> False when the sample was non-finite (dropped)"},
    {"step", (PyCFunction)(void (*)(void))Kernel_step, METH_FASTCALL,
     "step(q, dq, R, p, J, nle, g, t_motion, now, residual_mode, backing)"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "costream_runtime._tick.Kernel",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Kernel(params, state, out): the compiled control tick on three float64 arrays",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_methods = Kernel_methods,
};

static int add_layout(PyObject *d, const char *name, int off, int n) {
    PyObject *v = Py_BuildValue("(ii)", off, n);
    int r = v ? PyDict_SetItemString(d, name, v) : -1;
    Py_XDECREF(v);
    return r;
}

static struct PyModuleDef tick_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_tick",
    .m_doc = "The compiled 1 kHz control tick.",
    .m_size = -1,
};

PyMODINIT_FUNC PyInit__tick(void) {
    if (PyType_Ready(&KernelType) < 0) return NULL;
    PyObject *m = PyModule_Create(&tick_module);
    if (!m) return NULL;
    PyObject *lay = PyDict_New(), *lp = PyDict_New(), *ls = PyDict_New(), *lo = PyDict_New();
    if (!lay || !lp || !ls || !lo) return NULL;
#define ADD_P(name, n) if (add_layout(lp, #name, P_##name, n) < 0) return NULL;
#define ADD_S(name, n) if (add_layout(ls, #name, S_##name, n) < 0) return NULL;
#define ADD_O(name, n) if (add_layout(lo, #name, O_##name, n) < 0) return NULL;
    PARAMS(ADD_P)
    STATE(ADD_S)
    OUT(ADD_O)
    PyDict_SetItemString(lay, "params", lp);
    PyDict_SetItemString(lay, "state", ls);
    PyDict_SetItemString(lay, "out", lo);
    Py_DECREF(lp); Py_DECREF(ls); Py_DECREF(lo);
    PyModule_AddIntConstant(m, "RES_ZERO", RES_ZERO);
    PyModule_AddIntConstant(m, "RES_PROJECT", RES_PROJECT);
    PyModule_AddIntConstant(m, "RES_HOLD", RES_HOLD);
    PyModule_AddIntConstant(m, "RES_SAFE_STOP", RES_SAFE_STOP);
    if (PyModule_AddObject(m, "LAYOUT", lay) < 0) return NULL;
    Py_INCREF(&KernelType);
    if (PyModule_AddObject(m, "Kernel", (PyObject *)&KernelType) < 0) return NULL;
    return m;
}
