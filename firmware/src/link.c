/* TX ring of whole frames and the command receiver; see link.h. */
#include "link.h"

#include <string.h>

#include "atomic_port.h"
#include "frame.h"

#define RING_MASK ((uint16_t)(MP_TX_RING_SIZE - 1u))

static uint8_t body[MP_BODY_MAX];

void mp_link_init(mp_link_t *l, void (*kick)(void))
{
    memset(l, 0, sizeof *l);
    l->kick = kick;
}

uint16_t mp_link_free(const mp_link_t *l)
{
    uint16_t head, tail;
    MP_ATOMIC(head = l->head; tail = l->tail;);
    return (uint16_t)((tail - head - 1u) & RING_MASK);
}

bool mp_link_put(mp_link_t *l, const uint8_t *bytes, uint8_t len)
{
    if (mp_link_free(l) < len) {
        l->bytes_dropped += len;
        return false;
    }
    uint16_t head = l->head; /* only we write it */
    for (uint8_t i = 0; i < len; i++) {
        l->buf[head] = bytes[i];
        head = (uint16_t)((head + 1u) & RING_MASK);
    }
    MP_ATOMIC(l->head = head;); /* publish the whole frame at once */
    l->kick();
    return true;
}

uint8_t *mp_link_payload(void) { return body + MP_HEADER_LEN; }

/* Body, CRC and COBS in one pass straight into the ring: the frame is COBS(body) 0x00, whose
 * length is exactly body + 2 for bodies <= 254 bytes (S2.1), so whether it fits is known
 * before the first byte is written. */
bool mp_link_send(mp_link_t *l, uint8_t type, uint8_t payload_len)
{
    uint8_t n = mp_body_build(body, type, body + MP_HEADER_LEN, payload_len);
    uint8_t wire_len = (uint8_t)(n + 2u);
    if (mp_link_free(l) < wire_len) {
        l->bytes_dropped += wire_len;
        return false;
    }
    uint8_t *buf = l->buf;
    uint16_t code_at = l->head;
    uint16_t head = (uint16_t)((code_at + 1u) & RING_MASK);
    uint8_t code = 1;
    for (uint8_t i = 0; i < n; i++) {
        uint8_t b = body[i];
        if (b == 0) {
            buf[code_at] = code;
            code_at = head;
            code = 1;
        } else {
            buf[head] = b;
            code++; /* n <= 254, so a full 255 block can only end the body */
        }
        head = (uint16_t)((head + 1u) & RING_MASK);
    }
    buf[code_at] = code;
    buf[head] = 0x00u;
    head = (uint16_t)((head + 1u) & RING_MASK);
    MP_ATOMIC(l->head = head;); /* publish the whole frame at once */
    l->kick();
    return true;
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
