/* Minimal test runner for the host-compiled firmware tests: `prog --list` names the cases,
 * `prog NAME...` runs them (pytest drives one process per case). */
#ifndef MP_CHECK_H
#define MP_CHECK_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

extern int check_failures;

#define CHECK(cond, ...)                                                         \
    do {                                                                         \
        if (!(cond)) {                                                           \
            check_failures++;                                                    \
            fprintf(stderr, "%s:%d: CHECK(%s) failed: ", __FILE__, __LINE__, #cond); \
            fprintf(stderr, __VA_ARGS__);                                        \
            fputc('\n', stderr);                                                 \
        }                                                                        \
    } while (0)

#define CHECK_EQ(a, b)                                                           \
    CHECK((long long)(a) == (long long)(b), "%s = %lld, %s = %lld", #a,          \
          (long long)(a), #b, (long long)(b))

typedef struct {
    const char *name;
    void (*fn)(void);
} check_case_t;

static inline int check_main(const check_case_t *cases, int argc, char **argv)
{
    if (argc == 2 && strcmp(argv[1], "--list") == 0) {
        for (const check_case_t *c = cases; c->name; c++) {
            puts(c->name);
        }
        return 0;
    }
    for (int a = 1; a < argc; a++) {
        const check_case_t *c = cases;
        while (c->name && strcmp(c->name, argv[a]) != 0) {
            c++;
        }
        if (!c->name) {
            fprintf(stderr, "no test case %s\n", argv[a]);
            return 2;
        }
        c->fn();
    }
    return check_failures ? 1 : 0;
}

#endif
