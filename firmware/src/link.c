/* TX ring of whole frames and the command receiver; see link.h. */
#include "link.h"

#include <string.h>

#include "atomic_port.h"
#include "frame.h"

#define RING_MASK ((uint16_t)(MP_TX_RING_SIZE - 1u))

static uint8_t body[MP_BODY_MAX];

void mp_link_init(mp_link_t *l, uint8_t *ring, void (*kick)(void))
{
    memset(l, 0, sizeof *l);
    l->buf = ring;
    l->kick = kick;
    l->head = l->buf;
    mp_link_set_tail(l, l->buf);
}

uint16_t mp_link_free(const mp_link_t *l)
{
    uint8_t *head, *tail;
    MP_ATOMIC(head = l->head; tail = mp_link_tail(l););
    return (uint16_t)((uint16_t)(tail - head - 1) & RING_MASK);
}

/* Publish the frame that ends before `end` (one past its 0x00, maybe the ring's end). */
static void publish(mp_link_t *l, uint8_t *end)
{
    if (end == l->buf + MP_TX_RING_SIZE) {
        end = l->buf;
    }
    MP_ATOMIC(l->head = end;); /* the whole frame at once */
    l->kick();
}

bool mp_link_put(mp_link_t *l, const uint8_t *bytes, uint8_t len)
{
    if (mp_link_free(l) < len) {
        l->bytes_dropped += len;
        return false;
    }
    uint8_t *head = l->head; /* only we write it */
    for (uint8_t i = 0; i < len; i++) {
        if (head == l->buf + MP_TX_RING_SIZE) {
            head = l->buf;
        }
        *head++ = bytes[i];
    }
    publish(l, head);
    return true;
}

uint8_t *mp_link_payload(void) { return body + MP_HEADER_LEN; }

/* Header, payload and CRC, COBS-encoded in one pass straight into the ring: the frame is
 * COBS(body) 0x00, whose length is exactly body + 2 for bodies <= 254 bytes (S2.1), so whether
 * it fits is known before the first byte is written. Per byte: the CRC (two table loads), the
 * COBS step and the ring store, ~20 cycles on the AVR. */
typedef struct {
    uint8_t *w, *code_at, *end, *buf;
    uint8_t code, hi, lo;
} framer_t;

static inline __attribute__((always_inline)) void framer_put(framer_t *f, uint8_t b)
{
    if (b == 0) {
        *f->code_at = f->code;
        f->code_at = f->w;
        f->code = 1;
    } else {
        *f->w = b;
        f->code++; /* the body is <= 254 bytes: a full 255 block can only end it */
    }
    if (++f->w == f->end) {
        f->w = f->buf;
    }
}

static inline __attribute__((always_inline)) void framer_crc_put(framer_t *f, uint8_t b)
{
    uint8_t i = (uint8_t)(f->hi ^ b);
    f->hi = (uint8_t)(f->lo ^ MP_CRC_HI(i));
    f->lo = MP_CRC_LO(i);
    framer_put(f, b);
}

/* `run` (>= 1) payload bytes with no ring wrap inside. On the AVR hand-written: 19 cycles a
 * non-zero byte (the C version below compiles to 26): source in Y, ring in X, the CRC tables
 * through Z. */
static inline __attribute__((always_inline)) const uint8_t *framer_run(framer_t *f,
                                                                      const uint8_t *src,
                                                                      uint8_t run)
{
#ifdef __AVR__
#if MP_CRC_FLASH
#define MP_CRC_LD "lpm" /* 3 cycles: 21 a byte */
#else
#define MP_CRC_LD "ld"
#endif
    uint8_t *w = f->w, *code_at = f->code_at;
    uint8_t code = f->code, hi = f->hi, lo = f->lo, b;
    __asm__ volatile(
        "1:\n\t"
        "ld %[b], Y+\n\t"
        "mov r30, %[hi]\n\t"
        "eor r30, %[b]\n\t"
        "ldi r31, hi8(%[tab])\n\t"
        MP_CRC_LD " %[hi], Z\n\t"
        "eor %[hi], %[lo]\n\t"
        "inc r31\n\t" /* the low bytes' table follows */
        MP_CRC_LD " %[lo], Z\n\t"
        "tst %[b]\n\t"
        "breq 2f\n\t"
        "st X+, %[b]\n\t"
        "inc %[code]\n\t"
        "dec %[run]\n\t"
        "brne 1b\n\t"
        "rjmp 3f\n"
        "2:\n\t"
        "movw r30, %[ca]\n\t"
        "st Z, %[code]\n\t"
        "movw %[ca], r26\n\t"
        "adiw r26, 1\n\t"
        "ldi %[code], 1\n\t"
        "dec %[run]\n\t"
        "brne 1b\n"
        "3:\n\t"
        : [b] "=&r"(b), [hi] "+r"(hi), [lo] "+r"(lo), [code] "+d"(code), [run] "+r"(run),
          [ca] "+r"(code_at), "+x"(w), "+y"(src)
        : [tab] "i"(mp_crc_table)
        : "r30", "r31", "memory");
    f->w = w;
    f->code_at = code_at;
    f->code = code;
    f->hi = hi;
    f->lo = lo;
    return src;
#else
    for (; run; run--) {
        uint8_t b = *src++;
        uint8_t i = (uint8_t)(f->hi ^ b);
        f->hi = (uint8_t)(f->lo ^ MP_CRC_HI(i));
        f->lo = MP_CRC_LO(i);
        if (b == 0) {
            *f->code_at = f->code;
            f->code_at = f->w;
            f->code = 1;
        } else {
            *f->w = b;
            f->code++;
        }
        f->w++;
    }
    return src;
#endif
}

bool mp_link_frame(mp_link_t *l, uint8_t type, const uint8_t *payload, uint8_t payload_len)
{
    return mp_link_frame_keep(l, type, payload, payload_len, 0);
}

bool mp_link_frame_keep(mp_link_t *l, uint8_t type, const uint8_t *payload, uint8_t payload_len,
                        uint16_t keep)
{
    uint8_t wire_len = (uint8_t)(payload_len + MP_HEADER_LEN + MP_CRC_LEN + 2u);
    if (mp_link_free(l) < (uint16_t)(wire_len + keep)) {
        l->bytes_dropped += wire_len;
        return false;
    }
    framer_t f;
    f.buf = l->buf;
    f.end = l->buf + MP_TX_RING_SIZE;
    f.code_at = l->head;
    f.w = f.code_at + 1;
    if (f.w == f.end) {
        f.w = f.buf;
    }
    f.code = 1;
    f.hi = f.lo = 0xFFu; /* S3.1 init */
    framer_crc_put(&f, MP_PROTO_VERSION);
    framer_crc_put(&f, type);
    /* The payload in at most two runs, split where the ring wraps (every byte, zero or not,
     * takes one ring byte), so the inner loop has no wrap check. */
    uint8_t left = payload_len;
    while (left) {
        uint16_t room = (uint16_t)(f.end - f.w);
        uint8_t run = room < left ? (uint8_t)room : left;
        left = (uint8_t)(left - run);
        payload = framer_run(&f, payload, run);
        if (f.w == f.end) {
            f.w = f.buf;
        }
    }
    uint8_t hi = f.hi;
    framer_put(&f, f.lo); /* S3.2: the CRC little-endian */
    framer_put(&f, hi);
    *f.code_at = f.code;
    *f.w = 0x00u;
    publish(l, f.w + 1);
    return true;
}

bool mp_link_send(mp_link_t *l, uint8_t type, uint8_t payload_len)
{
    return mp_link_frame(l, type, body + MP_HEADER_LEN, payload_len);
}

bool mp_link_send_keep(mp_link_t *l, uint8_t type, uint8_t payload_len, uint16_t keep)
{
    return mp_link_frame_keep(l, type, body + MP_HEADER_LEN, payload_len, keep);
}

/* COBS-decode a copy of frame[0..len) and check it as a command. */
static void check_frame(const uint8_t *frame, uint8_t len, mp_command_t *cmd)
{
    uint8_t tmp[MP_CMD_BUF_SIZE];
    memcpy(tmp, frame, len);
    mp_decode_command(tmp, mp_cobs_decode(tmp, len, tmp), cmd);
}

uint8_t mp_cmd_rx_byte(mp_cmd_rx_t *rx, uint8_t byte, mp_command_t cmd[2])
{
    if (byte != 0x00u) {
        if (rx->len == sizeof rx->buf) {
            /* OVERSIZE (S8.3); keep the newest bytes, a command may be glued to the end. A
             * ring, so a long run costs a few cycles a byte at line rate (a memmove per byte
             * starved the main loop: lost SAMPLEs, and the delimiter lost in the RX ring). */
            rx->buf[rx->start] = byte;
            rx->start = (uint8_t)((rx->start + 1u) & (MP_CMD_BUF_SIZE - 1u));
            rx->oversize = true;
            return 0;
        }
        rx->buf[rx->len++] = byte;
        return 0;
    }
    if (rx->start) { /* oldest first again: once per frame */
        uint8_t lin[MP_CMD_BUF_SIZE];
        for (uint8_t i = 0; i < MP_CMD_BUF_SIZE; i++) {
            lin[i] = rx->buf[(uint8_t)((rx->start + i) & (MP_CMD_BUF_SIZE - 1u))];
        }
        memcpy(rx->buf, lin, sizeof lin);
        rx->start = 0;
    }
    uint8_t len = rx->len;
    bool oversize = rx->oversize;
    rx->len = 0;
    rx->oversize = false;
    if (len == 0) {
        return 0;
    }
    uint8_t first = 1; /* only proper suffixes of a whole frame */
    if (oversize) {
        memset(cmd, 0, sizeof *cmd);
        cmd->nak = MP_NAK_OVERSIZE;
        first = 0;
    } else {
        check_frame(rx->buf, len, &cmd[0]);
        if (cmd[0].nak == 0) {
            return 1;
        }
    }
    /* S2.8: noise glued to the front of a command. Try the suffixes from the longest; a
     * candidate starts with a COBS code >= 2 followed by a major-1 version byte. */
    for (uint8_t start = first; start + 4u <= len; start++) {
        if (rx->buf[start] < 2u || (rx->buf[start + 1u] >> 4) != MP_PROTO_MAJOR) {
            continue;
        }
        check_frame(rx->buf + start, (uint8_t)(len - start), &cmd[1]);
        if (cmd[1].nak == 0) {
            if (!oversize) {
                check_frame(rx->buf, start, &cmd[0]); /* the noise, as a frame of its own */
            }
            return 2;
        }
    }
    return 1;
}
