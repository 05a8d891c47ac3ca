/*
 * costream_runtime.tactile._nfsample — NormalFlow's per-iteration sampling, compiled.
 *
 * The same computation as the Python reference (`_sample_python` in normalflow.py), for
 * each reference sample i (q_i in mm, sensor frame):
 *
 *   p_i     = R q_i + t                                   (warped point, mm)
 *   c, r    = p_x / s + (W - 1) / 2,  p_y / s + (H - 1) / 2  (pixel column, row)
 *   inside  = 0 <= c <= W - 1  and  0 <= r <= H - 1
 *   c, r    clipped to [0, W - 1.000001] x [0, H - 1.000001]; c0 = floor c, r0 = floor r
 *   w_k     bilinear weights of the four pixels (r0 | r0 + 1, c0 | c0 + 1)
 *   shared  = inside and sum_k w_k mask_k > 0.5
 *   n_i     = sum_k w_k N_k      (the normal map, float32 or float64, interpolated)
 *   d_i     = sum_k w_k D_k      (the depth map, when one is given; else depth_out is
 *                                 left as it was)
 *
 * Everything is accumulated in double. The arrays are passed through the buffer protocol
 * (C-contiguous; no numpy headers): q (n, 3) float64, R (9,) float64 row-major, t (3,),
 * the normal map (H, W, 3) 'f' or 'd', the mask (H, W) bool/uint8, the depth map (H, W)
 * float64 or None; outputs p (n, 3), normals (n, 3), depth (n,) float64 and shared (n,)
 * bool, written in place. Returns the number of shared samples.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

typedef struct {
    Py_buffer b;
    int held;
} Buf;

static void release(Buf *x) {
    if (x->held) PyBuffer_Release(&x->b);
    x->held = 0;
}

/* A C-contiguous buffer of `count` items of one of the formats in `formats`. */
static int get(PyObject *obj, Buf *x, const char *name, const char *formats, Py_ssize_t count,
               int writable) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &x->b, flags) < 0) return -1;
    x->held = 1;
    const char *f = x->b.format ? x->b.format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    if (strlen(f) != 1 || !strchr(formats, f[0])) {
        PyErr_Format(PyExc_TypeError, "%s: unsupported item format '%s' (want one of '%s')",
                     name, x->b.format, formats);
        return -1;
    }
    if (x->b.len / x->b.itemsize != count) {
        PyErr_Format(PyExc_ValueError, "%s: %zd items, expected %zd", name,
                     x->b.len / x->b.itemsize, count);
        return -1;
    }
    return 0;
}

static char fmt(const Buf *x) {
    const char *f = x->b.format ? x->b.format : "B";
    return (f[0] == '<' || f[0] == '=' || f[0] == '@') ? f[1] : f[0];
}

static PyObject *sample(PyObject *self, PyObject *args) {
    PyObject *oq, *oR, *ot, *oN, *oM, *oD, *op, *on, *od, *os;
    Py_ssize_t H, W;
    double inv_s;
    if (!PyArg_ParseTuple(args, "OOOOOOnndOOOO", &oq, &oR, &ot, &oN, &oM, &oD, &H, &W, &inv_s,
                          &op, &on, &od, &os))
        return NULL;
    if (H < 2 || W < 2) {
        PyErr_SetString(PyExc_ValueError, "the image must be at least 2 x 2 pixels");
        return NULL;
    }
    Buf q = {0}, R = {0}, t = {0}, N = {0}, M = {0}, D = {0}, P = {0}, NO = {0}, DO = {0},
        S = {0};
    PyObject *result = NULL;
    Py_ssize_t n;
    if (PyObject_GetBuffer(oq, &q.b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) goto done;
    q.held = 1;
    n = q.b.len / q.b.itemsize / 3;
    release(&q);
    if (get(oq, &q, "q", "d", 3 * n, 0) || get(oR, &R, "R", "d", 9, 0) ||
        get(ot, &t, "t", "d", 3, 0) || get(oN, &N, "normal", "fd", H * W * 3, 0) ||
        get(oM, &M, "mask", "?Bb", H * W, 0) || get(op, &P, "p_out", "d", 3 * n, 1) ||
        get(on, &NO, "normal_out", "d", 3 * n, 1) || get(od, &DO, "depth_out", "d", n, 1) ||
        get(os, &S, "shared_out", "?Bb", n, 1))
        goto done;
    if (oD != Py_None && get(oD, &D, "depth", "d", H * W, 0)) goto done;
    {
        const double *qd = q.b.buf, *Rd = R.b.buf, *td = t.b.buf;
        const unsigned char *mk = M.b.buf;
        const int nf32 = fmt(&N) == 'f';
        const float *Nf = N.b.buf;
        const double *Nd = N.b.buf;
        const double *Dd = D.held ? D.b.buf : NULL;
        double *pd = P.b.buf, *no = NO.b.buf, *dout = DO.b.buf;
        unsigned char *sh = S.b.buf;
        const double cx = 0.5 * (double)(W - 1), cy = 0.5 * (double)(H - 1);
        const double cmax = (double)(W - 1) - 1e-6, rmax = (double)(H - 1) - 1e-6;
        long shared = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *qi = qd + 3 * i;
            double px = Rd[0] * qi[0] + Rd[1] * qi[1] + Rd[2] * qi[2] + td[0];
            double py = Rd[3] * qi[0] + Rd[4] * qi[1] + Rd[5] * qi[2] + td[1];
            double pz = Rd[6] * qi[0] + Rd[7] * qi[1] + Rd[8] * qi[2] + td[2];
            pd[3 * i] = px, pd[3 * i + 1] = py, pd[3 * i + 2] = pz;
            double c = px * inv_s + cx, r = py * inv_s + cy;
            int inside = c >= 0.0 && c <= (double)(W - 1) && r >= 0.0 && r <= (double)(H - 1);
            c = c < 0.0 ? 0.0 : (c > cmax ? cmax : c);
            r = r < 0.0 ? 0.0 : (r > rmax ? rmax : r);
            if (c != c || r != r) c = 0.0, r = 0.0, inside = 0; /* NaN pose: never shared */
            Py_ssize_t c0 = (Py_ssize_t)c, r0 = (Py_ssize_t)r;
            double fc = c - (double)c0, fr = r - (double)r0;
            Py_ssize_t k[4] = {r0 * W + c0, r0 * W + c0 + 1, (r0 + 1) * W + c0,
                               (r0 + 1) * W + c0 + 1};
            double w[4] = {(1.0 - fc) * (1.0 - fr), fc * (1.0 - fr), (1.0 - fc) * fr, fc * fr};
            double m = 0.0, nx = 0.0, ny = 0.0, nz = 0.0, dd = 0.0;
            for (int j = 0; j < 4; j++) {
                Py_ssize_t a = k[j];
                m += mk[a] ? w[j] : 0.0;
                if (nf32) {
                    nx += w[j] * (double)Nf[3 * a];
                    ny += w[j] * (double)Nf[3 * a + 1];
                    nz += w[j] * (double)Nf[3 * a + 2];
                } else {
                    nx += w[j] * Nd[3 * a];
                    ny += w[j] * Nd[3 * a + 1];
                    nz += w[j] * Nd[3 * a + 2];
                }
                if (Dd) dd += w[j] * Dd[a];
            }
            no[3 * i] = nx, no[3 * i + 1] = ny, no[3 * i + 2] = nz;
            if (Dd) dout[i] = dd; /* as the reference: depth_out untouched without a depth */
            sh[i] = (unsigned char)(inside && m > 0.5);
            shared += sh[i];
        }
        result = PyLong_FromLong(shared);
    }
done:
    release(&q), release(&R), release(&t), release(&N), release(&M), release(&D);
    release(&P), release(&NO), release(&DO), release(&S);
    return result;
}

static PyMethodDef methods[] = {
    {"sample", sample, METH_VARARGS,
     "sample(q, R, t, normal, mask, depth_or_None, H, W, inv_s, p_out, normal_out, depth_out, "
     "shared_out) -> number of shared samples"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_nfsample", "NormalFlow's bilinear sampling, compiled.", -1, methods,
    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__nfsample(void) { return PyModule_Create(&module); }
