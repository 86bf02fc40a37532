/* AVR board peripherals (MEGA 2560, ATmega328P: the same Timer1, USART0 and watchdog; what
 * differs, vector names and pins, is in include/boards/): Timer1 tick, USART0 with
 * interrupt-driven TX/RX, watchdog. */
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
#define FRAME_PORT MP_CAT(PORT, MP_FRAME_PROBE_PORT_ID)
#define FRAME_DDR  MP_CAT(DDR, MP_FRAME_PROBE_PORT_ID)

#define TIMER1_HZ F_CPU        /* prescaler 1: TCNT1 counts CPU cycles (the latch alignment) */
#define TICK_US   (1000000ul / MP_TICK_HZ)
#define UBRR_2X   ((F_CPU / 8u + MP_BAUD / 2u) / MP_BAUD - 1u)
#define RX_RING   64u          /* power of two, uint8_t indices: atomic on the AVR */

_Static_assert(F_CPU % (8ul * MP_BAUD) == 0, "MP_BAUD not exact at this F_CPU (U2X)");
_Static_assert(TIMER1_HZ % MP_TICK_HZ == 0, "MP_TICK_HZ does not divide the timer clock");
_Static_assert(TIMER1_HZ / MP_TICK_HZ <= 65536ul, "tick period beyond Timer1's 16 bits");
_Static_assert(MP_LATCH_ALIGN_CYCLES < TIMER1_HZ / MP_TICK_HZ / 4u, "latch alignment too late");

static volatile uint8_t ticks_run; /* wraps; the watchdog kick compares it */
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

/* The tick. Entered with interrupts off, which stay off (the transmit interrupt turned off
 * first) until board_burst_begin waits for the latch instant: so the path from the compare to
 * the MOTION_STATUS latch has only the prologue and a few loads in it, whatever the UART is
 * doing, and the alignment (MP_LATCH_ALIGN_CYCLES) can be short. From the latch on, the
 * receive interrupt nests (it stretches SCLK phases, which the chips allow, never the
 * sampling instant of one sensor against another). A compare match while a tick still runs
 * is not a new tick: it is skipped and counted (tick_overruns); its motion stays in the
 * chips. */
static uint8_t tx_irq_saved; /* UDRIE0 as it was at the tick's start */
#if MP_GYRO
/* The gyro's TWI interrupt (twi_avr.c) is masked from the tick's entry to the latch, like the
 * transmit interrupt; TWINT is written 0 (writing 1 would clear a pending flag). The TWI
 * holds SCL low meanwhile. */
#define TWI_MASK() (TWCR = (uint8_t)(TWCR & (uint8_t)~(_BV(TWIE) | _BV(TWINT))))
#define TWI_UNMASK() (TWCR = (uint8_t)((TWCR & (uint8_t)~_BV(TWINT)) | _BV(TWIE)))
#else
#define TWI_MASK() ((void)0)
#define TWI_UNMASK() ((void)0)
#endif

ISR(TIMER1_COMPA_vect)
{
    static volatile bool running;
    static uint8_t skipped;
    tick_time_us += TICK_US;
    if (running) {
        skipped++;
        return;
    }
    running = true;
    uint8_t b = UCSR0B;
    tx_irq_saved = (uint8_t)(b & _BV(UDRIE0));
    UCSR0B = (uint8_t)(b & (uint8_t)~_BV(UDRIE0));
    TWI_MASK();
    BUSY_PORT |= _BV(MP_BUSY_BIT);
    uint8_t late = skipped;
    skipped = 0;
    app_tick(tick_time_us, late);
    board_latched(); /* a tick that read no motion never reached them */
    board_burst_end();
    ticks_run++;
    BUSY_PORT &= (uint8_t)~_BV(MP_BUSY_BIT);
    running = false;
}

/* Runs once per byte: every 160 cycles at 1 Mbaud, i.e. ~50-90 times per millisecond with
 * the stream running, so it is written out: 42 cycles from the interrupt to the reti (the C
 * version of mp_link_pop() takes ~75, the earlier hand version 61). The ring's read pointer
 * lives in GPIOR1/GPIOR2 (in/out, one cycle), the compares are cpse (no SREG to save), and the
 * ring is 256-aligned so its end is found by the pointer's high byte alone. */
#define UCSR0B_BASE (_BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0)) /* UDRIE0 off */
_Static_assert(MP_TX_RING_SIZE % 256u == 0, "the UDRE interrupt wraps on the high byte");
ISR(MP_BOARD_UART_UDRE_vect, ISR_NAKED)
{
    __asm__ volatile(
        "push r24\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "in r30, %[tlo]\n\t"
        "in r31, %[thi]\n\t"
        "lds r24, %[head]\n\t"
        "cpse r24, r30\n\t"
        "rjmp 1f\n\t"
        "lds r24, %[head]+1\n\t"
        "cpse r24, r31\n\t"
        "rjmp 1f\n\t"
        "ldi r24, %[idle]\n\t" /* empty: the interrupt off until the next kick */
        "sts %[ucsrb], r24\n\t"
        "rjmp 3f\n"
        "1:\n\t"
        "ld r24, Z+\n\t"
        "sts %[udr], r24\n\t"
        "ldi r24, hi8(%[end])\n\t"
        "cpse r31, r24\n\t"
        "rjmp 2f\n\t"
        "ldi r31, hi8(%[buf])\n" /* the low byte is already the buffer's (256-aligned) */
        "2:\n\t"
        "out %[tlo], r30\n\t"
        "out %[thi], r31\n"
        "3:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r24\n\t"
        "reti\n\t"
        ::[tlo] "I"(_SFR_IO_ADDR(GPIOR1)), [thi] "I"(_SFR_IO_ADDR(GPIOR2)),
          [head] "i"(&app_tx_link.head), [buf] "i"(app_tx_ring),
          [end] "i"(app_tx_ring + MP_TX_RING_SIZE), [udr] "n"(_SFR_MEM_ADDR(UDR0)),
          [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)), [idle] "M"(UCSR0B_BASE));
}

ISR(MP_BOARD_UART_RX_vect)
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
    FRAME_DDR |= _BV(MP_FRAME_PROBE_BIT);

    UCSR0A = _BV(U2X0); /* before UBRR0: simavr derives the baud rate when UBRR0 is written */
    UBRR0 = UBRR_2X;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = UCSR0B_BASE;

    /* Interrupt then reset: 250 ms without a kick marks, 250 ms more resets. */
    wdt_enable(WDTO_250MS);
    WDTCSR |= _BV(WDIE);
    sei();
}

void board_start_ticks(void)
{
    TCCR1A = 0;
    TCNT1 = 0;
    OCR1A = (uint16_t)(TIMER1_HZ / MP_TICK_HZ - 1u);
    TIMSK1 = _BV(OCIE1A);
    TCCR1B = _BV(WGM12) | _BV(CS10); /* CTC on OCR1A, clk/1: starts counting */
}

uint8_t board_reset_cause(void) { return reset_cause; }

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

/* Longer than the receive interrupt (~55 cycles): one that starts just before the cli has
 * finished before the aligned instant. */
#define LATCH_QUIET_CYCLES 96u
_Static_assert(MP_LATCH_ALIGN_CYCLES > LATCH_QUIET_CYCLES + 200u, "latch alignment too early");

void board_burst_begin(void)
{
    /* Interrupts were off since the tick's entry (a few us). The receive interrupt may run
     * until shortly before the latch; then all interrupts are off for LATCH_QUIET_CYCLES plus
     * the address byte only (~20 us: the UART's 2-byte receive FIFO plus its shift register
     * hold 20-30 us at 1 Mbaud). The transmit interrupt stays off for the whole burst. */
    sei();
    while (TCNT1 < (uint16_t)(MP_LATCH_ALIGN_CYCLES - LATCH_QUIET_CYCLES)) {
    }
    cli();
    while (TCNT1 < (uint16_t)MP_LATCH_ALIGN_CYCLES) {
    }
}

void board_latched(void)
{
    TWI_UNMASK();
    sei();
}

void board_burst_end(void)
{
    UCSR0B |= tx_irq_saved; /* the main loop cannot have kicked: it does not run in a tick */
    tx_irq_saved = 0;
}

void board_framing(bool on)
{
    if (on) {
        FRAME_PORT |= _BV(MP_FRAME_PROBE_BIT);
    } else {
        FRAME_PORT &= (uint8_t)~_BV(MP_FRAME_PROBE_BIT);
    }
}

void board_watchdog_kick(void)
{
    static uint8_t ticks_seen;
    if (ticks_run == ticks_seen) {
        return;
    }
    ticks_seen = ticks_run;
    wdt_reset();
    if (!(WDTCSR & _BV(WDIE))) { /* the interrupt stage fired but we recovered */
        wdt_mark = 0;
        WDTCSR |= _BV(WDIE);
    }
}
#endif /* MP_HOST_TEST */
