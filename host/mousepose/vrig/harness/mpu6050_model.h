/*
 * An InvenSense MPU-6050 at register level on simavr's TWI (avr_twi.h messages), as the
 * firmware's gyro layer sees a GY-521 board: 7-bit address 0x68 (AD0 low), a register pointer
 * set by the first byte written after SLA+W and auto-incremented by every byte read or
 * written, WHO_AM_I 0x75 = 0x68, PWR_MGMT_1 0x6B = 0x40 after power-up (SLEEP: the outputs
 * hold), SMPLRT_DIV 0x19, CONFIG 0x1A (DLPF_CFG), GYRO_CONFIG 0x1B (FS_SEL bits 4:3),
 * GYRO_XOUT_H..GYRO_ZOUT_L 0x43..0x48 (big-endian two's complement).
 *
 * The harness calls mpu6050_model_sample() once per millisecond of its clock (the chip's
 * internal 1 kHz rate with the DLPF on) with the rates the gyro model (kinesim/gyro.py) says
 * the chip measures, in LSB at +-250 dps, before the 16-bit clip: the model keeps every
 * (1 + SMPLRT_DIV)-th one, divides by 2^FS_SEL and clips to the register (saturation). An
 * output sample that arrives while a transaction addressed to the chip is on the bus is
 * applied at its STOP (the chip's burst reads see one sample). After SLEEP is cleared the
 * outputs start updating 30 ms later (gyro start-up, datasheet 6.1). Faults: unplugged (no
 * ACK; a replug powers the chip up again: SLEEP, registers reset), stuck (the outputs stop
 * updating; the bus still answers). Not modelled: DLPF_CFG 0/7's 8 kHz rate (the outputs still
 * update at 1 kHz / (1 + SMPLRT_DIV)), the accelerometer and temperature registers (read 0),
 * the FIFO.
 */
#ifndef MPU6050_MODEL_H
#define MPU6050_MODEL_H

#include <stdbool.h>
#include <stdint.h>

struct avr_t;
struct avr_twi_t;

/* The chip emulated (the rig's imu=): the MPU-6050, or, the same way at its own registers, an
 * ST LSM6DSO / LSM6DS3 (0x6B, WHO_AM_I 0x0F = 0x6C / 0x69, CTRL2_G ODR/FS, CTRL3_C SW_RESET,
 * OUTX_L_G..OUTZ_H_G 0x22..0x27 little-endian, powered down until CTRL2_G sets a rate, 70 ms
 * turn-on; its outputs update at the rig's 1 kHz, not at the chip's 1.66 kHz). */
enum { MPU6050_MODEL_MPU6050 = 0, MPU6050_MODEL_LSM6DSO = 1, MPU6050_MODEL_LSM6DS3 = 2 };

typedef struct {
    struct avr_t *avr;
    uint8_t kind;          /* MPU6050_MODEL_* */
    bool attached, present, stuck;
    uint8_t reg[128];
    uint8_t ptr;           /* register pointer */
    bool selected, reading, first_write, pending;
    int32_t pending_raw[3]; /* a sample waiting for the bus to go idle */
    uint32_t since_sample;  /* internal samples since the last output one */
    uint32_t awake_ms;      /* internal samples since SLEEP was cleared */
    /* what happened, for tests */
    uint32_t samples, transactions, nacked, reg_writes, powerups;
    int64_t out_sum[3];     /* sum of every output sample the chip produced (its own truth) */
    struct avr_twi_t *twi;
    bool twi_owed;          /* a TWI status is waiting for its interrupt routine */
} mpu6050_model_t;

/* Connects the model to the AVR's TWI (present: powered and on the bus). */
void mpu6050_model_attach(mpu6050_model_t *m, struct avr_t *avr, bool present, int kind);
/* Plug (power up: reset state) or unplug the board. */
void mpu6050_model_plug(mpu6050_model_t *m, bool present);
void mpu6050_model_stuck(mpu6050_model_t *m, bool stuck);
/* One internal 1 kHz sample: the measured rates, LSB at the chip's +-250 dps sensitivity
 * (MPU-6050 131 LSB/dps, LSM6DS 114.29), unclipped. */
void mpu6050_model_sample(mpu6050_model_t *m, const int32_t raw250[3]);
/* After every instruction: the TWI interrupt as the AVR's level-triggered TWINT would take it
 * (simavr 1.6 loses one raised while TWIE is masked; mpu6050_model.c). */
void mpu6050_model_after_step(mpu6050_model_t *m);

#endif
