/* CRC, COBS and body assembly; see frame.h and protocol/spec.md S2-S4. */
#include "frame.h"

#include <string.h>

#include <stdbool.h>

/* Table-driven, the table split into its high and low bytes (two 256-byte tables in RAM, 512
 * of the AVR's 8192 bytes): one byte costs two loads and two XORs, no 16-bit shift
 * (crc' = crc << 8 ^ T[crc >> 8 ^ b]: hi' = lo ^ T_hi[i], lo' = T_lo[i]). The tables are the
 * bitwise algorithm of S3.1 run on every byte value, built on first use. */
uint8_t mp_crc_table[2][256] __attribute__((aligned(256)));
static bool crc_table_ready;

void mp_crc16_init(void)
{
    for (uint16_t i = 0; i < 256u; i++) {
        uint16_t crc = (uint16_t)(i << 8);
        for (uint8_t b = 0; b < 8; b++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
        mp_crc_hi[i] = (uint8_t)(crc >> 8);
        mp_crc_lo[i] = (uint8_t)crc;
    }
    crc_table_ready = true;
}

uint16_t mp_crc16_update(uint16_t crc, uint8_t byte)
{
    if (!crc_table_ready) {
        mp_crc16_init();
    }
    uint8_t i = (uint8_t)((crc >> 8) ^ byte);
    return (uint16_t)(((uint16_t)((uint8_t)crc ^ mp_crc_hi[i]) << 8) | mp_crc_lo[i]);
}

uint16_t mp_crc16(const uint8_t *data, uint8_t len)
{
    if (!crc_table_ready) {
        mp_crc16_init();
    }
    uint8_t hi = 0xFFu, lo = 0xFFu;
    while (len--) {
        uint8_t i = (uint8_t)(hi ^ *data++);
        hi = (uint8_t)(lo ^ mp_crc_hi[i]);
        lo = mp_crc_lo[i];
    }
    return (uint16_t)((uint16_t)hi << 8 | lo);
}

uint8_t mp_cobs_encode(const uint8_t *in, uint8_t len, uint8_t *out)
{
    uint8_t code_at = 0, o = 1, code = 1;
    for (uint8_t i = 0; i < len; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFFu && i + 1u < len) {
                /* A full block; S2.1: no extra code byte when the body ends here. */
                out[code_at] = code;
                code_at = o++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return o;
}

int16_t mp_cobs_decode(const uint8_t *in, uint8_t len, uint8_t *out)
{
    uint8_t i = 0, o = 0;
    while (i < len) {
        uint8_t code = in[i++];
        if (code == 0 || (uint16_t)i + code - 1u > len) {
            return -1;
        }
        for (uint8_t k = 1; k < code; k++) {
            out[o++] = in[i++];
        }
        if (code != 0xFFu && i < len) {
            out[o++] = 0;
        }
    }
    return o;
}

uint8_t mp_body_build(uint8_t *body, uint8_t type, const uint8_t *payload, uint8_t payload_len)
{
    if (payload != body + MP_HEADER_LEN) {
        memmove(body + MP_HEADER_LEN, payload, payload_len);
    }
    body[0] = MP_PROTO_VERSION;
    body[1] = type;
    uint8_t n = (uint8_t)(MP_HEADER_LEN + payload_len);
    mp_put_u16(body + n, mp_crc16(body, n));
    return (uint8_t)(n + MP_CRC_LEN);
}
