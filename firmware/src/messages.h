/*
 * Payload encoders of the device->host messages and the decoder of host->device commands,
 * field by field as in protocol/spec.md S6 and S8. Portable C.
 */
#ifndef MP_MESSAGES_H
#define MP_MESSAGES_H

#include <stdint.h>

#include "protocol.h"

/* Packed: byte for byte one sensor's 10 bytes of an S6.1 SAMPLE payload (little-endian
 * machines: the AVR, the host tests), so the tick's snapshot is the payload itself. */
typedef struct __attribute__((packed)) {
    uint8_t status;
    int32_t x_counts;
    int32_t y_counts;
    uint8_t quality;
} mp_sample_sensor_t;
_Static_assert(sizeof(mp_sample_sensor_t) == 10u, "S6.1 sensor block");
_Static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the wire is little-endian (S1.1)");

/* Packed: byte for byte the S6.1.9 gyro block (1.4) after the sensors of a gyro build. */
typedef struct __attribute__((packed)) {
    uint8_t status;
    int32_t x_sum, y_sum, z_sum;
} mp_sample_gyro_t;
_Static_assert(sizeof(mp_sample_gyro_t) == MP_SAMPLE_GYRO_LEN, "S6.1.9 gyro block");

typedef struct {
    uint8_t fw_major, fw_minor, fw_patch;
    uint8_t n;
    uint16_t tick_hz, frame_hz, cpi;
    uint32_t baud;
    uint8_t wiring, reset_cause;
    uint32_t build_id;
    uint8_t product_id1[8], product_id2[8];
    uint8_t board; /* 1.2 */
    /* 1.4 (S6.2): the gyro */
    uint8_t gyro, gyro_chip, gyro_addr, gyro_who_am_i;
    uint16_t gyro_range_dps;
    uint32_t gyro_lsb_per_dps_x1000;
    uint16_t gyro_read_hz, gyro_odr_hz, gyro_lpf_hz;
    /* 1.4 timing block (spec S6.2.3) */
    uint8_t info_kind, info_tag;
    uint16_t latch_delay_ns, latch_jitter_ns, latch_step_ns;
    uint16_t sclk_period_ns, hold_ns, burst_us;
    uint16_t resync_low_us, resync_idle_us;
    uint16_t resync_skip_ticks;
    uint16_t resync_first_ms, resync_max_ms, fallback_resync_ms;
} mp_info_t;

typedef struct {
    uint32_t t_us, ticks, tick_overruns, frames_sent, frames_dropped, tx_bytes_dropped,
        bad_commands;
    uint8_t n;
    uint16_t reinits[8];
    uint32_t read_errors[8];
} mp_health_t;

/* Each writes the payload into p and returns its length. */
uint8_t mp_encode_sample(uint8_t *p, uint16_t seq, uint32_t t_us, uint8_t n,
                         const mp_sample_sensor_t *sensors);
uint8_t mp_encode_info(uint8_t *p, const mp_info_t *info);
uint8_t mp_encode_health(uint8_t *p, const mp_health_t *h);
uint8_t mp_encode_ack(uint8_t *p, uint8_t tag, uint8_t cmd, uint32_t value);
uint8_t mp_encode_nak(uint8_t *p, uint8_t tag, uint8_t cmd, uint8_t reason);

/* A command body (COBS-decoded) checked per S8.3 up to BAD_LENGTH; range checks need the
 * device state and are the caller's (OUT_OF_RANGE). */
typedef struct {
    uint8_t nak;   /* 0 = valid, else the S8.3 reason */
    uint8_t type;  /* 0 if it could not be trusted */
    uint8_t tag;
    uint32_t arg;  /* frame_hz, cpi or token */
} mp_command_t;

void mp_decode_command(const uint8_t *body, int16_t len, mp_command_t *cmd);

#endif /* MP_MESSAGES_H */
