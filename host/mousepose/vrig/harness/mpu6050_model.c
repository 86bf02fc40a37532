/* See mpu6050_model.h. */
#include "mpu6050_model.h"

#include <string.h>

#include <simavr/avr_twi.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_interrupts.h>
#include <simavr/sim_io.h>
#include <simavr/sim_irq.h>

#define REG_SMPLRT_DIV  0x19u
#define REG_GYRO_CONFIG 0x1Bu
#define REG_PWR_MGMT_1  0x6Bu
#define PWR_SLEEP       0x40u
#define DEVICE_RESET    0x80u
#define REG_CTRL2_G     0x11u /* LSM6DS: ODR_G 7:4 (0: power-down), FS_G 3:2 */
#define REG_CTRL3_C     0x12u /* LSM6DS: SW_RESET bit 0; 0x04 (IF_INC) after power-up */

/* What differs between the chips, as data (datasheets: MPU-6000A rev 3.4 / RM rev 4.2;
 * LSM6DSO DS12140 rev 2; LSM6DS3 DS10500 rev 7). */
typedef struct {
    uint8_t addr, who_reg, who, out_reg;
    bool big_endian;
    uint8_t fs_reg, fs_shift; /* full scale bits (0: +-250 dps; each step halves the LSB/dps) */
    uint8_t startup_ms;       /* gyro start-up / turn-on time */
} chip_t;

static const chip_t chips[] = {
    [MPU6050_MODEL_MPU6050] = {0x68u, 0x75u, 0x68u, 0x43u, true, REG_GYRO_CONFIG, 3u, 30u},
    [MPU6050_MODEL_LSM6DSO] = {0x6Bu, 0x0Fu, 0x6Cu, 0x22u, false, REG_CTRL2_G, 2u, 70u},
    [MPU6050_MODEL_LSM6DS3] = {0x6Bu, 0x0Fu, 0x69u, 0x22u, false, REG_CTRL2_G, 2u, 70u},
};

static bool is_mpu(const mpu6050_model_t *m) { return m->kind == MPU6050_MODEL_MPU6050; }

/* The gyro runs: MPU-6050 out of SLEEP; LSM6DS with an output data rate set. */
static bool awake(const mpu6050_model_t *m)
{
    return is_mpu(m) ? !(m->reg[REG_PWR_MGMT_1] & PWR_SLEEP) : (m->reg[REG_CTRL2_G] >> 4) != 0;
}

static void power_up(mpu6050_model_t *m)
{
    const chip_t *c = &chips[m->kind];
    memset(m->reg, 0, sizeof m->reg);
    if (is_mpu(m)) {
        m->reg[REG_PWR_MGMT_1] = PWR_SLEEP;
    } else {
        m->reg[REG_CTRL3_C] = 0x04u;
    }
    m->reg[c->who_reg] = c->who;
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
    if ((is_mpu(m) && r == REG_PWR_MGMT_1 && (v & DEVICE_RESET)) ||
        (!is_mpu(m) && r == REG_CTRL3_C && (v & 0x01u))) {
        power_up(m);
        return;
    }
    bool was = awake(m);
    if (r != chips[m->kind].who_reg && r < sizeof m->reg) {
        m->reg[r] = v;
    }
    if (!was && awake(m)) {
        m->awake_ms = 0; /* the gyro starts up */
    }
}

static void put_outputs(mpu6050_model_t *m, const int32_t raw250[3])
{
    const chip_t *c = &chips[m->kind];
    unsigned fs = (m->reg[c->fs_reg] >> c->fs_shift) & 3u;
    for (int a = 0; a < 3; a++) {
        int32_t v = raw250[a] >> fs; /* half the LSB per dps at each range step */
        if (v > 32767) v = 32767;
        if (v < -32768) v = -32768;
        uint8_t hi = (uint8_t)((uint16_t)v >> 8), lo = (uint8_t)v;
        m->reg[c->out_reg + 2 * a] = c->big_endian ? hi : lo;
        m->reg[c->out_reg + 2 * a + 1] = c->big_endian ? lo : hi;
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
        if ((v.u.twi.addr >> 1) == chips[m->kind].addr) {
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

void mpu6050_model_attach(mpu6050_model_t *m, struct avr_t *avr, bool present, int kind)
{
    memset(m, 0, sizeof *m);
    m->avr = avr;
    m->kind = (uint8_t)kind;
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
    if (!m->present || !awake(m)) return;
    if (m->awake_ms < chips[m->kind].startup_ms) {
        m->awake_ms++;
        return;
    }
    uint32_t div = is_mpu(m) ? 1u + m->reg[REG_SMPLRT_DIV] : 1u;
    if (++m->since_sample < div) return;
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
