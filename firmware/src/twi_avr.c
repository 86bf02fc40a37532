/*
 * The AVR's hardware TWI as the gyro's I2C master (twi_port.h), interrupt-driven: the tick
 * starts a transaction after the mice's reads and the TWI interrupt runs it byte by byte
 * (~10 interrupts of ~50 cycles for a 6-byte read) while the tick and the main loop go on.
 * The tick masks this interrupt from its entry to the MOTION_STATUS latch (board_avr.c), so a
 * late transaction cannot shift the latch: the TWI just holds SCL low meanwhile, which I2C
 * allows (no minimum clock rate).
 */
#include "mousepose_config.h"
#if !defined(MP_HOST_TEST) && MP_GYRO
#include "twi_port.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/twi.h>

/* SCL = F_CPU / (16 + 2 TWBR * prescaler); prescaler 1. */
#define TWI_TWBR ((F_CPU / MP_GYRO_I2C_HZ - 16u) / 2u)
_Static_assert(TWI_TWBR >= 10u && TWI_TWBR <= 255u, "MP_GYRO_I2C_HZ out of the TWI's range");

#define TWCR_RUN (_BV(TWEN) | _BV(TWIE) | _BV(TWINT))

static struct {
    const uint8_t *w;
    uint8_t *r;
    uint8_t addr, wlen, rlen, i;
    volatile uint8_t result;
} t;

void twi_init(void)
{
    TWSR = 0; /* prescaler 1 */
    TWBR = (uint8_t)TWI_TWBR;
    TWCR = _BV(TWEN);
    t.result = TWI_IDLE;
}

void twi_start(uint8_t addr, const uint8_t *w, uint8_t wlen, uint8_t *r, uint8_t rlen)
{
    t.addr = (uint8_t)(addr << 1);
    t.w = w;
    t.wlen = wlen;
    t.r = r;
    t.rlen = rlen;
    t.i = 0;
    t.result = TWI_BUSY;
    TWCR = TWCR_RUN | _BV(TWSTA);
}

twi_result_t twi_take(void)
{
    uint8_t r = t.result;
    if (r != TWI_BUSY) {
        t.result = TWI_IDLE;
    }
    return (twi_result_t)r;
}

void twi_abort(void)
{
    TWCR = 0; /* TWI off: both pins released, the state machine reset */
    TWCR = _BV(TWEN);
    t.result = TWI_IDLE;
}

static inline void finish(uint8_t result)
{
    TWCR = _BV(TWEN) | _BV(TWINT) | _BV(TWSTO);
    t.result = result;
}

ISR(TWI_vect)
{
    switch (TW_STATUS) {
    case TW_START:
        TWDR = t.addr | (t.wlen ? TW_WRITE : TW_READ);
        TWCR = TWCR_RUN;
        break;
    case TW_REP_START:
        TWDR = t.addr | TW_READ;
        t.i = 0;
        TWCR = TWCR_RUN;
        break;
    case TW_MT_SLA_ACK:
    case TW_MT_DATA_ACK:
        if (t.i < t.wlen) {
            TWDR = t.w[t.i++];
            TWCR = TWCR_RUN;
        } else if (t.rlen) {
            TWCR = TWCR_RUN | _BV(TWSTA); /* repeated START, then SLA+R */
        } else {
            finish(TWI_DONE);
        }
        break;
    case TW_MR_DATA_ACK:
        t.r[t.i++] = TWDR;
        /* fall through */
    case TW_MR_SLA_ACK:
        TWCR = (uint8_t)(TWCR_RUN | (t.i + 1u < t.rlen ? _BV(TWEA) : 0));
        break;
    case TW_MR_DATA_NACK: /* the last byte, NACKed by us as it should be */
        t.r[t.i] = TWDR;
        finish(TWI_DONE);
        break;
    case TW_MT_SLA_NACK:
    case TW_MT_DATA_NACK:
    case TW_MR_SLA_NACK:
        finish(TWI_NACK);
        break;
    default: /* bus error, arbitration lost */
        TWCR = 0;
        TWCR = _BV(TWEN);
        t.result = TWI_ERROR;
        break;
    }
}
#endif
