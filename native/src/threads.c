/* threads.c — chunked work on a few threads, progress polled from the caller's
 * thread (so a Python callback runs where it may take the GIL). */
#include "internal.h"
#include "platform.h"

#include <stdatomic.h>
#include <stdlib.h>

#define MAX_THREADS 256

typedef struct job {
    atomic_uint_fast64_t next;
    atomic_uint_fast64_t done;
    atomic_int cancel;
    atomic_int failure;
    atomic_int running;
    uint64_t n, chunk;
    hrirdb_chunk_fn fn;
    void *ctx;
} job;

typedef struct worker {
    job *job;
    int id;
} worker;

int hrirdb_thread_count(int requested)
{
    if (requested > 0)
        return requested > MAX_THREADS ? MAX_THREADS : requested;
    const int cores = plat_cores();
    return cores > MAX_THREADS ? MAX_THREADS : cores;
}

static void *work(void *arg)
{
    worker *w = arg;
    job *j = w->job;
    for (;;) {
        if (atomic_load(&j->cancel))
            break;
        const uint64_t begin = atomic_fetch_add(&j->next, j->chunk);
        if (begin >= j->n)
            break;
        const uint64_t end = begin + j->chunk < j->n ? begin + j->chunk : j->n;
        const int rc = j->fn(begin, end, j->ctx, w->id);
        if (rc) {
            int none = 0;
            atomic_compare_exchange_strong(&j->failure, &none, rc);
            atomic_store(&j->cancel, 1);
            break;
        }
        atomic_fetch_add(&j->done, end - begin);
    }
    atomic_fetch_sub(&j->running, 1);
    return NULL;
}

int hrirdb_parallel(uint64_t n, uint64_t chunk, int threads, hrirdb_chunk_fn fn,
                    void *ctx, hrirdb_progress_fn progress, void *user)
{
    job j;
    atomic_init(&j.next, 0);
    atomic_init(&j.done, 0);
    atomic_init(&j.cancel, 0);
    atomic_init(&j.failure, 0);
    j.n = n;
    j.chunk = chunk ? chunk : 1;
    j.fn = fn;
    j.ctx = ctx;
    threads = hrirdb_thread_count(threads);
    plat_thread ids[MAX_THREADS];
    worker workers[MAX_THREADS];
    atomic_init(&j.running, threads);
    int started = 0;
    for (int i = 0; i < threads; ++i) {
        workers[i].job = &j;
        workers[i].id = i;
        if (plat_thread_start(&ids[i], work, &workers[i]) != 0) {
            atomic_fetch_sub(&j.running, threads - i);
            break;
        }
        ++started;
    }
    if (started == 0) { /* no thread could start: do it here */
        atomic_store(&j.running, 1);
        workers[0].job = &j;
        workers[0].id = 0;
        work(&workers[0]);
    }
    int cancelled = 0;
    while (progress && atomic_load(&j.running) > 0) {
        if (progress && !cancelled &&
            progress(atomic_load(&j.done), n, user) != 0) {
            cancelled = 1;
            atomic_store(&j.cancel, 1);
        }
        plat_nap_ms(1); /* a late wake-up costs little */
    }
    for (int i = 0; i < started; ++i)
        plat_thread_join(&ids[i]);
    const int failure = atomic_load(&j.failure);
    if (failure)
        return failure;
    if (cancelled || atomic_load(&j.done) < n)
        return HRIRDB_ECANCELLED;
    if (progress && progress(n, n, user) != 0)
        return HRIRDB_ECANCELLED;
    return HRIRDB_OK;
}
