/*
 * The gyro chips the firmware knows, one file each (mpu6050.c, lsm6ds.c): what the gyro layer
 * (gyro.c) needs of a chip, as data. A chip is found by its WHO_AM_I at one of its addresses,
 * configured by a short list of register writes (one per tick), then read every tick with one
 * burst of its three rate registers. Adding a chip = one file with one of these and a line in
 * gyro_chips[] (gyro.c).
 */
#ifndef MP_GYRO_CHIP_H
#define MP_GYRO_CHIP_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    uint8_t reg, value;
} gyro_reg_write_t;

typedef struct {
    uint8_t info_chip;          /* INFO gyro_chip (protocol.h MP_GYRO_CHIP_*) */
    uint8_t addr[2];            /* 7-bit I2C addresses, probed in this order */
    uint8_t who_am_i_reg, who_am_i;
    const gyro_reg_write_t *init; /* written in order after a reset or a replug */
    uint8_t n_init;
    uint8_t rate_reg;           /* first of X, Y, Z: 6 bytes, the chip auto-increments */
    bool big_endian;            /* each rate's high byte first */
    /* What INFO tells the host (spec S6.2, 1.4). */
    uint16_t range_dps;
    uint32_t lsb_per_dps_x1000;
    uint16_t odr_hz, lpf_hz;
    /* Readings after the init writes that are not yet valid (the gyro's start-up). */
    uint16_t startup_ms;
} gyro_chip_t;

extern const gyro_chip_t gyro_chip_mpu6050;
extern const gyro_chip_t gyro_chip_lsm6dso;
extern const gyro_chip_t gyro_chip_lsm6ds3;

#endif
