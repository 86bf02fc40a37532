/* CRC, COBS and body assembly; see frame.h and protocol/spec.md S2-S4. */
#include "frame.h"

#include <string.h>

/* Table-driven, the table split into its high and low bytes (two 256-byte tables): one byte
 * costs two loads and two XORs, no 16-bit shift (crc' = crc << 8 ^ T[crc >> 8 ^ b]:
 * hi' = lo ^ T_hi[i], lo' = T_lo[i]). Built by the compiler: the CRC is linear, so T[i] is
 * the XOR of T[1 << k] over the bits k of i (T[0x01] = 0x1021 ... T[0x80] = 0x9188, S3.1's
 * bitwise step run on each bit). In RAM (.data, sorted first by its alignment, no gap) or,
 * on a board with MP_BOARD_CRC_IN_FLASH, in flash (frame.h). */
#define CRC_T(i) ((((i) & 0x01) ? 0x1021u : 0) ^ (((i) & 0x02) ? 0x2042u : 0) ^ \
                  (((i) & 0x04) ? 0x4084u : 0) ^ (((i) & 0x08) ? 0x8108u : 0) ^ \
                  (((i) & 0x10) ? 0x1231u : 0) ^ (((i) & 0x20) ? 0x2462u : 0) ^ \
                  (((i) & 0x40) ? 0x48C4u : 0) ^ (((i) & 0x80) ? 0x9188u : 0))
#define CRC_H4(i) (uint8_t)(CRC_T(i) >> 8), (uint8_t)(CRC_T((i) + 1) >> 8), \
                  (uint8_t)(CRC_T((i) + 2) >> 8), (uint8_t)(CRC_T((i) + 3) >> 8)
#define CRC_L4(i) (uint8_t)CRC_T(i), (uint8_t)CRC_T((i) + 1), (uint8_t)CRC_T((i) + 2), \
                  (uint8_t)CRC_T((i) + 3)
#define CRC_X16(m, i) m(i), m((i) + 4), m((i) + 8), m((i) + 12)
#define CRC_X64(m, i) CRC_X16(m, i), CRC_X16(m, (i) + 16), CRC_X16(m, (i) + 32), \
                      CRC_X16(m, (i) + 48)
#define CRC_X256(m) CRC_X64(m, 0), CRC_X64(m, 64), CRC_X64(m, 128), CRC_X64(m, 192)
#if MP_CRC_FLASH
#define CRC_TABLE_ATTR const uint8_t mp_crc_table[2][256] \
    __attribute__((aligned(256), section(".progmem.crc")))
#elif defined(__AVR__)
#define CRC_TABLE_ATTR uint8_t mp_crc_table[2][256] \
    __attribute__((aligned(256), section(".data.crc")))
#else
#define CRC_TABLE_ATTR uint8_t mp_crc_table[2][256] __attribute__((aligned(256)))
#endif
CRC_TABLE_ATTR = {{CRC_X256(CRC_H4)}, {CRC_X256(CRC_L4)}};

uint16_t mp_crc16_update(uint16_t crc, uint8_t byte)
{
    uint8_t i = (uint8_t)((crc >> 8) ^ byte);
    return (uint16_t)(((uint16_t)((uint8_t)crc ^ MP_CRC_HI(i)) << 8) | MP_CRC_LO(i));
}

uint16_t mp_crc16(const uint8_t *data, uint8_t len)
{
    uint8_t hi = 0xFFu, lo = 0xFFu;
    while (len--) {
        uint8_t i = (uint8_t)(hi ^ *data++);
        hi = (uint8_t)(lo ^ MP_CRC_HI(i));
        lo = MP_CRC_LO(i);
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
