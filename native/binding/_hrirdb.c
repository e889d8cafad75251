/* _hrirdb.c — the CPython binding of hrirdb, on the limited API (abi3, 3.11+).
 *
 * Modelled on CPython's Modules/xxlimited.c: module state, multi-phase init,
 * a heap type. Arrays cross through the buffer protocol (no numpy C API):
 * the caller passes C-contiguous float32 / float64 / int64 buffers, output
 * buffers included, and every shape is checked here. The GIL is released
 * around builds and look-ups. Errors: ValueError for bad arguments, OSError
 * for the file system, FormatError (a ValueError) for a bad DB file, with the
 * native status code as args[1].
 */
#ifndef Py_LIMITED_API
#define Py_LIMITED_API 0x030B0000
#endif
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "hrirdb.h"
#include "frame.h"
#include "update.h"

typedef struct {
    PyObject *db_type;
    PyObject *format_error;
    PyObject *cancelled;
} module_state;

typedef struct {
    PyObject_HEAD
    hrirdb *db;
} DBObject;

static module_state *state_of(PyObject *module) { return PyModule_GetState(module); }

/* --- parameters ------------------------------------------------------- */

typedef struct {
    const char *name;
    char kind; /* 'u' uint32, 'U' uint64, 'd' double */
    size_t offset;
} field;

static const field FIELDS[] = {
    {"grid", 'u', offsetof(hrirdb_params, grid)},
    {"pixels", 'u', offsetof(hrirdb_params, pixels)},
    {"samples", 'u', offsetof(hrirdb_params, samples)},
    {"view_bins", 'u', offsetof(hrirdb_params, view_bins)},
    {"light_bins", 'u', offsetof(hrirdb_params, light_bins)},
    {"max_strands", 'u', offsetof(hrirdb_params, max_strands)},
    {"seed", 'U', offsetof(hrirdb_params, seed)},
    {"sigma_min", 'd', offsetof(hrirdb_params, sigma_min)},
    {"sigma_max", 'd', offsetof(hrirdb_params, sigma_max)},
    {"c_alpha", 'd', offsetof(hrirdb_params, c_alpha)},
    {"k_diffuse", 'd', offsetof(hrirdb_params, k_diffuse)},
    {"k_specular", 'd', offsetof(hrirdb_params, k_specular)},
    {"phong_exponent", 'd', offsetof(hrirdb_params, phong_exponent)},
    {"epsilon", 'd', offsetof(hrirdb_params, epsilon)},
    {"smooth_ratio", 'd', offsetof(hrirdb_params, smooth_ratio)},
};
#define NFIELDS (sizeof FIELDS / sizeof *FIELDS)

static PyObject *params_to_dict(const hrirdb_params *p)
{
    PyObject *d = PyDict_New();
    if (!d)
        return NULL;
    for (size_t i = 0; i < NFIELDS; ++i) {
        const char *at = (const char *)p + FIELDS[i].offset;
        PyObject *v;
        if (FIELDS[i].kind == 'u')
            v = PyLong_FromUnsignedLong(*(const uint32_t *)at);
        else if (FIELDS[i].kind == 'U')
            v = PyLong_FromUnsignedLongLong(*(const uint64_t *)at);
        else
            v = PyFloat_FromDouble(*(const double *)at);
        if (!v || PyDict_SetItemString(d, FIELDS[i].name, v) < 0) {
            Py_XDECREF(v);
            Py_DECREF(d);
            return NULL;
        }
        Py_DECREF(v);
    }
    return d;
}

/* Defaults, overridden by the dict's entries; unknown keys are an error. */
static int params_from_dict(PyObject *d, hrirdb_params *p)
{
    hrirdb_params_default(p);
    if (d == NULL || d == Py_None)
        return 0;
    if (!PyDict_Check(d)) {
        PyErr_SetString(PyExc_TypeError, "params must be a dict");
        return -1;
    }
    Py_ssize_t pos = 0;
    PyObject *key, *value;
    while (PyDict_Next(d, &pos, &key, &value)) {
        const char *name = PyUnicode_Check(key) ? PyUnicode_AsUTF8AndSize(key, NULL) : NULL;
        if (!name) {
            PyErr_Clear();
            PyErr_SetString(PyExc_ValueError, "params keys must be strings");
            return -1;
        }
        size_t i = 0;
        while (i < NFIELDS && strcmp(FIELDS[i].name, name) != 0)
            ++i;
        if (i == NFIELDS) {
            PyErr_Format(PyExc_ValueError, "unknown DB parameter %R", key);
            return -1;
        }
        char *at = (char *)p + FIELDS[i].offset;
        if (FIELDS[i].kind == 'd') {
            const double v = PyFloat_AsDouble(value);
            if (v == -1.0 && PyErr_Occurred())
                return -1;
            *(double *)at = v;
        } else {
            if (!PyLong_Check(value)) {
                PyErr_Format(PyExc_ValueError, "DB parameter %s must be an int", name);
                return -1;
            }
            const unsigned long long v = PyLong_AsUnsignedLongLong(value);
            if (PyErr_Occurred() || (FIELDS[i].kind == 'u' && v > 0xffffffffull)) {
                PyErr_Clear();
                PyErr_Format(PyExc_ValueError, "DB parameter %s = %R is out of range", name,
                             value);
                return -1;
            }
            if (FIELDS[i].kind == 'u')
                *(uint32_t *)at = (uint32_t)v;
            else
                *(uint64_t *)at = (uint64_t)v;
        }
    }
    return 0;
}

/* --- errors ------------------------------------------------------------ */

static PyObject *raise_status(PyObject *module, const hrirdb_error *err)
{
    module_state *st = state_of(module);
    PyObject *type;
    switch (err->code) {
    case HRIRDB_EINVAL:
        type = PyExc_ValueError;
        break;
    case HRIRDB_ENOMEM:
        return PyErr_NoMemory();
    case HRIRDB_EIO:
        type = PyExc_OSError;
        break;
    case HRIRDB_ECANCELLED:
        type = st->cancelled;
        break;
    case HRIRDB_ESTATE:
        type = PyExc_RuntimeError;
        break;
    default:
        type = st->format_error;
    }
    if (type != st->format_error) {
        PyErr_SetString(type, err->message);
        return NULL;
    }
    PyObject *args = Py_BuildValue("(si)", err->message, err->code);
    if (args) {
        PyErr_SetObject(type, args);
        Py_DECREF(args);
    }
    return NULL;
}

/* --- buffers ----------------------------------------------------------- */

/* The buffer holds items of `kind`, or ValueError naming it (and the buffer released). */
static int check_kind(Py_buffer *view, const char *name, char kind)
{
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@')
        ++fmt;
    const Py_ssize_t size = kind == 'f' ? 4 : (kind == 'B' ? 1 : 8);
    if (view->itemsize == size && fmt[1] == '\0' &&
        (fmt[0] == kind || (kind == 'q' && fmt[0] == 'l' && size == sizeof(long))))
        return 0;
    PyErr_Format(PyExc_ValueError, "%s must hold %s, not format '%s'", name,
                 kind == 'f' ? "float32" : (kind == 'd' ? "float64" : (kind == 'B' ? "uint8" : "int64")),
                 view->format ? view->format : "B");
    PyBuffer_Release(view);
    return -1;
}

/* Get a C-contiguous buffer of `kind` ('f' float32, 'd' float64, 'q' int64, 'B' uint8)
 * with `ndim` dimensions; shape[i] < 0 means any. */
static int get_array(PyObject *obj, Py_buffer *view, const char *name, char kind,
                     int writable, int ndim, const Py_ssize_t *shape)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous%s array", name,
                     writable ? " writable" : "");
        return -1;
    }
    if (check_kind(view, name, kind) < 0)
        return -1;
    if (view->ndim != ndim) {
        PyErr_Format(PyExc_ValueError, "%s must have %d dimensions, not %d", name, ndim,
                     view->ndim);
        PyBuffer_Release(view);
        return -1;
    }
    for (int i = 0; i < ndim; ++i)
        if (shape[i] >= 0 && view->shape[i] != shape[i]) {
            PyErr_Format(PyExc_ValueError, "%s has %zd along axis %d; expected %zd", name,
                         view->shape[i], i, shape[i]);
            PyBuffer_Release(view);
            return -1;
        }
    return 0;
}

static int all_finite_f(const Py_buffer *v, const char *name)
{
    const float *x = v->buf;
    const Py_ssize_t n = v->len / 4;
    for (Py_ssize_t i = 0; i < n; ++i)
        if (!isfinite(x[i])) {
            PyErr_Format(PyExc_ValueError, "%s holds NaN or Inf (element %zd)", name, i);
            return 0;
        }
    return 1;
}

/* --- the DB type --------------------------------------------------------- */

static PyObject *wrap_db(PyObject *module, hrirdb *db)
{
    module_state *st = state_of(module);
    PyTypeObject *tp = (PyTypeObject *)st->db_type;
    allocfunc alloc = (allocfunc)PyType_GetSlot(tp, Py_tp_alloc);
    DBObject *self = (DBObject *)alloc(tp, 0);
    if (!self) {
        hrirdb_release(db);
        return NULL;
    }
    self->db = db;
    return (PyObject *)self;
}

static void db_dealloc(PyObject *op)
{
    DBObject *self = (DBObject *)op;
    PyTypeObject *tp = Py_TYPE(op);
    hrirdb_release(self->db);
    self->db = NULL;
    freefunc tp_free = (freefunc)PyType_GetSlot(tp, Py_tp_free);
    tp_free(op);
    Py_DECREF(tp);
}

static PyObject *module_of(PyObject *self) { return PyType_GetModule(Py_TYPE(self)); }

static PyObject *db_params(PyObject *self, PyObject *unused)
{
    (void)unused;
    return params_to_dict(hrirdb_get_params(((DBObject *)self)->db));
}

static PyObject *db_save(PyObject *self, PyObject *arg)
{
    PyObject *bytes = NULL;
    if (!PyUnicode_FSConverter(arg, &bytes))
        return NULL;
    hrirdb_error err;
    int rc;
    const char *path = PyBytes_AsString(bytes);
    Py_BEGIN_ALLOW_THREADS
    rc = hrirdb_save(((DBObject *)self)->db, path, &err);
    Py_END_ALLOW_THREADS
    Py_DECREF(bytes);
    if (rc)
        return raise_status(module_of(self), &err);
    Py_RETURN_NONE;
}

/* copy_features(out f32[S,3]), copy_sigma(out f32[S]), copy_records(out
 * f32[S,V,L,2,P]), copy_weights(out f32[3]): copies for the Python side. */
static PyObject *copy_out(PyObject *self, PyObject *arg, int which)
{
    const hrirdb *db = ((DBObject *)self)->db;
    const hrirdb_params *p = hrirdb_get_params(db);
    const Py_ssize_t S = p->samples;
    Py_ssize_t shape[5] = {S, p->view_bins, p->light_bins, 2, p->pixels};
    Py_ssize_t fshape[2] = {S, 3}, three = 3;
    const char *names[] = {"features", "sigma", "records", "weights"};
    const int ndims[] = {2, 1, 5, 1};
    const Py_ssize_t *shapes[] = {fshape, &shape[0], shape, &three};
    Py_buffer v;
    if (get_array(arg, &v, names[which], 'f', 1, ndims[which], shapes[which]) < 0)
        return NULL;
    const float *src = which == 0 ? hrirdb_features(db)
                       : which == 1 ? hrirdb_sigma(db)
                       : which == 2 ? hrirdb_records(db)
                                    : hrirdb_feature_weights(db);
    memcpy(v.buf, src, (size_t)v.len);
    PyBuffer_Release(&v);
    Py_RETURN_NONE;
}

static PyObject *db_copy_features(PyObject *s, PyObject *a) { return copy_out(s, a, 0); }
static PyObject *db_copy_sigma(PyObject *s, PyObject *a) { return copy_out(s, a, 1); }
static PyObject *db_copy_records(PyObject *s, PyObject *a) { return copy_out(s, a, 2); }
static PyObject *db_copy_weights(PyObject *s, PyObject *a) { return copy_out(s, a, 3); }

static PyObject *db_info(PyObject *self, PyObject *unused)
{
    (void)unused;
    const hrirdb *db = ((DBObject *)self)->db;
    return Py_BuildValue("{sKsK}", "checksum", (unsigned long long)hrirdb_checksum(db),
                         "build_steps", (unsigned long long)hrirdb_build_steps(db));
}

/* nearest(tau f32[n,3], out i64[n], threads=0) */
static PyObject *db_nearest(PyObject *self, PyObject *args)
{
    PyObject *otau, *oout;
    int threads = 0;
    if (!PyArg_ParseTuple(args, "OO|i:nearest", &otau, &oout, &threads))
        return NULL;
    Py_buffer tau, out;
    Py_ssize_t s3[2] = {-1, 3};
    if (get_array(otau, &tau, "tau", 'f', 0, 2, s3) < 0)
        return NULL;
    Py_ssize_t sn[1] = {tau.shape[0]};
    if (get_array(oout, &out, "out", 'q', 1, 1, sn) < 0) {
        PyBuffer_Release(&tau);
        return NULL;
    }
    PyObject *result = NULL;
    if (all_finite_f(&tau, "tau")) {
        hrirdb_error err;
        int rc;
        Py_BEGIN_ALLOW_THREADS
        rc = hrirdb_nearest(((DBObject *)self)->db, (size_t)sn[0], tau.buf, threads, out.buf, &err);
        Py_END_ALLOW_THREADS
        if (rc)
            raise_status(module_of(self), &err);
        else
            result = Py_NewRef(Py_None);
    }
    PyBuffer_Release(&tau);
    PyBuffer_Release(&out);
    return result;
}

/* lookup(tau f32[n,3], phi_v f32[n], phi_l f32[n], out_e f32[n,P],
 *        out_alpha f32[n,P], mode=0, threads=0) */
static PyObject *db_lookup(PyObject *self, PyObject *args)
{
    PyObject *o[5];
    int mode = 0, threads = 0;
    if (!PyArg_ParseTuple(args, "OOOOO|ii:lookup", &o[0], &o[1], &o[2], &o[3], &o[4], &mode,
                          &threads))
        return NULL;
    const hrirdb *db = ((DBObject *)self)->db;
    const Py_ssize_t P = hrirdb_get_params(db)->pixels;
    Py_buffer v[5];
    Py_ssize_t s3[2] = {-1, 3};
    int got = 0;
    PyObject *result = NULL;
    if (get_array(o[0], &v[0], "tau", 'f', 0, 2, s3) < 0)
        return NULL;
    got = 1;
    const Py_ssize_t n = v[0].shape[0];
    Py_ssize_t sn[1] = {n}, snp[2] = {n, P};
    const char *names[] = {"tau", "phi_v", "phi_l", "out_e", "out_alpha"};
    for (; got < 5; ++got)
        if (get_array(o[got], &v[got], names[got], 'f', got >= 3, got >= 3 ? 2 : 1,
                      got >= 3 ? snp : sn) < 0)
            goto done;
    if (!all_finite_f(&v[0], "tau") || !all_finite_f(&v[1], "phi_v") ||
        !all_finite_f(&v[2], "phi_l"))
        goto done;
    hrirdb_error err;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = hrirdb_lookup(db, (size_t)n, v[0].buf, v[1].buf, v[2].buf, mode, threads, v[3].buf,
                       v[4].buf, &err);
    Py_END_ALLOW_THREADS
    if (rc)
        raise_status(module_of(self), &err);
    else
        result = Py_NewRef(Py_None);
done:
    for (int i = 0; i < got; ++i)
        PyBuffer_Release(&v[i]);
    return result;
}

/* neighbours(tau f32[n,3], out_ids i64[n,4], out_weights f64[n,4], threads=0) */
static PyObject *db_neighbours(PyObject *self, PyObject *args)
{
    PyObject *o[3];
    int threads = 0;
    if (!PyArg_ParseTuple(args, "OOO|i:neighbours", &o[0], &o[1], &o[2], &threads))
        return NULL;
    Py_buffer v[3];
    Py_ssize_t s3[2] = {-1, 3};
    if (get_array(o[0], &v[0], "tau", 'f', 0, 2, s3) < 0)
        return NULL;
    Py_ssize_t s4[2] = {v[0].shape[0], 4};
    int got = 1;
    PyObject *result = NULL;
    if (get_array(o[1], &v[1], "out_ids", 'q', 1, 2, s4) < 0)
        goto done;
    got = 2;
    if (get_array(o[2], &v[2], "out_weights", 'd', 1, 2, s4) < 0)
        goto done;
    got = 3;
    if (!all_finite_f(&v[0], "tau"))
        goto done;
    hrirdb_error err;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = hrirdb_neighbours(((DBObject *)self)->db, (size_t)s4[0], v[0].buf, threads, v[1].buf,
                           v[2].buf, &err);
    Py_END_ALLOW_THREADS
    if (rc)
        raise_status(module_of(self), &err);
    else
        result = Py_NewRef(Py_None);
done:
    for (int i = 0; i < got; ++i)
        PyBuffer_Release(&v[i]);
    return result;
}

/* blend(ids i64[n,4], weights f64[n,4], phi_v f32[n], phi_l f32[n], out_e f32[n,P],
 *       out_alpha f32[n,P], threads=0) */
static PyObject *db_blend(PyObject *self, PyObject *args)
{
    PyObject *o[6];
    int threads = 0;
    if (!PyArg_ParseTuple(args, "OOOOOO|i:blend", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &threads))
        return NULL;
    const hrirdb *db = ((DBObject *)self)->db;
    const Py_ssize_t P = hrirdb_get_params(db)->pixels;
    Py_buffer v[6];
    Py_ssize_t s4[2] = {-1, 4};
    if (get_array(o[0], &v[0], "ids", 'q', 0, 2, s4) < 0)
        return NULL;
    const Py_ssize_t n = v[0].shape[0];
    Py_ssize_t sn4[2] = {n, 4}, sn[1] = {n}, snp[2] = {n, P};
    const char *names[] = {"ids", "weights", "phi_v", "phi_l", "out_e", "out_alpha"};
    const char kinds[] = {'q', 'd', 'f', 'f', 'f', 'f'};
    const Py_ssize_t *shapes[] = {sn4, sn4, sn, sn, snp, snp};
    int got = 1;
    PyObject *result = NULL;
    for (; got < 6; ++got)
        if (get_array(o[got], &v[got], names[got], kinds[got], got >= 4, got == 2 || got == 3 ? 1 : 2,
                      shapes[got]) < 0)
            goto done;
    hrirdb_error err;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = hrirdb_blend(db, (size_t)n, v[0].buf, v[1].buf, v[2].buf, v[3].buf, threads, v[4].buf,
                      v[5].buf, &err);
    Py_END_ALLOW_THREADS
    if (rc)
        raise_status(module_of(self), &err);
    else
        result = Py_NewRef(Py_None);
done:
    for (int i = 0; i < got; ++i)
        PyBuffer_Release(&v[i]);
    return result;
}


/* --- the on-line update (update.h) ---------------------------------------- */

/* The update's arrays by keyword: where each goes in satf_update (input) or
 * satf_update_maps (output) and how many elements it holds, per sector, per
 * HSV or per texel, times `width` (trailing axes flattened by the caller). */
typedef struct {
    const char *name;
    char kind;     /* get_array's */
    char per;      /* 's' sector, 'h' HSV, 'c' cluster, 'm' texel of the atlas */
    int width;     /* elements per sector, HSV or texel */
    int output;    /* 1: in satf_update_maps, written */
    int optional;  /* 1: may be None or left out */
    size_t offset;
} update_array;

static const update_array UPDATE_ARRAYS[] = {
    {"centres", 'd', 's', 3, 0, 0, offsetof(satf_update, centres)},
    {"e_s", 'd', 's', 3, 0, 0, offsetof(satf_update, e_s)},
    {"e_t", 'd', 's', 3, 0, 0, offsetof(satf_update, e_t)},
    {"sector_ids", 'q', 's', HRIRDB_KMAX, 0, 0, offsetof(satf_update, sector_ids)},
    {"sector_w", 'd', 's', HRIRDB_KMAX, 0, 0, offsetof(satf_update, sector_w)},
    {"mean_ids", 'q', 'h', HRIRDB_KMAX, 0, 0, offsetof(satf_update, mean_ids)},
    {"mean_w", 'd', 'h', HRIRDB_KMAX, 0, 0, offsetof(satf_update, mean_w)},
    {"dtau2", 'd', 'h', 1, 0, 0, offsetof(satf_update, dtau2)},
    {"texel", 'q', 'h', 1, 0, 0, offsetof(satf_update, texel)},
    {"world_lit", 'd', 's', 1, 0, 1, offsetof(satf_update, world_lit)},
    {"skip", 'B', 'c', 1, 0, 1, offsetof(satf_update, skip)},
    {"level", 'B', 'c', 1, 0, 1, offsetof(satf_update, level)},
    {"alpha", 'f', 'm', 1, 1, 0, offsetof(satf_update_maps, alpha)},
    {"shadow", 'f', 'm', 1, 1, 1, offsetof(satf_update_maps, shadow)},
    {"world", 'f', 'm', 1, 1, 1, offsetof(satf_update_maps, world)},
    {"uniform", 'B', 'h', 1, 1, 1, offsetof(satf_update_maps, uniform)},
};
#define N_UPDATE_ARRAYS (sizeof UPDATE_ARRAYS / sizeof *UPDATE_ARRAYS)
#define UPDATE_BUFFERS (N_UPDATE_ARRAYS + 2 * SATF_UPDATE_MAX_LIGHTS)

/* One array as a flat buffer of exactly `n` elements of its kind (any shape). */
static int get_flat(PyObject *obj, Py_buffer *b, const char *name, char kind, int writable, Py_ssize_t n)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, b, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous%s array", name, writable ? " writable" : "");
        return -1;
    }
    if (check_kind(b, name, kind) < 0)
        return -1;
    if (b->len / b->itemsize != n) {
        PyErr_Format(PyExc_ValueError, "%s holds %zd elements; expected %zd", name, b->len / b->itemsize, n);
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

/* An output map: a float32 array of the texels (stride 1), or (array, channel)
 * with `stride` floats a texel (an RGBA image's pixels); *map at its channel. */
static int get_map(PyObject *obj, Py_buffer *b, const char *name, Py_ssize_t texels, int64_t stride, float **map)
{
    long channel = 0;
    PyObject *array = obj;
    if (PyTuple_Check(obj)) {
        if (!PyArg_ParseTuple(obj, "Ol", &array, &channel) || channel < 0 || channel >= stride) {
            PyErr_Clear();
            PyErr_Format(PyExc_ValueError, "%s must be an array or (array, channel) with channel in 0..%lld", name,
                         (long long)stride - 1);
            return -1;
        }
    } else if (stride != 1) {
        PyErr_Format(PyExc_ValueError, "%s: with stride %lld give (array, channel)", name, (long long)stride);
        return -1;
    }
    if (get_flat(array, b, name, 'f', 1, texels * (Py_ssize_t)stride) < 0)
        return -1;
    *map = (float *)b->buf + channel;
    return 0;
}

static int get_source(PyObject *obj, satf_update_source *s, const char *name)
{
    if (!PyArg_ParseTuple(obj, "i(ddd)", &s->from_point, &s->at[0], &s->at[1], &s->at[2])) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "%s must be (from_point, (x, y, z))", name);
        return -1;
    }
    return 0;
}

/* update(layout=(C, S, L, U), camera=(from_point, xyz), lights=[(from_point, xyz)],
 *        kappa, shadow_form, k_shadow, threads, lit=[f64 per sector | None per light],
 *        reflectance=[f32 map per light], and the arrays of UPDATE_ARRAYS by name) -> lookups */
static PyObject *db_update(PyObject *self, PyObject *args, PyObject *kwargs)
{
    if (PyTuple_Size(args) != 0 || !kwargs) {
        PyErr_SetString(PyExc_TypeError, "update takes keyword arguments only");
        return NULL;
    }
    satf_update u;
    satf_update_maps out;
    memset(&u, 0, sizeof u);
    memset(&out, 0, sizeof out);
    out.stride = 1;
    u.shadow_form = SATF_SHADOW_NONE;
    Py_buffer b[UPDATE_BUFFERS];
    int held = 0;
    PyObject *result = NULL, *lights = NULL, *lit = NULL, *refl = NULL;
    PyObject *arrays[N_UPDATE_ARRAYS] = {NULL};
    int have_layout = 0, have_camera = 0, have_map = 0;
    Py_ssize_t pos = 0;
    PyObject *key, *value;
    while (PyDict_Next(kwargs, &pos, &key, &value)) {
        const char *name = PyUnicode_AsUTF8AndSize(key, NULL);
        if (!name)
            return NULL;
        size_t i = 0;
        while (i < N_UPDATE_ARRAYS && strcmp(UPDATE_ARRAYS[i].name, name) != 0)
            ++i;
        if (i < N_UPDATE_ARRAYS)
            arrays[i] = value == Py_None ? NULL : value;
        else if (!strcmp(name, "layout")) {
            if (!PyArg_ParseTuple(value, "IIII", &u.clusters, &u.sections, &u.layers, &u.sectors)) {
                PyErr_Clear();
                PyErr_SetString(PyExc_ValueError, "layout must be (clusters, sections, layers, sectors)");
                return NULL;
            }
            have_layout = 1;
        } else if (!strcmp(name, "map_size")) {
            long long w, h;
            if (!PyArg_ParseTuple(value, "LL", &w, &h)) {
                PyErr_Clear();
                PyErr_SetString(PyExc_ValueError, "map_size must be (width, height)");
                return NULL;
            }
            u.map_width = w, u.map_height = h, have_map = 1;
        } else if (!strcmp(name, "camera")) {
            if (get_source(value, &u.camera, "camera") < 0)
                return NULL;
            have_camera = 1;
        } else if (!strcmp(name, "lights"))
            lights = value;
        else if (!strcmp(name, "lit"))
            lit = value;
        else if (!strcmp(name, "reflectance"))
            refl = value;
        else if (!strcmp(name, "stride")) {
            const long x = PyLong_AsLong(value);
            if (x == -1 && PyErr_Occurred())
                return NULL;
            if (x < 1 || x > 4) {
                PyErr_Format(PyExc_ValueError, "stride = %ld: 1 (one map an array) to 4 (RGBA images)", x);
                return NULL;
            }
            out.stride = x;
        } else if (!strcmp(name, "kappa") || !strcmp(name, "k_shadow")) {
            const double x = PyFloat_AsDouble(value);
            if (x == -1.0 && PyErr_Occurred())
                return NULL;
            *(name[0] == 'k' && name[1] == 'a' ? &u.kappa : &u.k_shadow) = x;
        } else if (!strcmp(name, "shadow_form") || !strcmp(name, "threads")) {
            const long x = PyLong_AsLong(value);
            if (x == -1 && PyErr_Occurred())
                return NULL;
            if (x < -1 || x > 256) {
                PyErr_Format(PyExc_ValueError, "%s = %ld is out of range", name, x);
                return NULL;
            }
            *(name[0] == 's' ? &u.shadow_form : &u.threads) = (int)x;
        } else {
            PyErr_Format(PyExc_TypeError, "update got an unknown argument %R", key);
            return NULL;
        }
    }
    if (!have_layout || !have_camera || !have_map || !lights || !refl) {
        PyErr_SetString(PyExc_TypeError, "update needs layout, map_size, camera, lights and reflectance");
        return NULL;
    }
    if (!PyList_Check(lights) || PyList_Size(lights) > SATF_UPDATE_MAX_LIGHTS || !PyList_Check(refl) ||
        PyList_Size(refl) != PyList_Size(lights) || (lit && (!PyList_Check(lit) || PyList_Size(lit) != PyList_Size(lights)))) {
        PyErr_Format(PyExc_ValueError, "lights, lit and reflectance must be lists of one entry a light (at most %d)",
                     SATF_UPDATE_MAX_LIGHTS);
        return NULL;
    }
    u.n_lights = (int)PyList_Size(lights);
    for (int i = 0; i < u.n_lights; ++i)
        if (get_source(PyList_GetItem(lights, i), &u.lights[i], "a light") < 0)
            return NULL;
    const Py_ssize_t sectors = (Py_ssize_t)u.clusters * u.sections * u.layers * u.sectors;
    const Py_ssize_t hsvs = u.sections ? (Py_ssize_t)u.clusters * (u.sections - 1) * u.layers * u.sectors : 0;
    const Py_ssize_t texels = (Py_ssize_t)(u.map_width * u.map_height);
    if (u.map_width < 0 || u.map_height < 0 || texels / (u.map_width ? u.map_width : 1) != u.map_height) {
        PyErr_SetString(PyExc_ValueError, "map_size is negative or too large");
        return NULL;
    }
    for (size_t i = 0; i < N_UPDATE_ARRAYS; ++i) {
        const update_array *a = &UPDATE_ARRAYS[i];
        if (!arrays[i]) {
            if (!a->optional) {
                PyErr_Format(PyExc_TypeError, "update needs %s", a->name);
                goto done;
            }
            continue;
        }
        float *map;
        if (a->per == 'm') {
            if (get_map(arrays[i], &b[held], a->name, texels, out.stride, &map) < 0)
                goto done;
            ++held;
            *(float **)((char *)&out + a->offset) = map;
            continue;
        }
        const Py_ssize_t n = a->width * (a->per == 's' ? sectors : (a->per == 'h' ? hsvs : (Py_ssize_t)u.clusters));
        if (get_flat(arrays[i], &b[held], a->name, a->kind, a->output, n) < 0)
            goto done;
        *(void **)((char *)(a->output ? (void *)&out : (void *)&u) + a->offset) = b[held++].buf;
    }
    for (int i = 0; i < u.n_lights; ++i) {
        if (get_map(PyList_GetItem(refl, i), &b[held], "reflectance", texels, out.stride, &out.reflectance[i]) < 0)
            goto done;
        ++held;
        PyObject *l = lit ? PyList_GetItem(lit, i) : Py_None;
        if (l != Py_None) {
            if (get_flat(l, &b[held], "lit", 'd', 0, sectors) < 0)
                goto done;
            u.lit[i] = b[held++].buf;
        }
    }
    hrirdb_error err;
    int rc;
    const hrirdb *db = ((DBObject *)self)->db;
    Py_BEGIN_ALLOW_THREADS
    rc = satf_update_run(db, &u, &out, &err);
    Py_END_ALLOW_THREADS
    if (rc)
        raise_status(module_of(self), &err);
    else
        result = PyLong_FromUnsignedLongLong(out.lookups);
done:
    while (held > 0)
        PyBuffer_Release(&b[--held]);
    return result;
}

static PyMethodDef db_methods[] = {
    {"params", db_params, METH_NOARGS, "The build parameters as a dict."},
    {"info", db_info, METH_NOARGS, "checksum and build_steps."},
    {"save", db_save, METH_O, "save(path): write atomically (temporary name, rename)."},
    {"copy_features", db_copy_features, METH_O, "copy_features(out f32[S,3])"},
    {"copy_sigma", db_copy_sigma, METH_O, "copy_sigma(out f32[S])"},
    {"copy_records", db_copy_records, METH_O, "copy_records(out f32[S,V,L,2,P])"},
    {"copy_weights", db_copy_weights, METH_O, "copy_weights(out f32[3])"},
    {"nearest", db_nearest, METH_VARARGS, "nearest(tau f32[n,3], out i64[n], threads=0)"},
    {"lookup", db_lookup, METH_VARARGS,
     "lookup(tau, phi_v, phi_l, out_e, out_alpha, mode=0, threads=0)"},
    {"neighbours", db_neighbours, METH_VARARGS,
     "neighbours(tau f32[n,3], out_ids i64[n,4], out_weights f64[n,4], threads=0)"},
    {"blend", db_blend, METH_VARARGS,
     "blend(ids, weights, phi_v, phi_l, out_e, out_alpha, threads=0)"},
    {"update", (PyCFunction)(void (*)(void))db_update, METH_VARARGS | METH_KEYWORDS,
     "update(**named arrays and settings) -> lookups: the on-line maps (update.h)"},
    {NULL, NULL, 0, NULL},
};

static PyType_Slot db_slots[] = {
    {Py_tp_doc, "A built or loaded HRIR-DB (made by build() or load())."},
    {Py_tp_dealloc, db_dealloc},
    {Py_tp_methods, db_methods},
    {0, NULL},
};

static PyType_Spec db_spec = {
    "satf_hair_native._hrirdb.DB", sizeof(DBObject), 0, Py_TPFLAGS_DEFAULT, db_slots,
};

/* --- module functions ---------------------------------------------------- */

typedef struct {
    PyObject *callable;
    int raised;
} progress_ctx;

/* Runs on the calling thread with the GIL released: take it for the call. */
static int call_progress(uint64_t done, uint64_t total, void *user)
{
    progress_ctx *c = user;
    PyGILState_STATE g = PyGILState_Ensure();
    int stop = 0;
    if (PyErr_CheckSignals() < 0) {
        stop = c->raised = 1;
    } else if (c->callable) {
        PyObject *r = PyObject_CallFunction(c->callable, "KK", (unsigned long long)done,
                                            (unsigned long long)total);
        if (!r)
            stop = c->raised = 1;
        else
            stop = PyObject_IsTrue(r) == 1;
        Py_XDECREF(r);
    }
    PyGILState_Release(g);
    return stop;
}

static PyObject *mod_build(PyObject *module, PyObject *args, PyObject *kwargs)
{
    static char *kw[] = {"params", "threads", "progress", NULL};
    PyObject *pd = NULL, *progress = Py_None;
    int threads = 0;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "|OiO:build", kw, &pd, &threads,
                                     &progress))
        return NULL;
    if (progress != Py_None && !PyCallable_Check(progress)) {
        PyErr_SetString(PyExc_TypeError, "progress must be callable or None");
        return NULL;
    }
    if (threads < 0) {
        PyErr_SetString(PyExc_ValueError, "threads must be >= 0 (0: all cores)");
        return NULL;
    }
    hrirdb_params p;
    if (params_from_dict(pd, &p) < 0)
        return NULL;
    hrirdb *db = NULL;
    hrirdb_error err;
    if (hrirdb_new(&p, &db, &err))
        return raise_status(module, &err);
    progress_ctx ctx = {progress == Py_None ? NULL : progress, 0};
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = hrirdb_build(db, threads, call_progress, &ctx, &err);
    Py_END_ALLOW_THREADS
    if (rc) {
        hrirdb_release(db);
        if (ctx.raised && PyErr_Occurred())
            return NULL;
        return raise_status(module, &err);
    }
    return wrap_db(module, db);
}

static PyObject *mod_load(PyObject *module, PyObject *arg)
{
    PyObject *bytes = NULL;
    if (!PyUnicode_FSConverter(arg, &bytes))
        return NULL;
    hrirdb *db = NULL;
    hrirdb_error err;
    int rc;
    const char *path = PyBytes_AsString(bytes);
    Py_BEGIN_ALLOW_THREADS
    rc = hrirdb_load(path, &db, &err);
    Py_END_ALLOW_THREADS
    Py_DECREF(bytes);
    if (rc)
        return raise_status(module, &err);
    return wrap_db(module, db);
}

/* params_from_dict, then the native check: 0, or -1 with the exception set. */
static int valid_params(PyObject *module, PyObject *d, hrirdb_params *p)
{
    hrirdb_error err;
    if (params_from_dict(d, p) < 0)
        return -1;
    if (hrirdb_params_check(p, &err)) {
        raise_status(module, &err);
        return -1;
    }
    return 0;
}

static PyObject *mod_default_params(PyObject *module, PyObject *unused)
{
    (void)module;
    (void)unused;
    hrirdb_params p;
    hrirdb_params_default(&p);
    return params_to_dict(&p);
}

static PyObject *mod_check_params(PyObject *module, PyObject *arg)
{
    hrirdb_params p;
    if (valid_params(module, arg, &p) < 0)
        return NULL;
    return params_to_dict(&p);
}

/* sample(params, index, out_density f64[G,G]) -> (sigma_mean, (tau_a, tau_s, tau_t)) */
static PyObject *mod_sample(PyObject *module, PyObject *args)
{
    PyObject *pd, *out;
    unsigned long index;
    if (!PyArg_ParseTuple(args, "OkO:sample", &pd, &index, &out))
        return NULL;
    hrirdb_params p;
    hrirdb_error err;
    if (valid_params(module, pd, &p) < 0)
        return NULL;
    if (index > 0xffffffffUL) {
        PyErr_SetString(PyExc_ValueError, "index must fit in 32 bits");
        return NULL;
    }
    Py_ssize_t sg[2] = {p.grid, p.grid};
    Py_buffer v;
    if (get_array(out, &v, "out_density", 'd', 1, 2, sg) < 0)
        return NULL;
    double sigma;
    float tau[3];
    int rc = hrirdb_sample(&p, (uint32_t)index, v.buf, &sigma, tau, &err);
    PyBuffer_Release(&v);
    if (rc)
        return raise_status(module, &err);
    return Py_BuildValue("d(ddd)", sigma, (double)tau[0], (double)tau[1], (double)tau[2]);
}

/* file_bytes(params) -> the size of the file these parameters make */
static PyObject *mod_file_bytes(PyObject *module, PyObject *arg)
{
    hrirdb_params p;
    if (valid_params(module, arg, &p) < 0)
        return NULL;
    return PyLong_FromSize_t(hrirdb_file_bytes(&p));
}

/* features_of(density f64[G,G]) -> (tau_a, tau_s, tau_t) */
static PyObject *mod_features_of(PyObject *module, PyObject *arg)
{
    Py_buffer v;
    Py_ssize_t any[2] = {-1, -1};
    if (get_array(arg, &v, "density", 'd', 0, 2, any) < 0)
        return NULL;
    if (v.shape[0] != v.shape[1]) {
        PyErr_Format(PyExc_ValueError, "density must be square, not %zd x %zd", v.shape[0],
                     v.shape[1]);
        PyBuffer_Release(&v);
        return NULL;
    }
    hrirdb_error err;
    float tau[3];
    int rc = hrirdb_features_of((uint32_t)v.shape[0], v.buf, tau, &err);
    PyBuffer_Release(&v);
    if (rc)
        return raise_status(module, &err);
    return Py_BuildValue("(ddd)", (double)tau[0], (double)tau[1], (double)tau[2]);
}

/* trace(params, density f64[G,G], sigma_mean, phi_v, phi_l, out_e f32[P], out_alpha f32[P]) */
static PyObject *mod_trace(PyObject *module, PyObject *args)
{
    PyObject *pd, *od, *oe, *oa;
    double sigma, pv, pl;
    if (!PyArg_ParseTuple(args, "OOdddOO:trace", &pd, &od, &sigma, &pv, &pl, &oe, &oa))
        return NULL;
    hrirdb_params p;
    hrirdb_error err;
    if (valid_params(module, pd, &p) < 0)
        return NULL;
    Py_ssize_t sg[2] = {p.grid, p.grid}, sp[1] = {p.pixels};
    Py_buffer d, e, a;
    if (get_array(od, &d, "density", 'd', 0, 2, sg) < 0)
        return NULL;
    if (get_array(oe, &e, "out_e", 'f', 1, 1, sp) < 0) {
        PyBuffer_Release(&d);
        return NULL;
    }
    if (get_array(oa, &a, "out_alpha", 'f', 1, 1, sp) < 0) {
        PyBuffer_Release(&d);
        PyBuffer_Release(&e);
        return NULL;
    }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = hrirdb_trace(&p, d.buf, sigma, pv, pl, e.buf, a.buf, &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&d);
    PyBuffer_Release(&e);
    PyBuffer_Release(&a);
    if (rc)
        return raise_status(module, &err);
    Py_RETURN_NONE;
}

/* frame(camera f64[13], ints (ortho, width, height, samples, two_sided, threads),
 *       look f64[12] (hair rgb, k_dif, k_spe1, k_spe2, xi1, xi2, k_h, background rgb),
 *       positions f32[V,3], tangents f32[V,3], normals f32[V,3], faces i64[Q,4],
 *       uv f32[Q,4,2], spread f32[Q] | None, alpha f32[H,W], shadow f32[H,W] | None,
 *       reflectance [f32[H,W]] per light, lights f64[N,16], out f32[h,w,4]) */
#define FRAME_BUFFERS (14 + 64) /* 13 arrays (spread, shadow, world, world_map optional), out, 64 maps */
/* An optional array argument: *out is NULL for None, else its buffer, held in
 * b[*held] (and *held counted on); -1 with the exception set on a bad one. */
static int get_optional(PyObject *obj, Py_buffer *b, int *held, const char *name, char kind, int ndim,
                        const Py_ssize_t *shape, const void **out)
{
    *out = NULL;
    if (obj == Py_None)
        return 0;
    if (get_array(obj, &b[*held], name, kind, 0, ndim, shape) < 0)
        return -1;
    *out = b[(*held)++].buf;
    return 0;
}

static PyObject *mod_frame(PyObject *module, PyObject *args)
{
    PyObject *ocam, *olook, *opos, *otan, *onor, *ofaces, *ouv, *ospread, *oalpha, *oshadow, *ore,
        *olights, *oout, *oworld = Py_None, *oworld_map = Py_None;
    satf_frame f;
    if (!PyArg_ParseTuple(args, "O(iiiiii)OOOOOOOOOOOO|OO:frame", &ocam, &f.ortho, &f.width, &f.height,
                          &f.samples, &f.two_sided, &f.threads, &olook, &opos, &otan, &onor, &ofaces, &ouv,
                          &ospread, &oalpha, &oshadow, &ore, &olights, &oout, &oworld, &oworld_map))
        return NULL;
    Py_buffer b[FRAME_BUFFERS];
    int held = 0;
    PyObject *result = NULL;
    satf_light lights[64];
    const float *re[64];
    Py_ssize_t s13[1] = {13}, s12[1] = {12}, v3[2] = {-1, 3};
    if (get_array(ocam, &b[held], "camera", 'd', 0, 1, s13) < 0)
        goto done;
    const double *cam = b[held++].buf;
    if (get_array(olook, &b[held], "look", 'd', 0, 1, s12) < 0)
        goto done;
    const double *look = b[held++].buf;
    for (int i = 0; i < 3; ++i) {
        f.position[i] = cam[i], f.forward[i] = cam[3 + i], f.right[i] = cam[6 + i], f.up[i] = cam[9 + i];
        f.hair[i] = look[i], f.background[i] = look[9 + i];
    }
    f.scale = cam[12];
    if (f.threads < 0 || f.threads > 256) {
        PyErr_Format(PyExc_ValueError, "threads = %d must be 0 (one a core) to 256", f.threads);
        goto done; /* camera and look are held: release them too */
    }
    f.k_dif = look[3], f.k_spe1 = look[4], f.k_spe2 = look[5];
    f.xi1 = look[6], f.xi2 = look[7], f.k_h = look[8];
    satf_frame_inputs in;
    if (get_array(opos, &b[held], "positions", 'f', 0, 2, v3) < 0)
        goto done;
    in.positions = b[held].buf;
    in.n_vertices = (size_t)b[held++].shape[0];
    Py_ssize_t vv[2] = {(Py_ssize_t)in.n_vertices, 3};
    if (get_array(otan, &b[held], "tangents", 'f', 0, 2, vv) < 0)
        goto done;
    in.tangents = b[held++].buf;
    if (get_array(onor, &b[held], "normals", 'f', 0, 2, vv) < 0)
        goto done;
    in.normals = b[held++].buf;
    Py_ssize_t q4[2] = {-1, 4};
    if (get_array(ofaces, &b[held], "faces", 'q', 0, 2, q4) < 0)
        goto done;
    in.faces = b[held].buf;
    in.n_faces = (size_t)b[held++].shape[0];
    Py_ssize_t quv[3] = {(Py_ssize_t)in.n_faces, 4, 2}, qs[1] = {(Py_ssize_t)in.n_faces};
    if (get_array(ouv, &b[held], "uv", 'f', 0, 3, quv) < 0)
        goto done;
    in.uv = b[held++].buf;
    if (get_optional(ospread, b, &held, "spread", 'f', 1, qs, (const void **)&in.spread) < 0)
        goto done;
    for (size_t q = 0; in.spread && q < in.n_faces; ++q)
        if (!isfinite(in.spread[q]) || in.spread[q] < 0) {
            PyErr_Format(PyExc_ValueError, "spread holds %g (face %zu)", in.spread[q], q);
            goto done;
        }
    Py_ssize_t hw[2] = {-1, -1};
    if (get_array(oalpha, &b[held], "alpha", 'f', 0, 2, hw) < 0)
        goto done;
    in.alpha = b[held].buf;
    in.map_height = (int)b[held].shape[0], in.map_width = (int)b[held].shape[1];
    hw[0] = b[held].shape[0], hw[1] = b[held].shape[1];
    ++held;
    if (get_optional(oshadow, b, &held, "shadow", 'f', 2, hw, (const void **)&in.shadow) < 0)
        goto done;
    Py_ssize_t nl[2] = {-1, 16}; /* hrir.lights.Light.packed */
    if (get_array(olights, &b[held], "lights", 'd', 0, 2, nl) < 0)
        goto done;
    const double *ld = b[held].buf;
    in.n_lights = (int)b[held++].shape[0];
    if (in.n_lights > 64) {
        PyErr_Format(PyExc_ValueError, "%d lights: at most 64", in.n_lights);
        goto done;
    }
    if (!PyList_Check(ore) || PyList_Size(ore) != in.n_lights) {
        PyErr_SetString(PyExc_ValueError, "reflectance must be a list of one map per light");
        goto done;
    }
    for (int i = 0; i < in.n_lights; ++i) {
        if (get_array(PyList_GetItem(ore, i), &b[held], "reflectance", 'f', 0, 2, hw) < 0)
            goto done;
        re[i] = b[held++].buf;
        const double *r = ld + 16 * i;
        /* a kind outside 0..3 would not survive the cast to int; the library names it */
        if (!(r[0] >= 0 && r[0] <= SATF_LIGHT_AREA && r[0] == floor(r[0])) || !isfinite(r[1])) {
            PyErr_Format(PyExc_ValueError, "light %d: kind %g is not one of 0..3, or its shadow flag is not finite", i, r[0]);
            goto done;
        }
        lights[i].kind = (int)r[0], lights[i].shadow = r[1] != 0;
        for (int k = 0; k < 3; ++k)
            lights[i].position[k] = r[2 + k], lights[i].direction[k] = r[5 + k], lights[i].colour[k] = r[8 + k];
        lights[i].strength = r[11], lights[i].spot_edge = r[12], lights[i].cutoff = r[13];
        lights[i].spot_smooth = r[14], lights[i].area = r[15];
    }
    in.reflectance = re;
    in.lights = lights;
    Py_ssize_t w93[2] = {9, 3};
    if (get_optional(oworld, b, &held, "world", 'd', 2, w93, (const void **)&in.world) < 0 ||
        get_optional(oworld_map, b, &held, "world_map", 'f', 2, hw, (const void **)&in.world_map) < 0)
        goto done;
    Py_ssize_t so[3] = {f.height, f.width, 4};
    if (f.width < 1 || f.height < 1) {
        PyErr_Format(PyExc_ValueError, "image size %d x %d is empty", f.width, f.height);
        goto done;
    }
    if (get_array(oout, &b[held], "out", 'f', 1, 3, so) < 0)
        goto done;
    float *out = b[held++].buf;
    hrirdb_error err;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = satf_frame_render(&f, &in, out, &err);
    Py_END_ALLOW_THREADS
    if (rc)
        raise_status(module, &err);
    else
        result = Py_NewRef(Py_None);
done:
    while (held > 0)
        PyBuffer_Release(&b[--held]);
    return result;
}

static PyMethodDef module_methods[] = {
    {"build", (PyCFunction)(void (*)(void))mod_build, METH_VARARGS | METH_KEYWORDS,
     "build(params=None, threads=0, progress=None) -> DB"},
    {"load", mod_load, METH_O, "load(path) -> DB (read into memory, verified)"},
    {"default_params", mod_default_params, METH_NOARGS, "The default build parameters."},
    {"check_params", mod_check_params, METH_O, "Validate; returns the full dict."},
    {"file_bytes", mod_file_bytes, METH_O, "file_bytes(params) -> bytes of the DB file"},
    {"sample", mod_sample, METH_VARARGS, "sample(params, index, out_density)"},
    {"features_of", mod_features_of, METH_O, "features_of(density) -> tau"},
    {"trace", mod_trace, METH_VARARGS, "trace(params, density, sigma, phi_v, phi_l, e, a)"},
    {"frame", mod_frame, METH_VARARGS,
     "frame(camera, (ortho, w, h, samples, two_sided, threads), look, positions, tangents, normals, faces, "
     "uv, spread, alpha, shadow, reflectance, lights, out, world=None, world_map=None): the CPU compositor's frame"},
    {NULL, NULL, 0, NULL},
};

static int module_exec(PyObject *module)
{
    module_state *st = state_of(module);
    st->db_type = PyType_FromModuleAndSpec(module, &db_spec, NULL);
    if (!st->db_type)
        return -1;
    st->format_error =
        PyErr_NewException("satf_hair_native._hrirdb.FormatError", PyExc_ValueError, NULL);
    if (!st->format_error)
        return -1;
    st->cancelled =
        PyErr_NewException("satf_hair_native._hrirdb.Cancelled", PyExc_Exception, NULL);
    if (!st->cancelled)
        return -1;
    if (PyModule_AddObjectRef(module, "DB", st->db_type) < 0 ||
        PyModule_AddObjectRef(module, "FormatError", st->format_error) < 0 ||
        PyModule_AddObjectRef(module, "Cancelled", st->cancelled) < 0 ||
        PyModule_AddIntConstant(module, "FORMAT_VERSION", HRIRDB_FORMAT_VERSION) < 0 ||
        PyModule_AddIntConstant(module, "STATUS_EFORMAT", HRIRDB_EFORMAT) < 0 ||
        PyModule_AddIntConstant(module, "STATUS_EVERSION", HRIRDB_EVERSION) < 0 ||
        PyModule_AddIntConstant(module, "STATUS_EENDIAN", HRIRDB_EENDIAN) < 0 ||
        PyModule_AddIntConstant(module, "STATUS_ETRUNCATED", HRIRDB_ETRUNCATED) < 0 ||
        PyModule_AddIntConstant(module, "STATUS_ECHECKSUM", HRIRDB_ECHECKSUM) < 0 ||
        PyModule_AddIntConstant(module, "STATUS_ENOTDB", HRIRDB_ENOTDB) < 0 ||
        PyModule_AddIntConstant(module, "LOOKUP_NEAREST", HRIRDB_LOOKUP_NEAREST) < 0 ||
        PyModule_AddIntConstant(module, "LOOKUP_BLEND", HRIRDB_LOOKUP_BLEND) < 0)
        return -1;
    PyObject *names = PyTuple_New(NFIELDS);
    if (!names)
        return -1;
    for (size_t i = 0; i < NFIELDS; ++i)
        PyTuple_SetItem(names, (Py_ssize_t)i, PyUnicode_FromString(FIELDS[i].name));
    const int rc = PyModule_AddObjectRef(module, "PARAM_FIELDS", names);
    Py_DECREF(names);
    return rc;
}

static int module_traverse(PyObject *module, visitproc visit, void *arg)
{
    module_state *st = state_of(module);
    Py_VISIT(st->db_type);
    Py_VISIT(st->format_error);
    Py_VISIT(st->cancelled);
    return 0;
}

static int module_clear(PyObject *module)
{
    module_state *st = state_of(module);
    Py_CLEAR(st->db_type);
    Py_CLEAR(st->format_error);
    Py_CLEAR(st->cancelled);
    return 0;
}

static void module_free(void *module) { module_clear((PyObject *)module); }

static PyModuleDef_Slot module_slots[] = {
    {Py_mod_exec, module_exec},
    {0, NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "_hrirdb",
    "The native HRIR-DB: planar ray tracing, threaded build, index, file format; the CPU compositor's frame.",
    sizeof(module_state), module_methods, module_slots, module_traverse, module_clear,
    module_free,
};

PyMODINIT_FUNC PyInit__hrirdb(void) { return PyModuleDef_Init(&module_def); }
