/* See mpu6050_model.h. */
#include "mpu6050_model.h"

#include <string.h>

#include <simavr/avr_twi.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_interrupts.h>
#include <simavr/sim_io.h>
#include <simavr/sim_irq.h>

#define REG_SMPLRT_DIV  0x19u
#define REG_CONFIG      0x1Au
#define REG_GYRO_CONFIG 0x1Bu
#define REG_GYRO_XOUT_H 0x43u
#define REG_PWR_MGMT_1  0x6Bu
#define REG_WHO_AM_I    0x75u
#define PWR_SLEEP       0x40u
#define DEVICE_RESET    0x80u
#define STARTUP_MS      30u

static void power_up(mpu6050_model_t *m)
{
    memset(m->reg, 0, sizeof m->reg);
    m->reg[REG_PWR_MGMT_1] = PWR_SLEEP;
    m->reg[REG_WHO_AM_I] = MPU6050_MODEL_ADDR;
    m->selected = m->reading = m->pending = false;
    m->since_sample = m->awake_ms = 0;
    m->powerups++;
}

static void reply(mpu6050_model_t *m, uint8_t cond, uint8_t addr, uint8_t data)
{
    avr_raise_irq(avr_io_getirq(m->avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT),
                  avr_twi_irq_msg(cond, addr, data));
}

static void write_reg(mpu6050_model_t *m, uint8_t r, uint8_t v)
{
    m->reg_writes++;
    if (r == REG_PWR_MGMT_1) {
        if (v & DEVICE_RESET) {
            power_up(m);
            return;
        }
        if ((m->reg[r] & PWR_SLEEP) && !(v & PWR_SLEEP)) {
            m->awake_ms = 0; /* the gyro starts up */
        }
    }
    if (r != REG_WHO_AM_I && r < sizeof m->reg) {
        m->reg[r] = v;
    }
}

static void put_outputs(mpu6050_model_t *m, const int32_t raw250[3])
{
    unsigned fs = (m->reg[REG_GYRO_CONFIG] >> 3) & 3u;
    for (int a = 0; a < 3; a++) {
        int32_t v = raw250[a] >> fs; /* 131 / 2^FS_SEL LSB per dps */
        if (v > 32767) v = 32767;
        if (v < -32768) v = -32768;
        m->reg[REG_GYRO_XOUT_H + 2 * a] = (uint8_t)((uint16_t)v >> 8);
        m->reg[REG_GYRO_XOUT_H + 2 * a + 1] = (uint8_t)v;
        m->out_sum[a] += v;
    }
}

static void on_twi(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    mpu6050_model_t *m = param;
    avr_twi_msg_irq_t v;
    v.u.v = value;
    uint8_t msg = v.u.twi.msg;
    if (msg & TWI_COND_STOP) {
        if (m->selected && m->pending) {
            m->pending = false;
            put_outputs(m, m->pending_raw);
        }
        m->selected = false;
    }
    if (!m->present) {
        if (msg & TWI_COND_START) m->nacked++;
        return; /* nobody drives SDA: every address and byte is NACKed */
    }
    if (msg & TWI_COND_START) { /* START or repeated START, with the address byte */
        if ((v.u.twi.addr >> 1) == MPU6050_MODEL_ADDR) {
            if (!m->selected) m->transactions++;
            m->selected = true;
            m->reading = (v.u.twi.addr & 1u) != 0;
            m->first_write = !m->reading;
            reply(m, TWI_COND_ACK, v.u.twi.addr, 1);
        } else {
            if (m->selected && m->pending) {
                m->pending = false;
                put_outputs(m, m->pending_raw);
            }
            m->selected = false;
            m->nacked++;
        }
        return;
    }
    if (!m->selected) return;
    if (msg & TWI_COND_WRITE) {
        reply(m, TWI_COND_ACK, v.u.twi.addr, 1);
        if (m->first_write) {
            m->ptr = v.u.twi.data & 0x7Fu;
            m->first_write = false;
        } else {
            write_reg(m, m->ptr, v.u.twi.data);
            m->ptr = (uint8_t)((m->ptr + 1u) & 0x7Fu);
        }
    } else if (msg & TWI_COND_READ) {
        reply(m, TWI_COND_READ, v.u.twi.addr, m->reg[m->ptr]);
        m->ptr = (uint8_t)((m->ptr + 1u) & 0x7Fu);
    }
}

/* simavr 1.6's TWI raises its interrupt once per status and keeps TWINT set for good
 * (raise_sticky), so an interrupt raised while TWIE is off is never taken, and a pending one
 * masked before it is taken is dropped. On the AVR, TWINT is a level until the interrupt
 * routine clears it: the model owes the firmware that interrupt until the routine runs. */
static void on_twi_status(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    mpu6050_model_t *m = param;
    m->twi_owed = value != 0xF8u; /* TWI_NO_STATE is set without an interrupt */
}

static void on_twi_running(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    mpu6050_model_t *m = param;
    if (value) m->twi_owed = false;
}

static avr_twi_t *find_twi(struct avr_t *avr)
{
    for (avr_io_t *io = avr->io_port; io; io = io->next) {
        if (!strcmp(io->kind, "twi")) return (avr_twi_t *)io;
    }
    return NULL;
}

void mpu6050_model_attach(mpu6050_model_t *m, struct avr_t *avr, bool present)
{
    memset(m, 0, sizeof *m);
    m->avr = avr;
    m->attached = true;
    m->present = present;
    power_up(m);
    m->powerups = present ? 1u : 0u;
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), on_twi,
                            m);
    m->twi = find_twi(avr);
    if (m->twi) {
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS),
                                on_twi_status, m);
        avr_irq_register_notify(m->twi->twi.irq + AVR_INT_IRQ_RUNNING, on_twi_running, m);
    }
}

void mpu6050_model_plug(mpu6050_model_t *m, bool present)
{
    if (present && !m->present) power_up(m);
    m->present = present;
    if (!present) m->selected = false;
}

void mpu6050_model_stuck(mpu6050_model_t *m, bool stuck) { m->stuck = stuck; }

void mpu6050_model_sample(mpu6050_model_t *m, const int32_t raw250[3])
{
    if (!m->present || (m->reg[REG_PWR_MGMT_1] & PWR_SLEEP)) return;
    if (m->awake_ms < STARTUP_MS) {
        m->awake_ms++;
        return;
    }
    if (++m->since_sample < 1u + m->reg[REG_SMPLRT_DIV]) return;
    m->since_sample = 0;
    if (m->stuck) return;
    m->samples++;
    if (m->selected) { /* a burst read in progress sees the sample before */
        memcpy(m->pending_raw, raw250, sizeof m->pending_raw);
        m->pending = true;
        return;
    }
    put_outputs(m, raw250);
}

void mpu6050_model_after_step(mpu6050_model_t *m)
{
    avr_twi_t *twi = m->twi;
    if (!m->twi_owed || !twi) return;
    avr_int_vector_t *vec = &twi->twi;
    if (!vec->pending && avr_regbit_get(m->avr, vec->enable) && avr_regbit_get(m->avr, twi->twen)) {
        avr_raise_interrupt(m->avr, vec);
    }
}
