/* A sensor bus whose lines answer what the caller chooses, tick by tick (adversary_bus.c). */
#ifndef MP_ADVERSARY_BUS_H
#define MP_ADVERSARY_BUS_H

#include <stdint.h>

enum { ADV_CHIP = 0, ADV_ONES = 1, ADV_GARBAGE = 2, ADV_CLASSES = 3 };

/* Line i's class for the transfers of the next tick. */
extern uint8_t adversary_bus_class[8];
/* The last transfer's first two bytes as line 0 was sent them (address, a write's value), and
 * the number of transfers so far: the caller reads the tick's maintenance transfer here. */
extern uint8_t adversary_bus_last[2];
extern int adversary_bus_transfers;

#endif
