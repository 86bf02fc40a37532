/* FCT3065 lock-step bus transfers; see fct3065.h. */
#include "fct3065.h"

#include "bus_port.h"

const uint16_t fct3065_cpi_table[FCT3065_CPI_COUNT] = {800u, 1000u, 1300u, 1600u};

int8_t fct3065_cpi_code(uint16_t cpi)
{
    for (uint8_t i = 0; i < FCT3065_CPI_COUNT; i++) {
        if (fct3065_cpi_table[i] == cpi) {
            return (int8_t)i;
        }
    }
    return -1;
}

void fct3065_init_bus(void) { bus_init(); }

/* Host drives: change SDIO while SCLK is low, the chips sample on the rising edge. Lines
 * outside `live` get zeros. */
static void clock_out(uint8_t byte, uint8_t live)
{
    for (uint8_t bit = 0; bit < 8; bit++) {
        bus_sclk_low();
        bus_sdio_drive((byte & 0x80u) ? live : 0x00u);
        BUS_DELAY_US(FCT3065_T_SCLK_LOW_US);
        bus_sclk_high();
        BUS_DELAY_US(FCT3065_T_SCLK_HIGH_US);
        byte = (uint8_t)(byte << 1);
    }
}

static inline __attribute__((always_inline)) void read_data(fct3065_read_t *out)
{
    bus_sdio_release();
    BUS_DELAY_US(FCT3065_T_HOLD_US);
    /* Chips change SDIO after the falling edge; sample at the end of the high phase. One port
     * read per bit samples every sensor at the same instant. */
    for (uint8_t b = 0; b < 8; b++) {
        bus_sclk_low();
        BUS_DELAY_US(FCT3065_T_SCLK_LOW_US);
        bus_sclk_high();
        BUS_DELAY_US(FCT3065_T_SCLK_HIGH_US);
        out->raw[b] = bus_sdio_get();
    }
}

void fct3065_read_all(uint8_t reg, fct3065_read_t *out, uint8_t quiet)
{
    clock_out((uint8_t)(reg & (uint8_t)~FCT3065_ADDR_WRITE), (uint8_t)~quiet);
    read_data(out);
}

void fct3065_read_motion_all(fct3065_read_t *out, uint8_t quiet)
{
    bus_burst_begin();
    clock_out(FCT3065_REG_MOTION_STATUS, (uint8_t)~quiet); /* 8th rising edge: the latch */
    bus_latch_done();
    read_data(out);
}

void fct3065_unpack(const fct3065_read_t *r, uint8_t out[MP_N_SENSORS])
{
    fct3065_unpack_masked(r, 0xFFu, out);
}

void fct3065_unpack_masked(const fct3065_read_t *r, uint8_t keep, uint8_t out[MP_N_SENSORS])
{
    /* A bit-matrix transpose: each pass takes bit 0 of every raw sample (sensor i's bit after
     * i passes), MSB first. On the AVR, lsr/rol move that bit through the carry: 2 cycles a
     * bit, the samples kept in registers. */
    uint8_t r0 = r->raw[0] & keep, r1 = r->raw[1] & keep, r2 = r->raw[2] & keep;
    uint8_t r3 = r->raw[3] & keep, r4 = r->raw[4] & keep, r5 = r->raw[5] & keep;
    uint8_t r6 = r->raw[6] & keep, r7 = r->raw[7] & keep;
    for (uint8_t i = 0; i < MP_N_SENSORS; i++) {
        uint8_t v;
#ifdef __AVR__
        __asm__("lsr %1\n\trol %0\n\t" "lsr %2\n\trol %0\n\t"
                "lsr %3\n\trol %0\n\t" "lsr %4\n\trol %0\n\t"
                "lsr %5\n\trol %0\n\t" "lsr %6\n\trol %0\n\t"
                "lsr %7\n\trol %0\n\t" "lsr %8\n\trol %0"
                : "=&r"(v), "+r"(r0), "+r"(r1), "+r"(r2), "+r"(r3), "+r"(r4), "+r"(r5),
                  "+r"(r6), "+r"(r7));
#else
        v = (uint8_t)(((r0 & 1u) << 7) | ((r1 & 1u) << 6) | ((r2 & 1u) << 5) |
                      ((r3 & 1u) << 4) | ((r4 & 1u) << 3) | ((r5 & 1u) << 2) |
                      ((r6 & 1u) << 1) | (r7 & 1u));
        r0 >>= 1; r1 >>= 1; r2 >>= 1; r3 >>= 1; r4 >>= 1; r5 >>= 1; r6 >>= 1; r7 >>= 1;
#endif
        out[i] = v;
    }
}

void fct3065_burst_end(void) { bus_burst_end(); }

void fct3065_idle_tick(void) { bus_latch_done(); }

void fct3065_write_all(uint8_t reg, uint8_t value)
{
    clock_out((uint8_t)(reg | FCT3065_ADDR_WRITE), 0xFFu);
    clock_out(value, 0xFFu);
    bus_sdio_release();
}

void fct3065_resync_start(uint8_t lines)
{
    fct3065_resync_low(lines);
    BUS_DELAY_US(FCT3065_T_RESYNC_US);
    fct3065_resync_high(lines);
}

#if FCT3065_CLOCK_PER_LINE
void fct3065_resync_low(uint8_t lines)
{
    bus_sdio_release();
    bus_sclk_select((uint8_t)~lines, lines);
}

void fct3065_resync_high(uint8_t lines) { bus_sclk_select((uint8_t)~lines, 0); }

void fct3065_clock_only(uint8_t clocked) { bus_sclk_select(clocked, 0); }
#else
void fct3065_resync_low(uint8_t lines)
{
    (void)lines; /* one SCLK: every chip */
    bus_sdio_release();
    bus_sclk_low();
}

void fct3065_resync_high(uint8_t lines)
{
    (void)lines;
    bus_sclk_high();
}

void fct3065_clock_only(uint8_t clocked) { (void)clocked; }
#endif

bool fct3065_product_id_ok(uint8_t product_id1)
{
    return product_id1 == FCT3065_PRODUCT_ID1_A || product_id1 == FCT3065_PRODUCT_ID1_B;
}
