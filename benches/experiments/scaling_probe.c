/* Two threads against one on this machine, without any synchronisation
 * inside the timed loops (docs/performance.md, round 18): each thread runs
 * the same work on its own data, and the throughput ratio is
 * 2 t_one / max(t_two). Kernels: `alu` (four independent multiply-add
 * chains, no memory), `l2-256K` (sums over a private 256 KiB array, in
 * each core's L2), `l3-4M` (a private 4 MiB array per thread: 8 MiB for
 * two, in the shared L3). Three rounds.
 *
 *   gcc -O2 -mavx2 -o scaling_probe benches/experiments/scaling_probe.c -lpthread && ./scaling_probe
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

typedef struct {
    int kind;
    long n;
    double res, secs;
} job;

static void *run(void *p) {
    job *j = p;
    double t0 = now();
    if (j->kind == 0) {
        double a = 1.0, b = 1.0, c = 1.0, d = 1.0;
        for (long i = 0; i < j->n; i++) {
            a = a * 1.0000001 + 1e-9;
            b = b * 0.9999999 + 1e-9;
            c = c * 1.0000002 - 1e-9;
            d = d * 0.9999998 + 2e-9;
        }
        j->res = a + b + c + d;
    } else {
        long m = (j->kind == 1 ? 256 * 1024 : 4 * 1024 * 1024) / 8;
        double *x = malloc(m * sizeof(double));
        for (long i = 0; i < m; i++) x[i] = i % 7;
        double s[8] = {0};
        t0 = now();
        for (long r = 0; r < j->n; r++)
            for (long i = 0; i < m; i += 8)
                for (int k = 0; k < 8; k++) s[k] += x[i + k];
        j->res = s[0] + s[1] + s[2] + s[3] + s[4] + s[5] + s[6] + s[7];
        free(x);
    }
    j->secs = now() - t0;
    return 0;
}

int main(void) {
    const long n[3] = {400000000L, 80000, 4000};
    const char *name[3] = {"alu", "l2-256K", "l3-4M"};
    for (int round = 0; round < 3; round++)
        for (int k = 0; k < 3; k++) {
            job one = {k, n[k], 0, 0};
            run(&one);
            job two[2] = {{k, n[k], 0, 0}, {k, n[k], 0, 0}};
            pthread_t t[2];
            for (int i = 0; i < 2; i++) pthread_create(&t[i], 0, run, &two[i]);
            for (int i = 0; i < 2; i++) pthread_join(t[i], 0);
            double slow = two[0].secs > two[1].secs ? two[0].secs : two[1].secs;
            printf("%s: one %.3f s, two %.3f %.3f s, throughput ratio %.2f (%g)\n", name[k],
                   one.secs, two[0].secs, two[1].secs, 2 * one.secs / slow,
                   one.res + two[0].res + two[1].res);
            fflush(stdout);
        }
    return 0;
}
