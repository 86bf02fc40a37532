/*
 * SET_CPI's answer bound (spec S8.1, S8.4.cpi), proven on sampler.c itself by exhaustive search:
 * every state the sampler can reach from a power-on or an MCU-only boot, under every choice of
 * what each line answers in every tick (a chip, all ones, garbage: adversary_bus.c) and every
 * SET_CPI a host may send (one after another, each applied once the one before it is written),
 * then from each such state a SET_CPI and every continuation, tick by tick, until its
 * CONFIGURATION write is done. The longest such run is the bound in ticks; the program prints
 * it, the run that attains it (the maintenance transfer of every tick), and fails unless it
 * equals CPI_BOUND_TICKS, the spec's figure for this build (so the bound is tight, not only
 * held).
 *
 * The state is sampler_t without what does not steer the schedule (counts, qualities, IDs,
 * counters, the status planes). Counters in ticks are exact: the build's periods are small
 * enough (MP_RESYNC_*_MS, set by the caller) for the search to hold every value.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "adversary_bus.h"
#include "check.h"
#include "fct3065.h"
#include "sampler.h"

int check_failures;

#ifndef CPI_BOUND_TICKS
#error "CPI_BOUND_TICKS: the spec's bound for this build"
#endif
#ifndef RETURN_BOUND_READS
#define RETURN_BOUND_READS 0
#endif
#define LAYERS_MAX 1000 /* a run longer than this is reported as unbounded */

typedef struct {
    uint16_t hold_ticks, resync_in, resync_backoff, silent_in;
    uint8_t ok_mask, fault_mask, config_mask, writes, phase, cpi_next, check_quality,
        since_id1, booted, warm, resync_due, held_mask, sclk_low_ticks, wait;
    uint8_t tracked, reads; /* the return search: the returning sensors, ticks read so far */
    uint8_t later, pad2;
} skey_t;
_Static_assert(sizeof(skey_t) == 26, "no padding: keys compare by memcmp");

static skey_t key_of(const sampler_t *s)
{
    skey_t k;
    memset(&k, 0, sizeof k);
    k.hold_ticks = s->hold_ticks;
    k.resync_in = s->resync_in;
    k.resync_backoff = s->resync_backoff;
    k.silent_in = s->silent_in;
    k.ok_mask = s->ok_mask;
    k.fault_mask = s->fault_mask;
    k.config_mask = s->config_mask;
    k.writes = s->writes;
    k.phase = s->phase;
    k.cpi_next = s->cpi_next;
    k.check_quality = s->check_quality;
    k.since_id1 = s->since_id1;
    k.booted = s->booted;
    k.warm = s->warm;
    k.resync_due = s->resync_due; /* resync_lines: every line on the shared SCLK */
    k.held_mask = s->held_mask;
    k.sclk_low_ticks = s->sclk_low_ticks;
    k.wait = (uint8_t)(s->cpi_wait | s->resync_later << 1);
    k.later = s->later_mask;
    return k;
}

static void state_of(const skey_t *k, sampler_t *s)
{
    memset(s, 0, sizeof *s);
    s->hold_ticks = k->hold_ticks;
    s->resync_in = k->resync_in;
    s->resync_backoff = k->resync_backoff;
    s->silent_in = k->silent_in;
    s->ok_mask = k->ok_mask;
    s->fault_mask = k->fault_mask;
    s->config_mask = k->config_mask;
    s->writes = k->writes;
    s->phase = k->phase;
    s->cpi_next = k->cpi_next;
    s->cpi_code = 1;
    s->check_quality = k->check_quality;
    s->since_id1 = k->since_id1;
    s->booted = k->booted;
    s->warm = k->warm;
    s->resync_due = k->resync_due;
    s->resync_lines = MP_SENSOR_MASK;
    s->held_mask = k->held_mask;
    s->sclk_low_ticks = k->sclk_low_ticks;
    s->cpi_wait = k->wait & 1;
    s->resync_later = k->wait >> 1;
    s->later_mask = k->later;
}

/* A set of keys with, per key, where it came from (for the run that attains the bound). */
typedef struct {
    skey_t key;
    int32_t parent; /* index in the previous layer (phase 2) or in the set (phase 1), -1 */
    uint16_t choice; /* the lines' classes, base 3; CHOICE_SET_CPI: a SET_CPI applied */
} node_t;
#define CHOICE_SET_CPI 0xFFFFu

typedef struct {
    node_t *v;
    size_t n, cap;
    int32_t *slot; /* open addressing: index + 1, 0 empty */
    size_t slots;
} set_t;

static uint64_t hash_key(const skey_t *k)
{
    const uint8_t *p = (const uint8_t *)k;
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < sizeof *k; i++) h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

static void set_clear(set_t *s)
{
    s->n = 0;
    if (s->slot) memset(s->slot, 0, s->slots * sizeof *s->slot);
}

static void set_grow(set_t *s)
{
    size_t slots = s->slots ? s->slots * 2 : 1024;
    free(s->slot);
    s->slot = calloc(slots, sizeof *s->slot);
    s->slots = slots;
    for (size_t i = 0; i < s->n; i++) {
        size_t j = hash_key(&s->v[i].key) & (slots - 1);
        while (s->slot[j]) j = (j + 1) & (slots - 1);
        s->slot[j] = (int32_t)i + 1;
    }
}

/* Adds k unless present; returns its index. */
static int32_t set_add(set_t *s, const skey_t *k, int32_t parent, uint16_t choice)
{
    if (2 * (s->n + 1) > s->slots) set_grow(s);
    size_t j = hash_key(k) & (s->slots - 1);
    while (s->slot[j]) {
        int32_t i = s->slot[j] - 1;
        if (memcmp(&s->v[i].key, k, sizeof *k) == 0) return i;
        j = (j + 1) & (s->slots - 1);
    }
    if (s->n == s->cap) {
        s->cap = s->cap ? 2 * s->cap : 1024;
        s->v = realloc(s->v, s->cap * sizeof *s->v);
    }
    s->v[s->n] = (node_t){*k, parent, choice};
    s->slot[j] = (int32_t)s->n + 1;
    return (int32_t)s->n++;
}

static int n_choices(void)
{
    int c = 1;
    for (int i = 0; i < MP_N_SENSORS; i++) c *= ADV_CLASSES;
    return c;
}

/* One tick from k with the lines answering `choice`. */
static void step(const skey_t *k, int choice, sampler_t *s)
{
    state_of(k, s);
    for (int i = 0; i < MP_N_SENSORS; i++, choice /= ADV_CLASSES) {
        adversary_bus_class[i] = (uint8_t)(choice % ADV_CLASSES);
    }
    sampler_tick(s);
}

static void apply_set_cpi(const skey_t *k, sampler_t *s)
{
    state_of(k, s);
    CHECK(sampler_set_cpi(s, s->cpi_code == 0 ? 1600 : 800), "SET_CPI refused");
}

/* Phase 1: every state after a tick boundary, from both boots. A held tick (every line held)
 * reads nothing, so one choice stands for all there. */
static void reachable(set_t *r)
{
    sampler_t s;
    for (int warm = 0; warm < 2; warm++) {
        sampler_init(&s, 1000, warm != 0);
        skey_t k = key_of(&s);
        set_add(r, &k, -1, 0);
    }
    int choices = n_choices();
    for (size_t i = 0; i < r->n; i++) {
        skey_t k = r->v[i].key;
        int held = k.held_mask == MP_SENSOR_MASK;
        for (int c = 0; c < (held ? 1 : choices); c++) {
            step(&k, c, &s);
            skey_t t = key_of(&s);
            set_add(r, &t, (int32_t)i, (uint16_t)c);
        }
        /* A SET_CPI: before the stream any time (ACKed at once), after it once the one
         * before it is written (later commands wait behind its ACK, app.c). */
        state_of(&k, &s);
        if (!k.booted || sampler_cpi_written(&s)) {
            apply_set_cpi(&k, &s);
            skey_t t = key_of(&s);
            set_add(r, &t, (int32_t)i, CHOICE_SET_CPI);
        }
    }
}

static const char *transfer_name(uint8_t a, uint8_t v, char *buf)
{
    switch (a) {
    case 0x00: return "PRODUCT_ID1";
    case 0x01: return "PRODUCT_ID2";
    case 0x07: return "IMAGE_QUALITY";
    case 0x80 | 0x05: return "OPERATION_MODE";
    case 0x80 | 0x06: return "CONFIGURATION";
    case 0x80 | 0x09: return v == 0x5A ? "unlock" : "lock";
    default: sprintf(buf, "0x%02X", a); return buf;
    }
}

/* Replays a tick and says what it did. */
static void describe(const skey_t *k, int choice, int tick)
{
    sampler_t s;
    int before = adversary_bus_transfers;
    step(k, choice, &s);
    char buf[8], lines[16] = {0};
    int c = choice;
    for (int i = 0; i < MP_N_SENSORS; i++, c /= ADV_CLASSES) lines[i] = "cog"[c % ADV_CLASSES];
    if (adversary_bus_transfers == before) {
        printf("  T+%-3d held (SKIPPED)\n", tick);
    } else {
        printf("  T+%-3d %-14s lines %s  ok %02X fault %02X config %02X writes %X%s%s\n", tick,
               transfer_name(adversary_bus_last[0], adversary_bus_last[1], buf), lines,
               s.ok_mask, s.fault_mask, s.config_mask, s.writes,
               s.resync_due ? "  resync due" : "", s.phase ? "  PRODUCT_ID2 next" : "");
    }
}

static void test_set_cpi_answer_bound_is_exact(void)
{
    static set_t reach, layer[2];
    static node_t **hist; /* every layer's nodes, for the run that attains the bound */
    reachable(&reach);
    hist = calloc(LAYERS_MAX + 1, sizeof *hist);
    int choices = n_choices(), worst = 0;
    int32_t worst_at = -1;
    int worst_choice = 0;
    sampler_t s;
    set_t *cur = &layer[0], *next = &layer[1];
    for (size_t i = 0; i < reach.n; i++) {
        skey_t k = reach.v[i].key;
        state_of(&k, &s);
        if (k.booted && sampler_cpi_written(&s)) {
            apply_set_cpi(&k, &s);
            skey_t t = key_of(&s);
            set_add(cur, &t, (int32_t)i, CHOICE_SET_CPI);
        }
    }
    size_t starts = cur->n;
    int d = 0;
    while (cur->n && d < LAYERS_MAX) {
        hist[d] = malloc(cur->n * sizeof(node_t));
        memcpy(hist[d], cur->v, cur->n * sizeof(node_t));
        set_clear(next);
        for (size_t i = 0; i < cur->n; i++) {
            skey_t k = cur->v[i].key;
            int held = k.held_mask == MP_SENSOR_MASK;
            for (int c = 0; c < (held ? 1 : choices); c++) {
                step(&k, c, &s);
                if (sampler_cpi_written(&s)) {
                    if (d + 1 > worst) {
                        worst = d + 1;
                        worst_at = (int32_t)i;
                        worst_choice = c;
                    }
                } else {
                    skey_t t = key_of(&s);
                    set_add(next, &t, (int32_t)i, (uint16_t)c);
                }
            }
        }
        set_t *tmp = cur;
        cur = next;
        next = tmp;
        d++;
    }
    CHECK(cur->n == 0, "a SET_CPI still unwritten after %d ticks: unbounded", LAYERS_MAX);
    if (cur->n) { /* the run that never ends: its last 24 ticks */
        worst = d;
        worst_at = cur->v[0].parent;
        worst_choice = cur->v[0].choice;
    }
    printf("N = %d, resync_skip_ticks = %u, periods %u/%u/%u ms at %u Hz: %zu states, %zu "
           "SET_CPI starts; worst %d ticks (spec: %d)\n",
           MP_N_SENSORS, (unsigned)SAMPLER_RESYNC_SKIPPED_TICKS, (unsigned)MP_RESYNC_FIRST_MS,
           (unsigned)MP_RESYNC_MAX_MS, (unsigned)MP_RESYNC_SILENT_MS, (unsigned)MP_TICK_HZ,
           reach.n, starts, worst, CPI_BOUND_TICKS);
    if (worst_at >= 0) { /* the run that attains it, from the SET_CPI on */
        int32_t path[LAYERS_MAX + 1];
        int len = worst;
        path[len - 1] = worst_at;
        for (int j = len - 1; j > 0; j--) path[j - 1] = hist[j][path[j]].parent;
        const skey_t *k0 = &reach.v[hist[0][path[0]].parent].key;
        printf("  before: ok %02X fault %02X config %02X writes %X cpi_next %d since_id1 %d "
               "resync_in %u silent_in %u\n",
               k0->ok_mask, k0->fault_mask, k0->config_mask, k0->writes, k0->cpi_next,
               k0->since_id1, k0->resync_in, k0->silent_in);
        for (int j = len > 24 ? len - 24 : 0; j < len; j++) {
            int c = j + 1 < len ? hist[j + 1][path[j + 1]].choice : worst_choice;
            describe(&hist[j][path[j]].key, c, j + 1);
        }
    }
    CHECK_EQ(worst, CPI_BOUND_TICKS);
}

/* S6.1.8 (1.4): a sensor that answers a valid PRODUCT_ID1 again is OK within 20 ticks that
 * read the bus, the probe tick that read it being the first; the reference firmware within
 * RETURN_BOUND_READS (a return found while a SET_CPI waits waits for its CONFIGURATION write,
 * S8.4.cpi). From every reachable state, every tick whose probe starts a return, then every
 * continuation (SET_CPIs one after another included) until those sensors are OK. */
/* The sensors whose return has begun and that are not OK yet. */
static uint8_t pending_init(const sampler_t *s)
{
    return (uint8_t)(s->config_mask | s->later_mask);
}

static uint8_t pending_init_key(const skey_t *k)
{
    sampler_t s;
    state_of(k, &s);
    return pending_init(&s);
}

static void test_return_to_ok_bound(void)
{
    static set_t reach, layer[2];
    reachable(&reach);
    int choices = n_choices(), worst = 0;
    sampler_t s;
    set_t *cur = &layer[0], *next = &layer[1];
    for (size_t i = 0; i < reach.n; i++) {
        skey_t k = reach.v[i].key;
        if (!k.booted || k.held_mask == MP_SENSOR_MASK) continue;
        for (int c = 0; c < choices; c++) {
            step(&k, c, &s);
            uint8_t back = (uint8_t)(pending_init(&s) & ~pending_init_key(&k));
            if (back) {
                skey_t t = key_of(&s);
                t.tracked = back;
                t.reads = 1;
                set_add(cur, &t, -1, 0);
            }
        }
    }
    int d = 0;
    while (cur->n && d < LAYERS_MAX) {
        set_clear(next);
        for (size_t i = 0; i < cur->n; i++) {
            skey_t k = cur->v[i].key;
            for (int cpi = 0; cpi < 2; cpi++) { /* the host may send a SET_CPI now */
                skey_t from = k;
                if (cpi) {
                    state_of(&k, &s);
                    if (!sampler_cpi_written(&s)) continue;
                    apply_set_cpi(&k, &s);
                    from = key_of(&s);
                    from.tracked = k.tracked;
                    from.reads = k.reads;
                }
                int held = from.held_mask == MP_SENSOR_MASK;
                for (int c = 0; c < (held ? 1 : choices); c++) {
                    step(&from, c, &s);
                    int reads = from.reads + !held;
                    if ((pending_init(&s) & from.tracked) == 0) {
                        if (reads > worst) worst = reads;
                    } else {
                        skey_t t = key_of(&s);
                        t.tracked = from.tracked;
                        t.reads = (uint8_t)reads;
                        set_add(next, &t, -1, 0);
                    }
                }
            }
        }
        set_t *tmp = cur;
        cur = next;
        next = tmp;
        d++;
    }
    CHECK(cur->n == 0, "a return still not OK after %d ticks: unbounded", LAYERS_MAX);
    printf("N = %d, resync_skip_ticks = %u: a return is OK within %d ticks that read the bus "
           "(reference: %d, spec bound 20)\n",
           MP_N_SENSORS, (unsigned)SAMPLER_RESYNC_SKIPPED_TICKS, worst, RETURN_BOUND_READS);
    CHECK_EQ(worst, RETURN_BOUND_READS);
    CHECK(worst <= 20, "S6.1.8's 20 ticks broken: %d", worst);
}

static const check_case_t cases[] = {
    {"set_cpi_answer_bound_is_exact", test_set_cpi_answer_bound_is_exact},
    {"return_to_ok_bound", test_return_to_ok_bound},
    {0, 0},
};

int main(int argc, char **argv) { return check_main(cases, argc, argv); }
