/*
 * Board: Arduino MEGA 2560 (ATmega2560, 16 MHz, 8 KiB RAM, USB bridge: ATmega16U2).
 * The one place for this board's pins and MCU facts; included by mousepose_config.h (never
 * directly). Timer1, USART0 and the watchdog are driven by src/board_avr.c, common to the AVR
 * boards; what differs between them is here.
 */
#ifndef MP_BOARD_MEGA2560_H
#define MP_BOARD_MEGA2560_H

/* INFO `board` (protocol/spec.md S6.2: MP_BOARD_MEGA2560 in protocol.h) and names. */
#define MP_BOARD_ID   1u
#define MP_BOARD_MCU  "atmega2560" /* avr-gcc -mmcu, avrdude -p, simavr's core */

/* Pins (port letters as bare tokens: A -> PORTA/DDRA/PINA).
 * PORTA bits 0..7 = digital 22..29: one free 8-bit port, so N = 1..8 with zero skew;
 * PC7 = digital 30; PB7 = digital 13 (the LED). */
#define MP_BOARD_MAX_SENSORS 8
/* The gyro's TWI (MP_GYRO): PD1 = D20 SDA, PD0 = D21 SCL, a port of their own. */
#define MP_BOARD_MAX_SENSORS_WITH_GYRO 8
#define MP_SDIO_PORT_ID A
#define MP_SCLK_PORT_ID C
#define MP_SCLK_BIT     7
/* One SCLK per sensor (MP_WIRING 2): sensor i's SCLK on PCi (digital 37 - i: D37..D30). PORTC
 * is all ours (the shared SCLK's PC7 is sensor 7's clock then), so N = 1..8. */
#define MP_SCLKS_PORT_ID C
#define MP_SCLKS_SHIFT   0
#define MP_BOARD_SCLKS_MAX 8
/* High while a tick's work (bus reads, accumulation, framing) runs: scope/simavr budget probe. */
#define MP_BUSY_PORT_ID B
#define MP_BUSY_BIT     7
/* High while the main loop frames and queues a message (PB6 = digital 12). */
#define MP_FRAME_PROBE_PORT_ID B
#define MP_FRAME_PROBE_BIT     6

/* Timer: Timer1 (16 bits) CTC at clk/1; its compare-A vector's number (the rig counts the
 * ticks on it: sim_rig.c). */
#define MP_BOARD_TICK_VECTOR_NUM 17

/* UART: USART0 through the 16U2 bridge (exact at 1000000 baud, U2X UBRR = 1). */
#define MP_BOARD_UART_RX_vect   USART0_RX_vect
#define MP_BOARD_UART_UDRE_vect USART0_UDRE_vect
#define MP_BOARD_BAUD 1000000ul

/* RAM: 8 KiB. TX ring 1024 B (~11 SAMPLEs of N = 8); the CRC tables in RAM (two loads of
 * 2 cycles a byte in the framer). */
#define MP_BOARD_TX_RING_SIZE 1024u
#define MP_BOARD_CRC_IN_FLASH 0
#define MP_BOARD_FLASH_BYTES  262144ul /* the rig's profile covers the whole flash */

/* Reset cause: the stk500v2 bootloader may clear MCUSR before the firmware runs; the
 * watchdog's interrupt-stage mark in .noinit (board_avr.c) still reports a watchdog reset. */

#endif
