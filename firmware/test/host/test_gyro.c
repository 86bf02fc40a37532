/*
 * The gyro layer (src/gyro.c with the chip files) on the host, against a fake TWI that plays
 * each transaction at once against a register-level MPU-6050 (or nobody, or a wrong chip): the
 * probe, the configuration, the start-up discard, the per-tick sums and their 32-bit wrap,
 * dropped SAMPLEs, unplug / replug, stuck outputs, a hung bus. Prints `key value` lines that
 * tests/test_firmware_gyro_host.py checks against spec S6.1.9.
 */
#include <stdio.h>
#include <string.h>

#include "gyro.h"
#include "protocol.h"
#include "twi_port.h"

/* ---- the fake bus and chip ------------------------------------------------------------- */
static struct {
    bool present, stuck, hang;
    uint8_t who;      /* WHO_AM_I at 0x75 */
    uint8_t reg[128];
    int16_t rate[3];  /* the outputs of the next sample */
    twi_result_t result;
    unsigned aborts, transactions;
} chip;

static void chip_power_up(void)
{
    memset(chip.reg, 0, sizeof chip.reg);
    chip.reg[0x6B] = 0x40; /* SLEEP */
    chip.reg[0x75] = chip.who;
}

void twi_init(void) { chip.result = TWI_IDLE; }

void twi_start(uint8_t addr, const uint8_t *w, uint8_t wlen, uint8_t *r, uint8_t rlen)
{
    chip.transactions++;
    if (chip.hang) {
        chip.result = TWI_BUSY;
        return;
    }
    if (!chip.present || addr != 0x68) {
        chip.result = TWI_NACK;
        return;
    }
    uint8_t p = w[0];
    if (wlen == 2) chip.reg[p] = w[1];
    bool awake = !(chip.reg[0x6B] & 0x40);
    if (awake && !chip.stuck) { /* the chip's latest sample, big-endian */
        for (int a = 0; a < 3; a++) {
            chip.reg[0x43 + 2 * a] = (uint8_t)((uint16_t)chip.rate[a] >> 8);
            chip.reg[0x44 + 2 * a] = (uint8_t)chip.rate[a];
        }
    }
    for (uint8_t i = 0; i < rlen; i++) r[i] = chip.reg[(p + i) & 0x7F];
    chip.result = TWI_DONE;
}

twi_result_t twi_take(void)
{
    twi_result_t r = chip.result;
    if (r != TWI_BUSY) chip.result = TWI_IDLE;
    return r;
}

void twi_abort(void)
{
    chip.aborts++;
    chip.result = TWI_IDLE;
}

/* ---- scenarios ----------------------------------------------------------------------- */
static gyro_t g;
static mp_sample_gyro_t out;
static unsigned tick;

static void ticks(unsigned n)
{
    while (n--) {
        tick++;
        chip.rate[0]++; /* x moves every reading: never stuck unless frozen */
        gyro_tick(&g);
    }
}

static uint8_t frame(void)
{
    gyro_take_frame(&g, &out);
    return out.status;
}

static void boot(bool present, uint8_t who)
{
    memset(&chip, 0, sizeof chip);
    chip.present = present;
    chip.who = who;
    chip_power_up();
    tick = 0;
    gyro_init(&g);
}

int main(void)
{
    /* a chip at power-up: the first tick whose reading is summed */
    boot(true, 0x68);
    chip.rate[2] = 1310;
    unsigned first_ok = 0;
    for (unsigned i = 0; i < 200 && !first_ok; i++) {
        ticks(1);
        if (frame() & MP_GYRO_ST_OK) first_ok = tick;
    }
    printf("first_ok_tick %u\nchip %u\naddr %u\nwrites %u %u %u %u\n", first_ok,
           g.chip ? g.chip->info_chip : 0u, g.addr, chip.reg[0x6B], chip.reg[0x19], chip.reg[0x1A],
           chip.reg[0x1B]);
    /* sums: 1000 ticks at 1310, frames of 2 ticks, every other frame dropped (NULL) */
    int32_t z0 = out.z_sum;
    for (unsigned i = 0; i < 500; i++) {
        ticks(2);
        if (i % 2) frame();
        else gyro_take_frame(&g, NULL);
    }
    printf("z_sum_1000_ticks %ld\nstatus_steady %u\n", (long)((int64_t)out.z_sum - z0), out.status);
    /* the 32-bit wrap: 70000 readings at the register's limit */
    chip.rate[2] = 32767;
    z0 = out.z_sum;
    ticks(70000);
    uint8_t st = frame();
    printf("wrap_diff %ld\nwrap_expect %ld\nsaturated %u\n",
           (long)(int32_t)((uint32_t)out.z_sum - (uint32_t)z0),
           /* S6.1.9.2: the reading a tick sums was taken in the tick before, so the first of
            * the 70000 is the last one at 1310 */
           (long)(int32_t)(uint32_t)(69999ull * 32767u + 1310u), (st & MP_GYRO_ST_SATURATED) != 0);
    chip.rate[2] = 1310;
    ticks(5);
    frame();
    /* unplug for 200 ticks: the first frame after, and the sums held */
    chip.present = false;
    ticks(1); /* collects the last transaction made while plugged, starts one that fails */
    uint8_t st_last = frame();
    ticks(1);
    uint8_t st_unplug = frame();
    int32_t held = out.z_sum;
    ticks(198);
    uint8_t st_gone = frame();
    printf("last_status %u\nunplug_status %u\ngone_status %u\nheld %d\n", st_last, st_unplug,
           st_gone, out.z_sum == held);
    chip.present = true;
    chip_power_up(); /* replugged: asleep, registers reset */
    unsigned back = 0, reinit = 0;
    for (unsigned i = 0; i < 200 && !back; i++) {
        ticks(1);
        uint8_t s = frame();
        if (s & MP_GYRO_ST_REINIT) reinit = 1;
        if (s & MP_GYRO_ST_OK) back = i + 1;
    }
    printf("back_ticks %u\nreinit %u\nreinits %u\n", back, reinit, g.reinits);
    /* stuck: the outputs freeze (x too) */
    chip.stuck = true;
    unsigned stuck_at = 0;
    for (unsigned i = 0; i < 300 && !stuck_at; i++) {
        ticks(1);
        if (frame() & MP_GYRO_ST_STUCK) stuck_at = i + 1;
    }
    chip.stuck = false;
    printf("stuck_after %u\n", stuck_at);
    /* a hung bus: the transaction never ends */
    ticks(100);
    frame();
    chip.hang = true;
    ticks(3);
    st = frame();
    printf("hang_status %u\naborts %u\n", st, chip.aborts);
    /* nobody, and a chip the firmware does not know */
    boot(false, 0x68);
    ticks(20);
    st = frame();
    printf("absent_status %u\nabsent_who %u\n", st, g.who_am_i);
    boot(true, 0x12);
    ticks(20);
    st = frame();
    printf("wrong_status %u\nwrong_who %u\nwrong_chip %u\n", st, g.who_am_i, g.chip != NULL);
    return 0;
}
