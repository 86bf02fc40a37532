/*
 * ST LSM6DSO (SparkFun OTOS's IMU) and LSM6DS3: one register layout for the gyro part, two
 * WHO_AM_I values (LSM6DSO datasheet DS12140 rev 2, LSM6DS3 DS10500 rev 7).
 *
 * ODR 1.66 kHz at +-250 dps (CTRL2_G = 0x80): the chip's own low-pass at that rate is ~400 Hz
 * wide (LSM6DSO table 18, LPF1 default), read once per 1 kHz tick. BDU (CTRL3_C bit 6) keeps
 * the high and low bytes of one output together; IF_INC (bit 2, the default) auto-increments.
 */
#include "gyro_chip.h"
#include "protocol.h"

#define LSM6DS_ADDR_SA0_LOW  0x6Au
#define LSM6DS_ADDR_SA0_HIGH 0x6Bu
#define LSM6DS_REG_WHO_AM_I  0x0Fu
#define LSM6DS_REG_CTRL2_G   0x11u
#define LSM6DS_REG_CTRL3_C   0x12u
#define LSM6DS_REG_OUTX_L_G  0x22u /* .. OUTZ_H_G 0x27, little-endian */
#define LSM6DSO_WHO_AM_I     0x6Cu
#define LSM6DS3_WHO_AM_I     0x69u

#define LSM6DS_CTRL2_G_1666HZ_250DPS 0x80u /* ODR_G 1000b = 1.66 kHz, FS_G 00 = 250 dps */
#define LSM6DS_CTRL3_C_BDU_IF_INC    0x44u
/* Gyroscope turn-on time: 70 ms max (LSM6DSO table 3, ODR > 104 Hz), rounded up. */
#define LSM6DS_T_GYRO_ON_MS 80u

static const gyro_reg_write_t lsm6ds_init[] = {
    {LSM6DS_REG_CTRL3_C, LSM6DS_CTRL3_C_BDU_IF_INC},
    {LSM6DS_REG_CTRL2_G, LSM6DS_CTRL2_G_1666HZ_250DPS},
};

#define LSM6DS_CHIP(chip, who)                                                    \
    {                                                                             \
        .info_chip = (chip), .addr = {LSM6DS_ADDR_SA0_HIGH, LSM6DS_ADDR_SA0_LOW}, \
        .who_am_i_reg = LSM6DS_REG_WHO_AM_I, .who_am_i = (who),                   \
        .init = lsm6ds_init, .n_init = sizeof lsm6ds_init / sizeof lsm6ds_init[0], \
        .rate_reg = LSM6DS_REG_OUTX_L_G, .big_endian = false, .range_dps = 250u,  \
        .lsb_per_dps_x1000 = 114286ul, /* 8.75 mdps/LSB */                        \
        .odr_hz = 1666u, .lpf_hz = 400u, .startup_ms = LSM6DS_T_GYRO_ON_MS,       \
    }

const gyro_chip_t gyro_chip_lsm6dso = LSM6DS_CHIP(MP_GYRO_CHIP_LSM6DSO, LSM6DSO_WHO_AM_I);
const gyro_chip_t gyro_chip_lsm6ds3 = LSM6DS_CHIP(MP_GYRO_CHIP_LSM6DS3, LSM6DS3_WHO_AM_I);
