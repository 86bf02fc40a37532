/*
 * InvenSense MPU-6050 (GY-521 boards): registers and the configuration the firmware uses
 * (datasheet PS-MPU-6000A rev 3.4, register map RM-MPU-6000A rev 4.2).
 *
 * One reading per tick, not the FIFO: the host's model of a gyro read is one reading per tick
 * (protocol S6.1.9), and a FIFO drain would add FIFO_COUNT reads and a variable 0..2 samples
 * per tick for nothing the low-pass does not already give. So: DLPF_CFG 2 (98 Hz bandwidth,
 * 2.8 ms delay) with SMPLRT_DIV 0 gives a 1 kHz output rate (SMPLRT_DIV follows a slower
 * tick: 500 Hz at a 500 Hz tick); the tick (1 kHz) reads the latest
 * output, and the 98 Hz low-pass leaves nothing near the 500 Hz Nyquist rate of the reads
 * (-15 dB at 500 Hz for its 2nd-order response), so motor vibration does not alias into the
 * heading, and reading a sample twice or missing one (the chip's clock against ours) costs
 * the difference of two neighbouring samples of a signal already smooth at 98 Hz.
 */
#include "gyro_chip.h"
#include "mousepose_config.h"
#include "protocol.h"

#define MPU6050_ADDR_AD0_LOW  0x68u
#define MPU6050_ADDR_AD0_HIGH 0x69u
#define MPU6050_REG_SMPLRT_DIV  0x19u
#define MPU6050_REG_CONFIG      0x1Au
#define MPU6050_REG_GYRO_CONFIG 0x1Bu
#define MPU6050_REG_GYRO_XOUT_H 0x43u /* .. GYRO_ZOUT_L 0x48, big-endian */
#define MPU6050_REG_PWR_MGMT_1  0x6Bu
#define MPU6050_REG_WHO_AM_I    0x75u
#define MPU6050_WHO_AM_I        0x68u /* whatever AD0 is */

#define MPU6050_PWR_MGMT_1_PLL_X 0x01u /* SLEEP off, clock = PLL with the X gyro reference */
#define MPU6050_DLPF_CFG_98HZ    0x02u /* gyro 98 Hz, 2.8 ms delay; Fs 1 kHz */
/* Output rate 1 kHz / (1 + SMPLRT_DIV): the tick's rate up to 1 kHz (one fresh sample per read;
 * a faster tick reads a sample more than once, which the per-tick sum weighs right). */
#define MPU6050_SMPLRT_DIV (MP_TICK_HZ < 1000u ? 1000u / MP_TICK_HZ - 1u : 0u)
_Static_assert(MP_TICK_HZ >= 1000u || 1000u % MP_TICK_HZ == 0u, "the tick must divide 1 kHz");
#define MPU6050_FS_SEL_250DPS    0x00u /* +-250 dps: 131 LSB/(deg/s) */
/* Gyroscope start-up time from sleep: 30 ms typical (datasheet 6.1); 5 ms more for the PLL. */
#define MPU6050_T_GYRO_STARTUP_MS 35u

static const gyro_reg_write_t mpu6050_init[] = {
    {MPU6050_REG_PWR_MGMT_1, MPU6050_PWR_MGMT_1_PLL_X},
    {MPU6050_REG_SMPLRT_DIV, (uint8_t)MPU6050_SMPLRT_DIV},
    {MPU6050_REG_CONFIG, MPU6050_DLPF_CFG_98HZ},
    {MPU6050_REG_GYRO_CONFIG, MPU6050_FS_SEL_250DPS},
};

const gyro_chip_t gyro_chip_mpu6050 = {
    .info_chip = MP_GYRO_CHIP_MPU6050,
    .addr = {MPU6050_ADDR_AD0_LOW, MPU6050_ADDR_AD0_HIGH},
    .who_am_i_reg = MPU6050_REG_WHO_AM_I,
    .who_am_i = MPU6050_WHO_AM_I,
    .init = mpu6050_init,
    .n_init = sizeof mpu6050_init / sizeof mpu6050_init[0],
    .rate_reg = MPU6050_REG_GYRO_XOUT_H,
    .big_endian = true,
    .range_dps = 250u,
    .lsb_per_dps_x1000 = 131000ul,
    .odr_hz = (uint16_t)(1000u / (1u + MPU6050_SMPLRT_DIV)),
    .lpf_hz = 98u,
    .startup_ms = MPU6050_T_GYRO_STARTUP_MS,
};
