/* How long a thread that went to sleep takes to run again when another
 * thread wakes it (docs/performance.md, round 18): the cost a fork-join
 * pays at the start and end of a parallel phase when the other thread had
 * gone idle. Thread B blocks on a condition variable (its vCPU halts);
 * thread A stamps the clock and signals; B stamps the clock when it runs.
 * Against it, the same hand-over with B spinning on an atomic flag.
 * Prints the median and 90th percentile of 2000 hand-overs each.
 *
 *   gcc -O2 -o wake_probe benches/experiments/wake_probe.c -lpthread && ./wake_probe
 */
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

#define N 2000
static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t cv = PTHREAD_COND_INITIALIZER;
static int turn = 0;                 /* hand-over number, under mu */
static atomic_int spin_turn = 0;     /* the same for the spinning mode */
static double sent[N], seen[N];
static int spinning;

static void *waiter(void *arg) {
    (void)arg;
    for (int k = 1; k <= N; k++) {
        if (spinning) {
            while (atomic_load_explicit(&spin_turn, memory_order_acquire) < k) {
            }
        } else {
            pthread_mutex_lock(&mu);
            while (turn < k) pthread_cond_wait(&cv, &mu);
            pthread_mutex_unlock(&mu);
        }
        seen[k - 1] = now();
    }
    return 0;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(void) {
    for (spinning = 0; spinning <= 1; spinning++) {
        turn = 0;
        atomic_store(&spin_turn, 0);
        pthread_t t;
        pthread_create(&t, 0, waiter, 0);
        for (int k = 1; k <= N; k++) {
            usleep(300); /* long enough for the waiter to sleep (or keep spinning) */
            sent[k - 1] = now();
            if (spinning) {
                atomic_store_explicit(&spin_turn, k, memory_order_release);
            } else {
                pthread_mutex_lock(&mu);
                turn = k;
                pthread_cond_signal(&cv);
                pthread_mutex_unlock(&mu);
            }
        }
        pthread_join(t, 0);
        double d[N];
        for (int k = 0; k < N; k++) d[k] = 1e6 * (seen[k] - sent[k]);
        qsort(d, N, sizeof d[0], cmp);
        printf("%s: wake-up latency median %.1f us, 90th percentile %.1f us\n",
               spinning ? "spinning waiter" : "sleeping waiter", d[N / 2], d[9 * N / 10]);
    }
    return 0;
}
