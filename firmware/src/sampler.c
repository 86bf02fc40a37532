/* Per-tick schedule, accumulation and fault handling of the shared sensor bus; see sampler.h. */
#include "sampler.h"

#include <stddef.h>
#include <string.h>

#include "fct3065.h"
#include "protocol.h"

enum {
    SAMPLER_PHASE_IDLE = 0,
    SAMPLER_PHASE_PROBE_ID2, /* a faulted sensor answered PRODUCT_ID1: read its ID2 next */
};

/* Why a resync found while a SET_CPI waits is due after its write (sampler_t.resync_later). */
#define SAMPLER_LATER_GARBAGE  0x01u
#define SAMPLER_LATER_FALLBACK 0x02u

/* The one maintenance transfer of a tick. */
enum { M_ID1, M_ID2, M_QUALITY, M_WRITE };

/* Init write steps, done in bit order, one per tick (the tick gap is the write recovery). */
#define SAMPLER_W_UNLOCK 0x01u
#define SAMPLER_W_OPMODE 0x02u
#define SAMPLER_W_CONFIG 0x04u
#define SAMPLER_W_LOCK   0x08u
#define SAMPLER_W_INIT   0x0Fu
#define SAMPLER_W_CPI    (SAMPLER_W_UNLOCK | SAMPLER_W_CONFIG | SAMPLER_W_LOCK)

#define TICK_US (1000000ul / MP_TICK_HZ)
#define MS_TO_TICKS(ms) ((uint16_t)(((uint32_t)(ms) * MP_TICK_HZ + 999u) / 1000u))
#define US_TO_TICKS(us) ((uint16_t)(((uint32_t)(us) * MP_TICK_HZ + 999999ul) / 1000000ul))

/* A runtime resync comes right after the tick's last transfer, at most SAMPLER_RESYNC_AT_US
 * after the tick's start (the burst is ~135 us, measured in simavr: tests/test_firmware_simavr
 * asserts the bound); the ticks after it are skipped until the next tick's first access is
 * tSIWTT after the resync. One tick at 1 kHz. */
#define SAMPLER_RESYNC_AT_US 250u
#if MP_RESYNC_TIMING == FCT3065_RESYNC_SHORT
#define SAMPLER_RESYNC_LOW_TICKS 0u /* the 2 us low pulse is inside the tick */
#define SAMPLER_RESYNC_HOLD_TICKS \
    ((uint16_t)(US_TO_TICKS(FCT3065_T_SIWTT_US + SAMPLER_RESYNC_AT_US) - 1u))
_Static_assert((SAMPLER_RESYNC_HOLD_TICKS + 1ul) * TICK_US >=
                   FCT3065_T_SIWTT_US + SAMPLER_RESYNC_AT_US, "resync hold shorter than tSIWTT");
_Static_assert(MP_TICK_HZ != 1000u || SAMPLER_RESYNC_HOLD_TICKS == 1u,
               "at 1 kHz a resync costs exactly one skipped tick");
#elif MP_RESYNC_TIMING == FCT3065_RESYNC_LONG
/* SCLK goes low right after the tick's last transfer and back high at the start of the tick
 * SAMPLER_RESYNC_LOW_TICKS later (>= 10 ms low); the next access is the burst of the tick
 * US_TO_TICKS(40 ms) after that (>= 40 ms high). */
#define SAMPLER_RESYNC_LOW_TICKS \
    US_TO_TICKS(FCT3065_T_RESYNC_LONG_LOW_US + SAMPLER_RESYNC_AT_US)
#define SAMPLER_RESYNC_HOLD_TICKS \
    ((uint16_t)(SAMPLER_RESYNC_LOW_TICKS + US_TO_TICKS(FCT3065_T_RESYNC_LONG_HIGH_US) - 1u))
_Static_assert(SAMPLER_RESYNC_LOW_TICKS * TICK_US >=
                   FCT3065_T_RESYNC_LONG_LOW_US + SAMPLER_RESYNC_AT_US, "long resync low");
_Static_assert(MP_TICK_HZ != 1000u || SAMPLER_RESYNC_HOLD_TICKS == 50u,
               "at 1 kHz a long resync costs 50 skipped ticks");
#else
#error "MP_RESYNC_TIMING must be FCT3065_RESYNC_SHORT (0) or FCT3065_RESYNC_LONG (1)"
#endif
_Static_assert(SAMPLER_RESYNC_SKIPPED_TICKS == SAMPLER_RESYNC_HOLD_TICKS, "sampler.h");
/* Boot: sampler_init resyncs before the first tick, which comes one period after the timer
 * starts; the power-on path then waits tSIWTT from sleep (the seed drivers' 320 ms), the
 * warm path (MCU-only reset) only tSIWTT. */
#define SAMPLER_BOOT_HOLD_TICKS US_TO_TICKS(FCT3065_T_SIWTT_SLEEP_US)
#define SAMPLER_WARM_HOLD_TICKS US_TO_TICKS(FCT3065_T_SIWTT_US)
_Static_assert((SAMPLER_WARM_HOLD_TICKS + 1ul) * TICK_US >= FCT3065_T_SIWTT_US,
               "warm boot hold shorter than tSIWTT");
/* Repeated garbage (a line stuck low does not heal with a resync): the first resync at once,
 * then no more often than this, doubling up to the cap. */
#define SAMPLER_RESYNC_FIRST MS_TO_TICKS(MP_RESYNC_FIRST_MS)
#define SAMPLER_RESYNC_MAX   MS_TO_TICKS(MP_RESYNC_MAX_MS)
/* A line that reads all ones is normally just unplugged, but a chip hot-plugged in the middle
 * of a transfer on the shared SCLK can come up out of step and stay silent for good (in the
 * virtual rig's model: 28 of 50 plug instants inside the burst). Such a line gets one resync
 * per this period (0: never). */
#define SAMPLER_RESYNC_SILENT MS_TO_TICKS(MP_RESYNC_SILENT_MS)

/* A write is the last transfer of its tick; the next access is the next tick's first read. */
_Static_assert(1000000ul / MP_TICK_HZ > FCT3065_T_WRITE_RECOVERY_US + 200u,
               "tick too short for the write recovery after a maintenance write");

/* A serial-port resync of `lines` (every line on the shared SCLK): the short one whole, the
 * long one's SCLK low (the tick start raises it SAMPLER_RESYNC_LOW_TICKS later); the lines sit
 * out the transfers for `hold` ticks. */
static void resync(sampler_t *s, uint8_t lines, uint16_t hold)
{
    if (!FCT3065_CLOCK_PER_LINE) {
        lines = MP_SENSOR_MASK; /* one SCLK: every chip resyncs */
    }
    s->held_mask = lines;
    s->hold_ticks = hold;
#if MP_RESYNC_TIMING == FCT3065_RESYNC_LONG
    fct3065_resync_low(lines);
    s->sclk_low_ticks = SAMPLER_RESYNC_LOW_TICKS;
#else
    fct3065_resync_start(lines);
    if (hold == 0) {
        /* below 513 Hz tSIWTT ends before the next tick: no tick is held (a held_mask with
         * no hold_ticks left would never be released) */
        fct3065_clock_only(MP_SENSOR_MASK);
        s->held_mask = 0;
    }
#endif
    s->resyncs++;
}

void sampler_init(sampler_t *s, uint16_t cpi, bool warm)
{
    memset(s, 0, sizeof *s);
    int8_t code = fct3065_cpi_code(cpi);
    s->cpi_code = (uint8_t)(code < 0 ? 1 : code);
    s->fault_mask = MP_SENSOR_MASK;
    s->resync_backoff = SAMPLER_RESYNC_FIRST;
    s->silent_in = SAMPLER_RESYNC_SILENT;
    s->warm = warm;
    fct3065_init_bus();
    resync(s, MP_SENSOR_MASK,
           (uint16_t)(SAMPLER_RESYNC_LOW_TICKS +
                      (warm ? SAMPLER_WARM_HOLD_TICKS : SAMPLER_BOOT_HOLD_TICKS)));
}

bool sampler_booted(const sampler_t *s) { return s->booted; }

static void sensors_fault(sampler_t *s, uint8_t bits)
{
    s->ok_mask &= (uint8_t)~bits;
    s->fault_mask |= bits;
    sampler_sensor_t *p = s->sensor;
    for (; bits; p++, bits >>= 1) {
        if (bits & 1u) {
            p->frame.quality = p->quality_good; /* not what the floating line said */
        }
    }
}

/* Sensors in `bits` answered their ID and got their init writes: OK from this tick on. */
static void sensors_ok(sampler_t *s, uint8_t bits)
{
    if (s->booted) {
        sampler_sensor_t *p = s->sensor;
        for (uint8_t m = bits; m; p++, m >>= 1) {
            if (m & 1u) {
                p->reinits++;
            }
        }
        s->st_reinit |= bits;
        s->resync_backoff = SAMPLER_RESYNC_FIRST;
    } else {
        s->notok_mask &= (uint8_t)~bits; /* the first interval starts now */
        s->booted = true;
    }
    s->ok_mask |= bits;
    s->fault_mask &= (uint8_t)~bits;
    s->config_mask &= (uint8_t)~bits;
}

/* x_counts and y_counts of sensor i (at `first` + i sensors: x, then y 4 bytes on) += the
 * signed bytes sensor i sent in d[0] (DELTA_X) and d[1] (DELTA_Y), lines outside `keep` read
 * as 0. The i32 sums wrap as the spec says (S6.1.3). On the AVR the transposes and the adds
 * of both axes in one loop, the 16 raw samples in r2..r17: 79 cycles a sensor (88 as two
 * loops). */
_Static_assert(offsetof(mp_sample_sensor_t, y_counts) == offsetof(mp_sample_sensor_t, x_counts) + 4u,
               "y_counts right after x_counts");
static inline __attribute__((always_inline)) void add_deltas(const fct3065_read_t d[2],
                                                             uint8_t keep, uint8_t *first)
{
#ifdef __AVR__
    _Static_assert(sizeof(sampler_sensor_t) <= 63u - 7u, "adiw stride, ldd offsets");
    _Static_assert(sizeof(fct3065_read_t) == 8u, "16 raw samples");
    uint8_t n = MP_N_SENSORS, v, t, a;
    void *z = first;
    const void *x = d;
#define MP_LOAD_(r) "ld " #r ", X+\n\t" "and " #r ", %[keep]\n\t"
#define MP_ADD_AXIS_(p0, p1, p2, p3, p4, p5, p6, p7, off)                                  \
    /* the MSB plane first: its carry is the sign, kept through sbc for the rol */        \
    "lsr " #p0 "\n\t" "sbc %[t], %[t]\n\t" "rol %[v]\n\t"                                    \
    "lsr " #p1 "\n\t" "rol %[v]\n\t"                                                       \
    "lsr " #p2 "\n\t" "rol %[v]\n\t" "lsr " #p3 "\n\t" "rol %[v]\n\t"                      \
    "lsr " #p4 "\n\t" "rol %[v]\n\t" "lsr " #p5 "\n\t" "rol %[v]\n\t"                      \
    "lsr " #p6 "\n\t" "rol %[v]\n\t" "lsr " #p7 "\n\t" "rol %[v]\n\t"                      \
    "ldd %[a], Z+" #off "\n\t" "add %[a], %[v]\n\t" "std Z+" #off ", %[a]\n\t"                \
    "ldd %[a], Z+" #off "+1\n\t" "adc %[a], %[t]\n\t" "std Z+" #off "+1, %[a]\n\t"            \
    "ldd %[a], Z+" #off "+2\n\t" "adc %[a], %[t]\n\t" "std Z+" #off "+2, %[a]\n\t"            \
    "ldd %[a], Z+" #off "+3\n\t" "adc %[a], %[t]\n\t" "std Z+" #off "+3, %[a]\n\t"
    __asm__ volatile(
        MP_LOAD_(r2) MP_LOAD_(r3) MP_LOAD_(r4) MP_LOAD_(r5)
        MP_LOAD_(r6) MP_LOAD_(r7) MP_LOAD_(r8) MP_LOAD_(r9)
        MP_LOAD_(r10) MP_LOAD_(r11) MP_LOAD_(r12) MP_LOAD_(r13)
        MP_LOAD_(r14) MP_LOAD_(r15) MP_LOAD_(r16) MP_LOAD_(r17)
        "1:\n\t"
        MP_ADD_AXIS_(r2, r3, r4, r5, r6, r7, r8, r9, 0)
        MP_ADD_AXIS_(r10, r11, r12, r13, r14, r15, r16, r17, 4)
        "adiw r30, %[stride]\n\t"
        "dec %[n]\n\t"
        "brne 1b\n\t"
        : [v] "=&r"(v), [t] "=&r"(t), [a] "=&r"(a), [n] "+r"(n), "+z"(z), "+x"(x)
        : [stride] "n"(sizeof(sampler_sensor_t)), [keep] "r"(keep)
        : "r2", "r3", "r4", "r5", "r6", "r7", "r8", "r9", "r10", "r11", "r12", "r13", "r14",
          "r15", "r16", "r17", "memory");
#undef MP_LOAD_
#undef MP_ADD_AXIS_
#else
    uint8_t v[2][MP_N_SENSORS];
    fct3065_unpack_masked(&d[0], keep, v[0]);
    fct3065_unpack_masked(&d[1], keep, v[1]);
    for (uint8_t i = 0; i < MP_N_SENSORS; i++, first += sizeof(sampler_sensor_t)) {
        for (uint8_t axis = 0; axis < 2; axis++) {
            uint32_t c;
            memcpy(&c, first + 4u * axis, sizeof c);
            c += (uint32_t)(int32_t)(int8_t)v[axis][i];
            memcpy(first + 4u * axis, &c, sizeof c);
        }
    }
#endif
}

/* The tick's reads into the counts. Status bits are bit-planes of the raw port samples (MOT,
 * DXOVF, DYOVF of every sensor are one port sample each); deltas of sensors that are not OK
 * are masked to 0 in the raw samples, so the per-sensor loop has no branch. */
static void accumulate(sampler_t *s, const fct3065_read_t *st, const fct3065_read_t d[2])
{
    const fct3065_read_t *dx = &d[0], *dy = &d[1];
    /* An unplugged line reads all ones through the pull-up; no chip reports MOT with both
     * overflows and a delta of -1 on both axes. */
    uint8_t gone = (uint8_t)(s->ok_mask & fct3065_ones_mask(st));
    if (gone) { /* the deltas' planes only when a status byte read all ones (rare) */
        gone &= (uint8_t)(fct3065_ones_mask(dx) & fct3065_ones_mask(dy));
        if (gone) {
            sensors_fault(s, gone);
        }
    }
    uint8_t ok = s->ok_mask;
    s->st_motion |= (uint8_t)(fct3065_bit_mask(st, 7) & ok);
    s->st_dxovf |= (uint8_t)(fct3065_bit_mask(st, 3) & ok);
    s->st_dyovf |= (uint8_t)(fct3065_bit_mask(st, 4) & ok);
    /* Never filter on the status byte: overflow still adds the saturated delta. */
    uint8_t *counts = (uint8_t *)&s->sensor[0].frame;
    add_deltas(d, ok, counts + offsetof(mp_sample_sensor_t, x_counts));
}

/* S6.1.8 (1.4): after boot PRODUCT_ID1 is read in at least one of every SAMPLER_ID1_EVERY
 * maintenance slots (the check of the OK sensors, a probe of the faulted ones), so one that
 * answers a wrong ID is not OK within that many ticks that read the bus, whatever writes are
 * pending (one SET_CPI after another would otherwise keep the slot a write). The natural
 * schedule's longest gap is 7 (PRODUCT_ID2, four init writes, IMAGE_QUALITY between two
 * PRODUCT_ID1 reads), so this changes nothing there. */
#define SAMPLER_ID1_EVERY 7u

static uint8_t maintenance_choice(sampler_t *s)
{
    uint8_t m;
    if (s->resync_due) {
        m = M_ID1; /* a read: a resync must not cut a write's recovery time */
    } else if (s->phase == SAMPLER_PHASE_PROBE_ID2) {
        m = M_ID2;
    } else if (s->writes) {
        m = M_WRITE;
    } else {
        s->check_quality = (uint8_t)!s->check_quality;
        m = s->check_quality ? M_QUALITY : M_ID1;
    }
    if (m != M_ID1 && s->booted && s->since_id1 >= SAMPLER_ID1_EVERY - 1u) {
        /* the check is due: the pending transfer waits a tick, the alternation keeps its phase */
        if (m == M_QUALITY) {
            s->check_quality = 0;
        }
        m = M_ID1;
    }
    s->since_id1 = m == M_ID1 ? 0u : (uint8_t)(s->since_id1 + 1u);
    return m;
}

/* Writes go to every chip: the values are the same for all, so working sensors just get
 * what they already have. */
static void write_step(sampler_t *s)
{
    uint8_t step = (uint8_t)(s->writes & (uint8_t)-s->writes); /* lowest pending */
    switch (step) {
    case SAMPLER_W_UNLOCK:
        fct3065_write_all(FCT3065_REG_WRITE_PROTECT, FCT3065_WRITE_PROTECT_UNLOCK);
        break;
    case SAMPLER_W_OPMODE:
        fct3065_write_all(FCT3065_REG_OPERATION_MODE, FCT3065_OPERATION_MODE_INIT);
        break;
    case SAMPLER_W_CONFIG:
        fct3065_write_all(FCT3065_REG_CONFIGURATION, s->cpi_code);
        break;
    default:
        fct3065_write_all(FCT3065_REG_WRITE_PROTECT, FCT3065_WRITE_PROTECT_LOCK);
        break;
    }
}

static void maintenance_transfer(sampler_t *s, uint8_t m, fct3065_read_t *r, uint8_t quiet)
{
    static const uint8_t reg[] = {[M_ID1] = FCT3065_REG_PRODUCT_ID1,
                                  [M_ID2] = FCT3065_REG_PRODUCT_ID2,
                                  [M_QUALITY] = FCT3065_REG_IMAGE_QUALITY};
    if (m == M_WRITE) {
        write_step(s);
    } else {
        fct3065_read_all(reg[m], r, quiet);
    }
}

/* INFO's product_id1 of the sensors in `mask`: what they answered now (spec S6.2, 1.3: a
 * faulted sensor's last probe answer, 0xFF for a line that reads all ones). Fault path only. */
static void keep_answers(sampler_t *s, const fct3065_read_t *r, uint8_t mask)
{
    uint8_t v[MP_N_SENSORS];
    fct3065_unpack_masked(r, mask, v);
    sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0, m = mask; m; i++, p++, m >>= 1) {
        if (m & 1u) {
            p->product_id1 = v[i];
        }
    }
}

/* PRODUCT_ID1 check of the working sensors (M_ID1). */
static void id1_result(sampler_t *s, const fct3065_read_t *r)
{
    uint8_t bad = (uint8_t)(s->ok_mask & ~fct3065_id_ok_mask(r));
    if (bad) {
        keep_answers(s, r, bad);    /* INFO says what it answered (S6.2, 1.3) */
        sensors_fault(s, bad);
    }
    sampler_sensor_t *p = s->sensor;
    for (uint8_t m = s->ok_mask; m; p++, m >>= 1) {
        if (m & 1u) {
            p->quality_good = p->frame.quality; /* it answered after that quality read */
        }
    }
}

/* Faulted sensors (not being configured) were sent address 0x00 in every read transfer, so
 * every maintenance read probes their PRODUCT_ID1. */
static void probe_result(sampler_t *s, const fct3065_read_t *r)
{
    uint8_t probed =
        (uint8_t)(s->fault_mask & ~s->config_mask & ~s->later_mask & ~s->unclocked);
    if (!probed) {
        /* Every line OK, configuring or held (the usual tick): nobody answered a probe,
         * no line is silent or garbage. The same as the full path below, ~100 cycles less. */
        if (!s->booted && !s->config_mask) {
            s->booted = true;
        }
        s->silent_in = SAMPLER_RESYNC_SILENT;
        return;
    }
    uint8_t valid = fct3065_id_ok_mask(r), ones = fct3065_ones_mask(r);
    uint8_t back = (uint8_t)(probed & valid);
    keep_answers(s, r, probed);  /* a valid ID, all ones or another chip's answer */
    if (back) {
        if (s->booted && (s->writes || s->cpi_wait)) {
            /* a set of writes runs (an init, a SET_CPI's): this return's PRODUCT_ID2 and
             * writes follow its lock, so no return extends another's set and none comes
             * before a waiting SET_CPI's CONFIGURATION (spec S8.4.cpi, S6.1.8, 1.4) */
            s->later_mask |= back;
        } else {
            s->config_mask |= back; /* being initialised from now: not probed, not judged */
            s->phase = SAMPLER_PHASE_PROBE_ID2;
        }
    } else if (!s->booted && !s->config_mask) {
        s->booted = true; /* nobody answered: boot is over all the same */
    }
    uint8_t silent = (uint8_t)(probed & ones);
    uint8_t due = 0; /* SAMPLER_LATER_* */
    if (!silent) {
        s->silent_in = SAMPLER_RESYNC_SILENT; /* the fallback counts from a line going silent */
    } else if (SAMPLER_RESYNC_SILENT && s->silent_in == 0) {
        due = SAMPLER_LATER_FALLBACK;
        if (!s->cpi_wait) {
            s->silent_in = SAMPLER_RESYNC_SILENT; /* (else at the SET_CPI's write) */
        }
    }
    /* Neither all ones (nobody there) nor an ID: a chip out of step, or a stuck line. */
    uint8_t garbage = (uint8_t)(probed & ~valid & ~ones & MP_SENSOR_MASK);
    if (garbage && s->resync_in == 0) {
        due |= SAMPLER_LATER_GARBAGE;
    }
    /* One resync at a time (one SCLK per sensor: lines still held wait for theirs to end);
     * it serves every faulted line probed now. */
    if (due && s->hold_ticks == 0) {
        if (s->cpi_wait) {
            s->resync_later |= due;
        } else {
            s->resync_due = true;
            s->resync_lines = (uint8_t)(probed & ~back);
        }
    }
}

static void id2_result(sampler_t *s, const fct3065_read_t *r)
{
    uint8_t v[MP_N_SENSORS];
    fct3065_unpack(r, v);
    sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0, m = s->config_mask; m; i++, p++, m >>= 1) {
        if (m & 1u) {
            p->product_id2 = v[i];
        }
    }
    s->phase = SAMPLER_PHASE_IDLE;
    s->writes |= SAMPLER_W_INIT;
    if (s->cpi_next) {
        /* a SET_CPI waiting for the lock that this init now extends joins it: the init's
         * CONFIGURATION is written with the new code, so the set ends at one lock */
        s->cpi_next = false;
        s->cpi_code = s->next_cpi_code;
    }
    if (!s->booted && s->warm) {
        /* The chips kept their configuration through the MCU reset: stream at once, the init
         * writes follow in the maintenance slots (they set what the chips already have). */
        sensors_ok(s, s->config_mask);
    }
}

static void quality_result(sampler_t *s, const fct3065_read_t *r)
{
    uint8_t v[MP_N_SENSORS];
    fct3065_unpack(r, v);
    sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0, m = s->ok_mask; m; i++, p++, m >>= 1) {
        if (m & 1u) {
            p->frame.quality = v[i];
        }
    }
    s->st_qfresh |= s->ok_mask;
}

/* The waiting SET_CPI's CONFIGURATION is written (spec S8.4.cpi, 1.4): a resync a probe found
 * due since its command is due from this tick (its probe tick X for the fallback period), so
 * none comes before that write. (A return found meanwhile waits for the set's lock.) */
static void cpi_written_now(sampler_t *s)
{
    s->cpi_wait = false;
    if (s->resync_later) {
        if (s->resync_later & SAMPLER_LATER_FALLBACK) {
            s->silent_in = SAMPLER_RESYNC_SILENT; /* this tick is its X */
        }
        s->resync_later = 0;
        s->resync_due = true;
        s->resync_lines = (uint8_t)(s->fault_mask & ~s->config_mask);
    }
}

static void maintenance_result(sampler_t *s, uint8_t m, const fct3065_read_t *r)
{
    switch (m) {
    case M_ID1: id1_result(s, r); probe_result(s, r); break;
    case M_ID2: id2_result(s, r); probe_result(s, r); break;
    case M_QUALITY: quality_result(s, r); probe_result(s, r); break;
    default:
        if ((s->writes & (uint8_t)-s->writes) == SAMPLER_W_CONFIG && s->cpi_wait &&
            !s->cpi_next) {
            cpi_written_now(s);
        }
        s->writes &= (uint8_t)(s->writes - 1u); /* that step is done */
        if (s->writes == 0) {
            if (s->config_mask) {
                sensors_ok(s, s->config_mask);
            }
            if (s->later_mask) { /* the returns found while the set ran: their turn */
                s->config_mask = s->later_mask;
                s->later_mask = 0;
                s->phase = SAMPLER_PHASE_PROBE_ID2;
            }
            if (s->cpi_next) { /* the SET_CPI that waited for this lock */
                s->cpi_next = false;
                s->cpi_code = s->next_cpi_code;
                s->writes = SAMPLER_W_CPI;
            }
        }
        break;
    }
}

static void note_not_ok(sampler_t *s)
{
    uint8_t not_ok = (uint8_t)(MP_SENSOR_MASK & (uint8_t)~s->ok_mask);
    s->notok_mask |= not_ok;
    if (!s->booted) {
        return;
    }
    s->st_fault |= not_ok;
    sampler_sensor_t *p = s->sensor;
    for (; not_ok; p++, not_ok >>= 1) { /* nothing to do while all are OK */
        if (not_ok & 1u) {
            p->read_errors++;
        }
    }
}

/* End of a held tick: the lines are clocked again from the next tick once the hold is over. */
static void hold_step(sampler_t *s)
{
    if (s->hold_ticks > 0 && --s->hold_ticks == 0) {
        fct3065_clock_only(MP_SENSOR_MASK);
        s->held_mask = 0;
    }
}

void sampler_tick(sampler_t *s)
{
    if (s->sclk_low_ticks > 0 && --s->sclk_low_ticks == 0) {
        fct3065_resync_high(s->held_mask); /* the long resync's low phase is over */
    }
    if (s->held_mask == MP_SENSOR_MASK) {
        fct3065_idle_tick();
        hold_step(s); /* bus idle: the chips keep their motion until the next read */
        if (s->booted) {
            s->skipped = true;
            s->ticks_skipped++;
        }
        note_not_ok(s);
        return;
    }
    /* The transfers back to back (nothing but the quiet mask before the MOTION_STATUS latch,
     * which comes at a constant delay after the tick start), then the resync if one is due,
     * then all the unpacking. The warm boot reads no motion before the stream starts: the
     * chips keep it for the first SAMPLE. Held lines (one SCLK per sensor) are not clocked. */
    fct3065_read_t st, d[2], mt; /* d: DELTA_X, DELTA_Y side by side (add_deltas) */
    bool motion = s->booted || !s->warm;
    uint8_t quiet = (uint8_t)(s->fault_mask & ~s->config_mask);
    s->unclocked = s->held_mask;
    if (motion) {
        fct3065_read_motion_all(&st, quiet); /* latches the deltas */
        fct3065_read_all(FCT3065_REG_DELTA_X, &d[0], quiet);
        fct3065_read_all(FCT3065_REG_DELTA_Y, &d[1], quiet);
    } else {
        fct3065_idle_tick();
    }
    uint8_t m = maintenance_choice(s);
    maintenance_transfer(s, m, &mt, quiet);
    fct3065_burst_end();
    hold_step(s);
    if (s->resync_in > 0) {
        s->resync_in--;
    }
    if (s->silent_in > 0) {
        s->silent_in--;
    }
    if (s->resync_due) {
        s->resync_due = false;
        uint8_t lines = (uint8_t)(s->resync_lines & s->fault_mask & ~s->config_mask);
        if (lines || !FCT3065_CLOCK_PER_LINE) {
            resync(s, lines, SAMPLER_RESYNC_HOLD_TICKS);
            s->resync_in = s->resync_backoff;
            s->resync_backoff = (uint16_t)(s->resync_backoff >= SAMPLER_RESYNC_MAX / 2u
                                               ? SAMPLER_RESYNC_MAX
                                               : s->resync_backoff * 2u);
        }
    }
    if (motion) {
        accumulate(s, &st, d);
    }
    maintenance_result(s, m, &mt);
    note_not_ok(s);
}

void sampler_take_frame(sampler_t *s, sampler_frame_sensor_t out[MP_N_SENSORS])
{
    /* The status bytes out of the interval's bit-planes by one bit-matrix transpose (status
     * bit 7 - b is plane b); OK unless the sensor was not OK at some tick of the interval
     * (S6.1). */
    _Static_assert(MP_ST_SKIPPED == 0x80u && MP_ST_QFRESH == 0x40u && MP_ST_REINIT == 0x20u &&
                       MP_ST_FAULT == 0x10u && MP_ST_DYOVF == 0x08u && MP_ST_DXOVF == 0x04u &&
                       MP_ST_MOTION == 0x02u && MP_ST_OK == 0x01u, "status bit order");
    fct3065_read_t planes = {{
        s->skipped ? 0xFFu : 0x00u, s->st_qfresh, s->st_reinit, s->st_fault, s->st_dyovf,
        s->st_dxovf, s->st_motion, (uint8_t)~(s->notok_mask | s->st_fault),
    }};
    uint8_t st[MP_N_SENSORS];
    fct3065_unpack(&planes, st);
    const sampler_sensor_t *p = s->sensor;
    for (uint8_t i = 0; i < MP_N_SENSORS; i++, p++, out++) {
        out->status = st[i];
        out->x_counts = p->frame.x_counts;
        out->y_counts = p->frame.y_counts;
        out->quality = p->frame.quality;
    }
    s->st_motion = s->st_dxovf = s->st_dyovf = s->st_fault = s->st_reinit = s->st_qfresh = 0;
    s->notok_mask = 0;
    s->skipped = false;
}

bool sampler_set_cpi(sampler_t *s, uint16_t cpi)
{
    int8_t code = fct3065_cpi_code(cpi);
    if (code < 0) {
        return false;
    }
    s->cpi_wait = s->booted; /* before the stream it is ACKed at once (S8.4.cpi) */
    if (s->booted && s->writes == SAMPLER_W_LOCK) { /* only the set before it is left */
        s->next_cpi_code = (uint8_t)code;
        s->cpi_next = true;
        return true;
    }
    s->cpi_code = (uint8_t)code;
    s->writes |= SAMPLER_W_CPI;
    return true;
}

uint16_t sampler_cpi(const sampler_t *s)
{
    return fct3065_cpi_table[s->cpi_next ? s->next_cpi_code : s->cpi_code];
}

bool sampler_cpi_written(const sampler_t *s)
{
    return (s->writes & SAMPLER_W_CONFIG) == 0 && !s->cpi_next;
}

void sampler_reset_counters(sampler_t *s, uint8_t i)
{
    s->sensor[i].reinits = 0;
    s->sensor[i].read_errors = 0;
    if (i == 0) {
        s->ticks_skipped = 0;
    }
}
