/*
 * Board: ATmega328P at 16 MHz: Arduino Nano (CH340 or FT232 bridge), Uno (16U2 bridge), Pro
 * Mini 5 V (an external USB-serial adapter). 2 KiB RAM, 32 KiB flash. The one place for this
 * board's pins and MCU facts; included by mousepose_config.h when MP_BOARD_NANO is defined
 * (platformio.ini's 328P envs). src/board_avr.c drives Timer1, USART0 and the watchdog.
 */
#ifndef MP_BOARD_NANO328P_H
#define MP_BOARD_NANO328P_H

/* INFO `board` (protocol/spec.md S6.2: MP_BOARD_ATMEGA328P in protocol.h) and names. */
#define MP_BOARD_ID   2u
#define MP_BOARD_MCU  "atmega328p"

/* Pins. The 328P has no free 8-bit port: PORTB 6/7 are the crystal, PORTC6 is RESET, PORTD 0/1
 * the UART. PORTC0..5 (A0..A5) is the widest run of one port: sensor i's SDIO on PCi, one
 * `in` samples all of them, so N = 1..6 with zero skew (a 7th and 8th sensor would need a
 * second port, read one instruction later: skew 62.5 ns, not done).
 * SCLK on PB0 = D8; busy probe PB5 = D13 (the LED); frame probe PB4 = D12. */
#define MP_BOARD_MAX_SENSORS 6
/* The gyro's TWI (MP_GYRO) is PC4 = A4 SDA, PC5 = A5 SCL: the SDIO port's top two bits, so a
 * gyro build reads N = 1..4 on PC0..3. The SDIO port writes leave PC4/PC5's PORT bits high
 * (their internal pull-ups on, under the TWI, which owns the pins while enabled). */
#define MP_BOARD_MAX_SENSORS_WITH_GYRO 4
#define MP_SDIO_PORT_ID C
#define MP_SCLK_PORT_ID B
#define MP_SCLK_BIT     0
/* One SCLK per sensor (MP_WIRING 2): sensor i's SCLK on PD(2 + i) = D(2 + i), D2..D7: the six
 * pins of PORTD after the UART's PD0/PD1, so N = 1..6 as with the shared clock. The clock
 * writes set PD0/PD1's PORT bits high: the USART owns those pins (PD0's pull-up on an idle
 * high line is harmless). Nothing else may sit on PORTD. */
#define MP_SCLKS_PORT_ID D
#define MP_SCLKS_SHIFT   2
#define MP_BOARD_SCLKS_MAX 6
#define MP_BUSY_PORT_ID B
#define MP_BUSY_BIT     5
#define MP_FRAME_PROBE_PORT_ID B
#define MP_FRAME_PROBE_BIT     4

/* Timer: Timer1 (16 bits) CTC at clk/1; compare-A is vector 11 on the 328P. */
#define MP_BOARD_TICK_VECTOR_NUM 11

/* UART: USART0 (the vectors have no 0 in their names on the 328P). 1000000 baud is exact at
 * 16 MHz (U2X, UBRR = 1) and on both bridges: the Uno's 16U2 (16 MHz, the same divider) and
 * the Nano clones' CH340 (its documented rates include 1 M and 2 M). */
#define MP_BOARD_UART_RX_vect   USART_RX_vect
#define MP_BOARD_UART_UDRE_vect USART_UDRE_vect
#define MP_BOARD_BAUD 1000000ul

/* RAM: 2 KiB with the stack. TX ring 512 B (7 SAMPLEs of N = 6; the UDRE interrupt needs a
 * multiple of 256, 256-aligned); the CRC tables in flash (lpm: 3 cycles a load instead of 2,
 * 512 B of RAM back). */
#define MP_BOARD_TX_RING_SIZE 512u
#define MP_BOARD_CRC_IN_FLASH 1
#define MP_BOARD_FLASH_BYTES  32768ul

/* Reset cause: Optiboot (Uno, Nano "new bootloader") clears MCUSR but starts the firmware at
 * once after a watchdog reset; the .noinit mark (board_avr.c) reports it. The Nano's old
 * ATmegaBOOT does not turn the watchdog off and reboots in a loop after one: see README. */

#endif
