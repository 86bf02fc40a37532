/*
 * The MEGA 2560 board: tick timer, UART0, watchdog, reset cause, busy probe pin.
 * AVR only (board_avr.c); everything above it is portable.
 */
#ifndef MP_BOARD_H
#define MP_BOARD_H

#include <stdbool.h>
#include <stdint.h>

void board_init(void);
/* Spec S6.2 reset_cause bits of the reset that started this run. */
uint8_t board_reset_cause(void);
/* Blocks until the next tick; *t_us = device clock at that tick. Returns how many ticks
 * were missed before it (the previous tick's work overran). */
uint8_t board_wait_tick(uint32_t *t_us);
bool board_rx_byte(uint8_t *byte);
void board_tx_kick(void);
void board_busy(bool on);
void board_watchdog_kick(void);

#endif
