/*
 * The I2C bus as seen by the gyro layer: one transaction at a time, run by the MCU's hardware
 * TWI from its interrupt, so starting one costs the tick a few register writes and the bus
 * bytes go out while the CPU reads the mice. A transaction is a write of `wlen` bytes (the
 * register address, then any values) and, if `rlen` > 0, a repeated START and a read of
 * `rlen` bytes (ACK on all but the last), then STOP. On the AVR this is twi_avr.c (TWI0:
 * MEGA D20 SDA / D21 SCL, 328P A4 SDA / A5 SCL); the virtual rig runs it in simavr against
 * its register-level MPU-6050 (host/mousepose/vrig/harness/mpu6050_model.c).
 */
#ifndef MP_TWI_PORT_H
#define MP_TWI_PORT_H

#include <stdbool.h>
#include <stdint.h>

#define TWI_W_MAX 2u /* register address + one value */
#define TWI_R_MAX 6u /* three 16-bit rates */

typedef enum {
    TWI_IDLE = 0, /* nothing started since the last twi_take() */
    TWI_BUSY,     /* on the bus */
    TWI_DONE,     /* every byte ACKed (reads: the bytes are in the buffer) */
    TWI_NACK,     /* the address or a written byte was not acknowledged: nobody there */
    TWI_ERROR,    /* bus error or lost arbitration (a glitch, a line held low) */
} twi_result_t;

void twi_init(void);
/* Starts a transaction to 7-bit address `addr` (the bus must not be BUSY). `r` receives the
 * read bytes; it must stay valid until the transaction ends. */
void twi_start(uint8_t addr, const uint8_t *w, uint8_t wlen, uint8_t *r, uint8_t rlen);
/* The last transaction's result; DONE/NACK/ERROR are returned once, then IDLE. */
twi_result_t twi_take(void);
/* Ends a transaction that is still BUSY (a slave stretching the clock forever, a line held
 * low): the TWI is reset and releases both lines. */
void twi_abort(void);

#endif /* MP_TWI_PORT_H */
