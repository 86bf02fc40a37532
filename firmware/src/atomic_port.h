/* Critical sections around data shared with interrupts; nothing to do in host tests. */
#ifndef MP_ATOMIC_PORT_H
#define MP_ATOMIC_PORT_H

#ifdef MP_HOST_TEST
#define MP_ATOMIC(block) do { block } while (0)
#else
#include <util/atomic.h>
#define MP_ATOMIC(block) ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { block }
#endif

#endif
