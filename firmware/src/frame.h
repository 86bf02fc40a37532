/*
 * Framing of protocol/spec.md: CRC-16/CCITT-FALSE (S3), COBS (S2), body = header | payload |
 * crc (S4). Portable C: compiled for the AVR and, in the tests, for the host.
 */
#ifndef MP_FRAME_H
#define MP_FRAME_H

#include <stdint.h>

#include "protocol.h"

/* S3.1: poly 0x1021, init 0xFFFF, no reflection, no final XOR. Table-driven (frame.c). */
/* The table's high bytes, then its low bytes, 256-aligned: an index is just the low byte of
 * the address (the framer's inner loop, link.c). In RAM, or on a board with
 * MP_BOARD_CRC_IN_FLASH (the 328P's 2 KiB) a constant in flash read with lpm: then read it
 * through MP_CRC_HI / MP_CRC_LO only. */
#include "mousepose_config.h"
#if MP_BOARD_CRC_IN_FLASH && defined(__AVR__) && !defined(MP_HOST_TEST)
#define MP_CRC_FLASH 1
#include <avr/pgmspace.h>
extern const uint8_t mp_crc_table[2][256];
#define MP_CRC_HI(i) pgm_read_byte(&mp_crc_table[0][(uint8_t)(i)])
#define MP_CRC_LO(i) pgm_read_byte(&mp_crc_table[1][(uint8_t)(i)])
#else
#define MP_CRC_FLASH 0
extern uint8_t mp_crc_table[2][256];
#define MP_CRC_HI(i) (mp_crc_table[0][(uint8_t)(i)])
#define MP_CRC_LO(i) (mp_crc_table[1][(uint8_t)(i)])
#endif
#define mp_crc_hi (mp_crc_table[0])
#define mp_crc_lo (mp_crc_table[1])
uint16_t mp_crc16(const uint8_t *data, uint8_t len);
uint16_t mp_crc16_update(uint16_t crc, uint8_t byte);

/* S2.1: COBS of len (<= MP_BODY_MAX) bytes into out (len + 1 bytes, no delimiter); returns
 * the encoded length. */
uint8_t mp_cobs_encode(const uint8_t *in, uint8_t len, uint8_t *out);
/* Inverse, in place allowed (out <= in). Returns the decoded length, or -1 on a code byte
 * that points past the end (S2.7). */
int16_t mp_cobs_decode(const uint8_t *in, uint8_t len, uint8_t *out);

/* Builds body = version | type | payload | crc into body (payload_len + 4 bytes, the
 * payload may already be in place at body + 2). Returns the body length. */
uint8_t mp_body_build(uint8_t *body, uint8_t type, const uint8_t *payload, uint8_t payload_len);

/* Little-endian field writers/readers (S1.1). */
static inline void mp_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}
static inline void mp_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}
static inline uint16_t mp_get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}
static inline uint32_t mp_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

#endif /* MP_FRAME_H */
