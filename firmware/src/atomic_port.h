/* Critical sections around data shared with interrupts; nothing to do in host tests. */
#ifndef MP_ATOMIC_PORT_H
#define MP_ATOMIC_PORT_H

/* Keeps the compiler from moving memory accesses across it: a snapshot handed over by a
 * volatile flag must be complete before the flag says so. */
#define MP_BARRIER() __asm__ __volatile__("" ::: "memory")

#ifdef MP_HOST_TEST
#define MP_ATOMIC(block) do { block } while (0)
/* Host tests: a place in the main loop where the tick interrupt may come; a test harness
 * runs a tick there to replay a race the AVR has (app.c defines a weak empty default). */
void mp_test_interrupt_point(void);
#define MP_INTERRUPT_POINT() mp_test_interrupt_point()
#else
#define MP_INTERRUPT_POINT() ((void)0)
#include <util/atomic.h>
#define MP_ATOMIC(block) ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { block }
#endif

#endif
