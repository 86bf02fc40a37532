/* A run of SAMPLE frames decoded in one call (mousepose/protocol/stream.py, feed_runs), and
 * the quality carried across frames that did not read it (samples.py, carry_quality).
 *
 * The Python decoder is the definition (spec.md S2, S6.1); this is its common case for a
 * daemon that reads ~20 SAMPLEs every 20 ms, where a Python loop over the frames (find the
 * delimiter, COBS, CRC, checks) was most of the decoding. A frame joins the run only when
 * everything the Python path would check of it holds: the run's encoded length, a valid COBS
 * body of the run's length, the version and type bytes, the CRC (S2.4: CRC-16/CCITT-FALSE,
 * the binascii.crc_hqx the Python path uses), the run's n, and a sequence number one after
 * the previous one (S6.1.1). The first frame that fails any of these ends the run, and the
 * Python path decodes it (and names what is wrong with it). The layout (byte offsets, sizes,
 * signedness) comes from the declarative protocol (messages.LAYOUTS) at the call; nothing
 * about SAMPLE's fields is written here. tests/test_protocol_properties.py keeps both equal.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#define MAXF 8      /* per-sensor block fields */

static uint16_t crc_table[256];

static void crc_init(void)
{
    for (int i = 0; i < 256; i++) {
        uint16_t c = (uint16_t)(i << 8);
        for (int b = 0; b < 8; b++)
            c = (c & 0x8000) ? (uint16_t)((c << 1) ^ 0x1021) : (uint16_t)(c << 1);
        crc_table[i] = c;
    }
}

static uint16_t crc16(const uint8_t *p, Py_ssize_t len)
{
    uint16_t c = 0xFFFF;
    for (Py_ssize_t i = 0; i < len; i++)
        c = (uint16_t)((c << 8) ^ crc_table[((c >> 8) ^ p[i]) & 0xFF]);
    return c;
}

/* COBS: ``enc`` (no zero byte: the caller split on them) into ``out``; the decoded length,
 * or -1 where the cobs package raises (a code that runs past the end) or it exceeds ``cap``. */
static Py_ssize_t cobs_decode(const uint8_t *enc, Py_ssize_t len, uint8_t *out, Py_ssize_t cap)
{
    Py_ssize_t i = 0, o = 0;
    while (i < len) {
        unsigned code = enc[i++];
        Py_ssize_t copy = (Py_ssize_t)code - 1;
        if (i + copy > len || o + copy > cap)
            return -1;
        memcpy(out + o, enc + i, (size_t)copy);
        o += copy;
        i += copy;
        if (code != 0xFF && i < len) {
            if (o >= cap)
                return -1;
            out[o++] = 0;
        }
    }
    return o;
}

static int64_t get_le(const uint8_t *p, int size, int is_signed)
{
    uint64_t v = 0;
    for (int b = size - 1; b >= 0; b--)
        v = (v << 8) | p[b];
    if (is_signed && size < 8 && (v >> (8 * size - 1)) & 1)
        v |= ~(uint64_t)0 << (8 * size);
    return (int64_t)v;
}

typedef struct { int off, size, is_signed; } Field;

static int parse_field(PyObject *t, Field *f)
{
    return PyArg_ParseTuple(t, "iip", &f->off, &f->size, &f->is_signed)
           && f->size >= 1 && f->size <= 8 && f->off >= 0;
}

PyDoc_STRVAR(sample_run_doc,
"sample_run(buf, start, enc_len, version, mtype, n, last_seq, head, block0, block_size, fields)\n"
"-> (stop, k, last_seq, columns)\n\n"
"The SAMPLEs from buf[start:] that continue the run (see the file's comment), up to the\n"
"first frame that does not. head: ((off, size, signed) of seq, t_us, n) in the body;\n"
"block0, block_size: where sensor block 0 starts and a block's size; fields: (off, size,\n"
"signed) of each block field. stop: the offset after the last frame taken; columns: int64\n"
"bytes, seq (k), t_us (k), then each field (k, n) row-major.");

static PyObject *sample_run(PyObject *self, PyObject *args)
{
    Py_buffer buf;
    Py_ssize_t start;
    int enc_len, version, mtype, n, block0, block_size;
    long last_seq;
    PyObject *head, *fields;
    if (!PyArg_ParseTuple(args, "y*niiiilO!iiO!", &buf, &start, &enc_len, &version, &mtype,
                          &n, &last_seq, &PyTuple_Type, &head, &block0, &block_size,
                          &PyTuple_Type, &fields))
        return NULL;
    Field hf[3], bf[MAXF];
    int nf = (int)PyTuple_GET_SIZE(fields);
    int ok = PyTuple_GET_SIZE(head) == 3 && nf >= 1 && nf <= MAXF && n >= 0 && enc_len >= 5
             && start >= 0 && start <= buf.len;
    for (int j = 0; ok && j < 3; j++)
        ok = parse_field(PyTuple_GET_ITEM(head, j), &hf[j]);
    for (int j = 0; ok && j < nf; j++)
        ok = parse_field(PyTuple_GET_ITEM(fields, j), &bf[j]);
    Py_ssize_t body_len = enc_len - 1;      /* COBS adds one byte below 254 bytes of body */
    for (int j = 0; ok && j < 3; j++)
        ok = hf[j].off + hf[j].size <= body_len - 2;
    for (int j = 0; ok && j < nf; j++)
        ok = block0 + (Py_ssize_t)(n - 1) * block_size + bf[j].off + bf[j].size <= body_len - 2
             || n == 0;
    if (!ok) {
        PyBuffer_Release(&buf);
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "sample_run: an inconsistent layout");
        return NULL;
    }
    const uint8_t *data = buf.buf;
    Py_ssize_t len = buf.len, p = start, kmax = (len - start) / (enc_len + 1), k = 0;
    uint8_t *bodies = PyMem_Malloc((size_t)(kmax ? kmax : 1) * (size_t)body_len);
    if (!bodies) {
        PyBuffer_Release(&buf);
        return PyErr_NoMemory();
    }
    long last = last_seq;
    while (k < kmax && last >= 0) {
        const uint8_t *q = memchr(data + p, 0, (size_t)(len - p));
        if (!q || q - (data + p) != enc_len)
            break;
        uint8_t *b = bodies + k * body_len;
        if (cobs_decode(data + p, enc_len, b, body_len) != body_len || b[0] != version
                || b[1] != mtype
                || crc16(b, body_len - 2) != (uint16_t)(b[body_len - 2] | b[body_len - 1] << 8)
                || get_le(b + hf[2].off, hf[2].size, hf[2].is_signed) != n)
            break;
        long seq = (long)get_le(b + hf[0].off, hf[0].size, 0);
        if (((seq - last) & 0xFFFF) != 1)
            break;
        last = seq;
        k++;
        p += enc_len + 1;
    }
    PyObject *cols = PyBytes_FromStringAndSize(NULL, (Py_ssize_t)k * (2 + nf * n) * 8);
    if (cols) {
        int64_t *c = (int64_t *)PyBytes_AS_STRING(cols);
        for (Py_ssize_t i = 0; i < k; i++) {
            const uint8_t *b = bodies + i * body_len;
            c[i] = get_le(b + hf[0].off, hf[0].size, hf[0].is_signed);
            c[k + i] = get_le(b + hf[1].off, hf[1].size, hf[1].is_signed);
            for (int j = 0; j < nf; j++)
                for (int s = 0; s < n; s++)
                    c[2 * k + (j * k + i) * n + s] =
                        get_le(b + block0 + s * block_size + bf[j].off, bf[j].size,
                               bf[j].is_signed);
        }
    }
    PyMem_Free(bodies);
    PyBuffer_Release(&buf);
    if (!cols)
        return NULL;
    return Py_BuildValue("nnlN", p, k, last, cols);
}

/* An int64 buffer of ``count`` items (``writable``: for output); 0 and an exception if not. */
static int get_i64(PyObject *o, Py_buffer *b, Py_ssize_t count, int writable, const char *name)
{
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT
                                     | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return 0;
    if (b->itemsize != 8 || !b->format || (strcmp(b->format, "l") && strcmp(b->format, "q")
                                           && strcmp(b->format, "<q") && strcmp(b->format, "=q"))
            || b->len != count * 8) {
        PyBuffer_Release(b);
        PyErr_Format(PyExc_ValueError, "carry_quality: %s must be %zd contiguous int64",
                     name, count);
        return 0;
    }
    return 1;
}

PyDoc_STRVAR(carry_quality_doc,
"carry_quality(F, N, q, status, fresh_bit, last) -> None\n\n"
"samples._carry_across in place: q (F, N) int64 quality, status (F, N) int64; a value whose\n"
"status lacks fresh_bit takes the sensor's last fresh one; last (N,) int64, each sensor's\n"
"last fresh value before the first row (-1: none yet; values before a first fresh one stay\n"
"as read), is updated to the last fresh value after the last row.");

static PyObject *carry_quality(PyObject *self, PyObject *args)
{
    PyObject *qo, *so, *po;
    Py_ssize_t F, N;
    long long bit;
    if (!PyArg_ParseTuple(args, "nnOOLO", &F, &N, &qo, &so, &bit, &po))
        return NULL;
    if (F < 0 || N < 1) {
        PyErr_SetString(PyExc_ValueError, "carry_quality: F >= 0 and N >= 1");
        return NULL;
    }
    Py_buffer qb, sb, pb;
    if (!get_i64(qo, &qb, F * N, 1, "q"))
        return NULL;
    if (!get_i64(so, &sb, F * N, 0, "status")) {
        PyBuffer_Release(&qb);
        return NULL;
    }
    if (!get_i64(po, &pb, N, 1, "last")) {
        PyBuffer_Release(&qb);
        PyBuffer_Release(&sb);
        return NULL;
    }
    int64_t *q = qb.buf, *prev = pb.buf;
    const int64_t *st = sb.buf;
    for (Py_ssize_t s = 0; s < N; s++) {
        int64_t last = prev[s];
        int have = last >= 0;
        for (Py_ssize_t i = 0; i < F; i++) {
            if (st[i * N + s] & bit) {
                last = q[i * N + s];
                have = 1;
            } else if (have) {
                q[i * N + s] = last;
            }
        }
        prev[s] = have ? last : -1;
    }
    PyBuffer_Release(&qb);
    PyBuffer_Release(&sb);
    PyBuffer_Release(&pb);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"sample_run", sample_run, METH_VARARGS, sample_run_doc},
    {"carry_quality", carry_quality, METH_VARARGS, carry_quality_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_wire", "A run of SAMPLE frames in one call (see _wire.c).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__wire(void)
{
    crc_init();
    return PyModule_Create(&module);
}
