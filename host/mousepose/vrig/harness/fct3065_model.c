/* FCT3065 sensor model; see fct3065_model.h. Register facts: shared/reference/fct3065.md. */
#include "fct3065_model.h"

#include <string.h>

void fct3065_model_init(fct3065_model_t *m, int n, bool pullups)
{
    memset(m, 0, sizeof *m);
    m->n = n;
    m->sclk = true;
    m->line_sclk = 0xFFu;
    m->pullups = pullups;
    m->t_sclk_half_min_ns = FCT3065_MODEL_T_SCLK_HALF_NS;
}

void fct3065_model_plug(fct3065_model_t *m, int i, bool present, uint64_t t_ns)
{
    fct3065_model_sensor_t *s = &m->s[i];
    uint8_t id1 = s->product_id1 ? s->product_id1 : 0x30u;
    uint8_t id2 = s->product_id1 ? s->product_id2 : 0x70u;
    fct3065_model_sensor_t keep = *s; /* observations survive a re-plug */
    memset(s, 0, sizeof *s);
    s->motion_latches = keep.motion_latches;
    s->reads = keep.reads;
    s->writes = keep.writes;
    s->thold_violations = keep.thold_violations;
    s->recovery_violations = keep.recovery_violations;
    s->contention = keep.contention;
    s->sclk_violations = keep.sclk_violations;
    s->overflows = keep.overflows;
    s->present = present;
    s->product_id1 = id1;
    s->product_id2 = id2;
    s->quality = 0x40u;
    s->configuration = 0x01u; /* reset resolution: 1000 CPI */
    /* Powered mid-transfer, the port counts from here: out of step until a resync. Its timing
     * is then no fault of the host's, so only a port in step checks it. */
    s->last_edge_ns = t_ns;
    s->synced = t_ns - m->line_edge_ns[i] > 50000u || t_ns == 0;
}

void fct3065_model_move(fct3065_model_t *m, int i, int32_t dx, int32_t dy)
{
    m->s[i].motion_x += dx;
    m->s[i].motion_y += dy;
}

static int8_t saturate(int32_t v, bool *ovf)
{
    if (v > 127) { *ovf = true; return 127; }
    if (v < -128) { *ovf = true; return -128; }
    return (int8_t)v;
}

static uint8_t register_read(fct3065_model_sensor_t *s, uint8_t addr, uint64_t t_ns)
{
    uint8_t v;
    s->reads++;
    switch (addr) {
    case 0x00: return s->product_id1;
    case 0x01: return s->product_id2;
    case 0x02: {
        bool xo = false, yo = false;
        bool mot = s->motion_x != 0 || s->motion_y != 0;
        s->delta_x = saturate(s->motion_x, &xo);
        s->delta_y = saturate(s->motion_y, &yo);
        s->motion_x = s->motion_y = 0; /* beyond 8 bits the chip loses it */
        s->overflows += (uint32_t)xo + (uint32_t)yo;
        s->motion_latch_ns = t_ns;
        s->motion_latches++;
        return (uint8_t)((mot ? 0x80u : 0) | (yo ? 0x10u : 0) | (xo ? 0x08u : 0) |
                         (s->configuration & 0x07u));
    }
    case 0x03: v = (uint8_t)s->delta_x; s->delta_x = 0; return v;
    case 0x04: v = (uint8_t)s->delta_y; s->delta_y = 0; return v;
    case 0x05: return s->operation_mode;
    case 0x06: return s->configuration;
    case 0x07: return s->quality;
    case 0x09: return s->write_protect;
    default: return 0;
    }
}

static void register_write(fct3065_model_sensor_t *s, uint8_t addr, uint8_t v)
{
    s->writes++;
    switch (addr) {
    case 0x05: s->operation_mode = v; break;
    case 0x06:
        if (s->write_protect == 0x5Au) s->configuration = v; /* protected on PAW parts */
        break;
    case 0x09: s->write_protect = v; break;
    default: break;
    }
}

static void sensor_edge(fct3065_model_sensor_t *s, bool rising, bool host_bit, uint64_t t)
{
    if (t - s->last_edge_ns >= FCT3065_MODEL_T_SIWTT_NS) {
        s->nbits = 0; /* serial-port watchdog: idle resyncs the port */
        s->synced = true;
    }
    s->last_edge_ns = t;
    if (!rising) {
        if (s->nbits == 0) {
            s->driving = false; /* a new transfer: the host owns SDIO */
            if (s->synced && s->after_write &&
                t - s->write_done_ns < FCT3065_MODEL_T_WRITE_RECOVERY_NS) {
                s->recovery_violations++;
            }
            s->after_write = false;
        } else if (s->nbits >= 8 && !s->write) {
            if (s->synced && s->nbits == 8 && t - s->addr_done_ns < FCT3065_MODEL_T_HOLD_NS) {
                s->thold_violations++;
            }
            s->driving = true;
            s->level = (uint8_t)((s->out >> (15 - s->nbits)) & 1u);
        }
        return;
    }
    if (s->nbits < 8 || s->write) {
        s->shift = (uint8_t)((s->shift << 1) | (host_bit ? 1u : 0u));
    }
    s->nbits++;
    if (s->nbits == 8) {
        s->addr = s->shift & 0x7Fu;
        s->write = (s->shift & 0x80u) != 0;
        s->addr_done_ns = t;
        if (!s->write) {
            s->out = register_read(s, s->addr, t);
        }
    } else if (s->nbits == 16) {
        if (s->write) {
            register_write(s, s->addr, s->shift);
            s->write_done_ns = t;
            s->after_write = true;
        }
        s->nbits = 0; /* a read's last bit stays driven until the next falling edge */
    }
}

void fct3065_model_sclk(fct3065_model_t *m, bool level, uint8_t host_ddr, uint8_t host_port,
                        uint64_t t_ns)
{
    if (level == m->sclk) {
        return; /* not an edge */
    }
    m->sclk = level;
    m->last_edge_ns = t_ns;
    fct3065_model_sclk_lines(m, 0xFFu, level, host_ddr, host_port, t_ns);
}

void fct3065_model_sclk_lines(fct3065_model_t *m, uint8_t lines, bool level, uint8_t host_ddr,
                              uint8_t host_port, uint64_t t_ns)
{
    uint8_t sdio = fct3065_model_sdio(m, host_ddr, host_port);
    for (int i = 0; i < m->n; i++) {
        uint8_t bit = (uint8_t)(1u << i);
        if (!(lines & bit) || ((m->line_sclk & bit) != 0) == level) {
            continue; /* not this chip's line, or no edge on it */
        }
        m->line_sclk = (uint8_t)(level ? m->line_sclk | bit : m->line_sclk & ~bit);
        uint64_t half_ns = t_ns - m->line_edge_ns[i];
        bool timed = m->line_edge_ns[i] != 0;
        m->line_edge_ns[i] = t_ns;
        fct3065_model_sensor_t *s = &m->s[i];
        if (!s->present) {
            continue;
        }
        if (timed && s->synced && half_ns < m->t_sclk_half_min_ns) {
            s->sclk_violations++; /* the chip may miss this edge */
        }
        if (s->driving && (host_ddr & bit) && ((host_port >> i) & 1u) != s->level) {
            s->contention++;
        }
        sensor_edge(s, level, (sdio >> i) & 1u, t_ns);
    }
}

uint8_t fct3065_model_driving(const fct3065_model_t *m)
{
    uint8_t mask = 0;
    for (int i = 0; i < m->n; i++) {
        if (m->s[i].present && m->s[i].driving) {
            mask |= (uint8_t)(1u << i);
        }
    }
    return mask;
}

uint8_t fct3065_model_sdio(const fct3065_model_t *m, uint8_t host_ddr, uint8_t host_port)
{
    uint8_t v = 0;
    for (int i = 0; i < 8; i++) {
        uint8_t bit = (uint8_t)(1u << i);
        int level;
        if (i < m->n && m->s[i].present && m->s[i].driving) {
            level = m->s[i].level;
        } else if (host_ddr & bit) {
            level = (host_port & bit) != 0;
        } else {
            level = m->pullups && (host_port & bit); /* AVR pull-up: PORT=1 with DDR=0 */
        }
        if (level) {
            v |= bit;
        }
    }
    return v;
}
