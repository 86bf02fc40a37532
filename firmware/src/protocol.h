/* Constants of the wire protocol, named and numbered as in protocol/spec.md (v1.4). */
#ifndef MP_PROTOCOL_H
#define MP_PROTOCOL_H

#define MP_PROTO_VERSION 0x14u /* S4: major << 4 | minor */
#define MP_PROTO_MAJOR   1u
#define MP_PROTO_MINOR   4u

#define MP_HEADER_LEN 2u   /* S4: version, type */
#define MP_CRC_LEN    2u   /* S3.2 */
#define MP_BODY_MAX   254u /* S2.2 */

/* S6: device -> host. */
#define MP_MSG_SAMPLE 0x01u
#define MP_MSG_INFO   0x02u
#define MP_MSG_HEALTH 0x03u
#define MP_MSG_ACK    0x04u
#define MP_MSG_NAK    0x05u

/* S8: host -> device. */
#define MP_CMD_GET_INFO       0x81u
#define MP_CMD_SET_FRAME_RATE 0x82u
#define MP_CMD_SET_CPI        0x83u
#define MP_CMD_RESET_COUNTERS 0x84u
#define MP_CMD_PING           0x85u
#define MP_CMD_GET_HEALTH     0x86u

/* S6.1 SAMPLE status bits. */
#define MP_ST_OK     0x01u
#define MP_ST_MOTION 0x02u
#define MP_ST_DXOVF  0x04u
#define MP_ST_DYOVF  0x08u
#define MP_ST_FAULT  0x10u
#define MP_ST_REINIT 0x20u
#define MP_ST_QFRESH 0x40u
#define MP_ST_SKIPPED 0x80u /* 1.1 */

/* S6.1.9 SAMPLE gyro block `gyro_status` bits (1.4). */
#define MP_GYRO_ST_OK        0x01u
#define MP_GYRO_ST_FAULT     0x02u
#define MP_GYRO_ST_REINIT    0x04u
#define MP_GYRO_ST_SATURATED 0x08u
#define MP_GYRO_ST_STUCK     0x10u
#define MP_GYRO_ST_MISSING   0x20u

/* S6.2 INFO gyro_chip (1.4). */
#define MP_GYRO_CHIP_NONE    0u
#define MP_GYRO_CHIP_MPU6050 1u
#define MP_GYRO_CHIP_LSM6DSO 2u
#define MP_GYRO_CHIP_LSM6DS3 3u

/* S6.2 INFO wiring. */
#define MP_WIRING_SHARED_CLOCK 0u
#define MP_WIRING_SEQUENTIAL   1u
#define MP_WIRING_CLOCK_PER_SENSOR 2u /* 1.3 */

/* S6.2 INFO board (1.2). */
#define MP_BOARD_NOT_SAID   0u
#define MP_BOARD_MEGA2560   1u
#define MP_BOARD_ATMEGA328P 2u

/* S6.2 INFO reset_cause bits (the same layout as the AVR's MCUSR low nibble). */
#define MP_RESET_POWER_ON  0x01u
#define MP_RESET_EXTERNAL  0x02u
#define MP_RESET_BROWN_OUT 0x04u
#define MP_RESET_WATCHDOG  0x08u

/* S6.2 INFO info_kind (1.4). */
#define MP_INFO_BOOT   0u
#define MP_INFO_ANSWER 1u

/* S8.3 NAK reasons. */
#define MP_NAK_BAD_CRC      1u
#define MP_NAK_FRAMING      2u
#define MP_NAK_OVERSIZE     3u
#define MP_NAK_BAD_VERSION  4u
#define MP_NAK_UNKNOWN_TYPE 5u
#define MP_NAK_BAD_LENGTH   6u
#define MP_NAK_OUT_OF_RANGE 7u

/* Payload lengths (S6.1-S6.5). */
#define MP_SAMPLE_LEN(n) (7u + 10u * (n))
#define MP_SAMPLE_GYRO_LEN 13u /* 1.4: the gyro block after the sensors (S6.1.9) */
/* INFO: 1.3's 21 + 2n, then 1.4's gyro fields and its timing block (S6.2.3). */
#define MP_INFO_GYRO_LEN 16u   /* 1.4: the gyro fields after `board` */
#define MP_INFO_TIMING_LEN 26u /* 1.4: info_kind .. fallback_resync_ms, after the gyro */
#define MP_INFO_LEN(n)   (21u + 2u * (n) + MP_INFO_GYRO_LEN + MP_INFO_TIMING_LEN)
#define MP_HEALTH_LEN(n) (29u + 6u * (n))
#define MP_ACK_LEN       6u
#define MP_NAK_LEN       3u

#endif /* MP_PROTOCOL_H */
