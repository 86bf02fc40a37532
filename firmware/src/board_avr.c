/* MEGA 2560 peripherals: Timer1 tick, USART0 with interrupt-driven TX/RX, watchdog. */
#ifndef MP_HOST_TEST
#include "board.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>

#include "app.h"
#include "mousepose_config.h"
#include "protocol.h"

#define MP_CAT_(a, b) a##b
#define MP_CAT(a, b) MP_CAT_(a, b)
#define BUSY_PORT MP_CAT(PORT, MP_BUSY_PORT_ID)
#define BUSY_DDR  MP_CAT(DDR, MP_BUSY_PORT_ID)

#define TIMER1_HZ (F_CPU / 8u) /* prescaler 8: 0.5 us resolution at 16 MHz */
#define TICK_US   (1000000ul / MP_TICK_HZ)
#define UBRR_2X   ((F_CPU / 8u + MP_BAUD / 2u) / MP_BAUD - 1u)
#define RX_RING   64u          /* power of two, uint8_t indices: atomic on the AVR */

_Static_assert(F_CPU % (8ul * MP_BAUD) == 0, "MP_BAUD not exact at this F_CPU (U2X)");
_Static_assert(TIMER1_HZ % MP_TICK_HZ == 0, "MP_TICK_HZ does not divide the timer clock");

static volatile uint8_t ticks_pending;
static volatile uint32_t tick_time_us;
static volatile uint8_t rx_buf[RX_RING];
static volatile uint8_t rx_head, rx_tail;
static uint8_t reset_cause;

/* Survives a watchdog reset (no .data/.bss init): the watchdog's interrupt stage marks it just
 * before the reset stage, because the MEGA's bootloader may clear MCUSR before we see it. */
#define WDT_MARK 0x5744u /* "WD" */
static uint16_t wdt_mark __attribute__((section(".noinit")));
static uint8_t mcusr_at_boot __attribute__((section(".noinit")));

/* Runs before main: a watchdog reset leaves the watchdog on with its shortest timeout. */
void board_early(void) __attribute__((naked, used, section(".init3")));
void board_early(void)
{
    mcusr_at_boot = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

ISR(WDT_vect) { wdt_mark = WDT_MARK; }

ISR(TIMER1_COMPA_vect)
{
    tick_time_us += TICK_US;
    ticks_pending++;
}

ISR(USART0_UDRE_vect)
{
    int16_t b = mp_link_pop(&app_tx_link);
    if (b < 0) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
    } else {
        UDR0 = (uint8_t)b;
    }
}

ISR(USART0_RX_vect)
{
    uint8_t b = UDR0;
    uint8_t next = (uint8_t)((rx_head + 1u) & (RX_RING - 1u));
    if (next != rx_tail) { /* full: the byte is lost; the frame then fails its CRC */
        rx_buf[rx_head] = b;
        rx_head = next;
    }
}

void board_init(void)
{
    reset_cause = (uint8_t)(mcusr_at_boot & 0x0Fu); /* PORF EXTRF BORF WDRF = spec bits */
    if (wdt_mark == WDT_MARK) {
        reset_cause |= MP_RESET_WATCHDOG;
    }
    wdt_mark = 0;

    BUSY_DDR |= _BV(MP_BUSY_BIT);

    UCSR0A = _BV(U2X0); /* before UBRR0: simavr derives the baud rate when UBRR0 is written */
    UBRR0 = UBRR_2X;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);

    TCCR1A = 0;
    TCCR1B = _BV(WGM12) | _BV(CS11); /* CTC on OCR1A, clk/8 */
    OCR1A = (uint16_t)(TIMER1_HZ / MP_TICK_HZ - 1u);
    TIMSK1 = _BV(OCIE1A);

    /* Interrupt then reset: 250 ms without a kick marks, 250 ms more resets. */
    wdt_enable(WDTO_250MS);
    WDTCSR |= _BV(WDIE);
    sei();
}

uint8_t board_reset_cause(void) { return reset_cause; }

uint8_t board_wait_tick(uint32_t *t_us)
{
    uint8_t n;
    do {
        cli();
        n = ticks_pending;
        if (n) {
            ticks_pending = 0;
            *t_us = tick_time_us;
        }
        sei();
    } while (!n);
    return (uint8_t)(n - 1u);
}

bool board_rx_byte(uint8_t *byte)
{
    uint8_t tail = rx_tail;
    if (tail == rx_head) {
        return false;
    }
    *byte = rx_buf[tail];
    rx_tail = (uint8_t)((tail + 1u) & (RX_RING - 1u));
    return true;
}

void board_tx_kick(void) { UCSR0B |= _BV(UDRIE0); }

void board_busy(bool on)
{
    if (on) {
        BUSY_PORT |= _BV(MP_BUSY_BIT);
    } else {
        BUSY_PORT &= (uint8_t)~_BV(MP_BUSY_BIT);
    }
}

void board_watchdog_kick(void)
{
    wdt_reset();
    if (!(WDTCSR & _BV(WDIE))) { /* the interrupt stage fired but we recovered */
        wdt_mark = 0;
        WDTCSR |= _BV(WDIE);
    }
}
#endif /* MP_HOST_TEST */
