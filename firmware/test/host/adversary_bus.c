/* A sensor bus whose lines answer what the caller chooses, tick by tick: the adversary of
 * test_cpi_bound.c. Implements bus_port.h (MP_HOST_TEST, shared SCLK). Each line i answers every
 * read transfer of the tick by its class adversary_bus_class[i]: a chip that answers (PRODUCT_ID1
 * 0x30, PRODUCT_ID2 0x70, IMAGE_QUALITY 0x40, everything else 0: no motion), a line that reads
 * all ones (unplugged, the pull-up), or one that answers garbage (0x00 for every register: a
 * wrong ID, a line stuck low). The address each line was sent is decoded from the bits the host
 * drives, so a faulted line, sent address 0x00, answers its PRODUCT_ID1 as a real chip does. */
#include "adversary_bus.h"

#include "bus_port.h"

uint8_t adversary_bus_class[8];
uint8_t adversary_bus_last[2];
int adversary_bus_transfers;

static uint8_t host_port = 0xFFu;
static int driving, sclk_level = 1, bits_in;
static uint8_t addr[8];
static int drive_bits;

static uint8_t answer(int i)
{
    switch (adversary_bus_class[i]) {
    case ADV_ONES: return 0xFFu;
    case ADV_GARBAGE: return 0x00u;
    default: break;
    }
    switch (addr[i] & 0x7Fu) {
    case 0x00: return 0x30u; /* PRODUCT_ID1 */
    case 0x01: return 0x70u; /* PRODUCT_ID2 */
    case 0x07: return 0x40u; /* IMAGE_QUALITY */
    default: return 0x00u;   /* MOTION_STATUS, deltas: no motion */
    }
}

void bus_init(void)
{
    host_port = MP_SDIO_IDLE;
    driving = 0;
    sclk_level = 1;
}

void bus_sclk_low(void) { sclk_level = 0; }

void bus_sclk_high(void)
{
    if (!sclk_level && driving) { /* the chips sample the address bit on the rising edge */
        for (int i = 0; i < MP_N_SENSORS; i++) {
            addr[i] = (uint8_t)((addr[i] << 1) | ((host_port >> i) & 1u));
        }
        /* the transfer as the host sent it (the OR of the lines: a faulted line is sent
         * address 0x00 instead of the register) */
        if (drive_bits < 16) {
            uint8_t *b = &adversary_bus_last[drive_bits / 8];
            *b = (uint8_t)((*b << 1) | ((host_port & MP_SENSOR_MASK) != 0));
            drive_bits++;
        }
    }
    sclk_level = 1;
}

void bus_sdio_drive(uint8_t level_bits)
{
    if (!driving) { /* a new transfer */
        for (int i = 0; i < MP_N_SENSORS; i++) addr[i] = 0;
        driving = 1;
        adversary_bus_transfers++;
        drive_bits = 0;
        adversary_bus_last[0] = adversary_bus_last[1] = 0;
    }
    host_port = level_bits;
}

void bus_sdio_release(void)
{
    driving = 0;
    bits_in = 0;
}

uint8_t bus_sdio_get(void)
{
    uint8_t v = (uint8_t)~MP_SENSOR_MASK;
    for (int i = 0; i < MP_N_SENSORS; i++) {
        v |= (uint8_t)(((answer(i) >> (7 - bits_in)) & 1u) << i);
    }
    bits_in++;
    return v;
}

void bus_delay_ns(uint32_t ns) { (void)ns; }
