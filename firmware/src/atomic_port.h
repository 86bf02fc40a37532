/* Critical sections around data shared with interrupts; nothing to do in host tests. */
#ifndef MP_ATOMIC_PORT_H
#define MP_ATOMIC_PORT_H

/* Keeps the compiler from moving memory accesses across it: a snapshot handed over by a
 * volatile flag must be complete before the flag says so. */
#define MP_BARRIER() __asm__ __volatile__("" ::: "memory")

#ifdef MP_HOST_TEST
#define MP_ATOMIC(block) do { block } while (0)
#else
#include <util/atomic.h>
#define MP_ATOMIC(block) ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { block }
#endif

#endif
