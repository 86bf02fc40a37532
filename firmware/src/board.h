/*
 * The board (MEGA 2560 or ATmega328P, include/boards/): tick timer, UART0, watchdog, reset cause, busy probe pin.
 * AVR only (board_avr.c); everything above it is portable.
 */
#ifndef MP_BOARD_H
#define MP_BOARD_H

#include <stdbool.h>
#include <stdint.h>

void board_init(void);
/* Starts the tick timer (after the application's own init, so no tick is late at boot):
 * from then on app_tick() runs in the timer interrupt, entered with interrupts off; they come
 * back on (receive only) at the latch wait and after the latch, so the UART keeps going. */
void board_start_ticks(void);
/* Spec S6.2 reset_cause bits of the reset that started this run. */
uint8_t board_reset_cause(void);
bool board_rx_byte(uint8_t *byte);
void board_tx_kick(void);
/* Frame probe pin: high while the main loop frames and queues (the tick has the busy pin). */
void board_framing(bool on);
/* A tick's bus burst (called by the sensor bus, bus_port.h). The tick entered with
 * interrupts off and the UART's transmit interrupt turned off (it would otherwise nest every
 * byte and stretch the burst with the stream's rate). begin: receive interrupts on until
 * shortly before the instant, then off, and wait until the tick timer is
 * MP_LATCH_ALIGN_CYCLES past the tick's compare, so the MOTION_STATUS latch comes at a
 * constant delay after the tick start (spec S6.1.2) whatever delayed the tick's entry.
 * latched: the latch edge is out, interrupts on (receive only). end: transmit interrupt back
 * as it was. */
void board_burst_begin(void);
void board_latched(void);
void board_burst_end(void);
/* Kicks the watchdog only if ticks ran since the last kick: a dead timer resets too. */
void board_watchdog_kick(void);

#endif
