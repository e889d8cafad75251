/* platform.h — the little the DB asks of the operating system (files, threads,
 * cores), one layer with a POSIX and a Win32 side (platform.c), the same
 * behaviour and error messages on both. Paths are UTF-8 everywhere; on
 * Windows they become UTF-16 with the \\?\ prefix, so names in any script and
 * paths over 260 characters work. Not part of the public API. */
#ifndef SATF_PLATFORM_H
#define SATF_PLATFORM_H

#include "hrirdb.h"

#ifndef _WIN32
#include <pthread.h>
#endif

/* A file open for reading: a regular file only (a FIFO or folder is refused
 * by name), opened so that another process may still replace it. */
typedef struct plat_file plat_file;
int plat_open_read(const char *path, plat_file **out, uint64_t *size, hrirdb_error *err);
/* Read up to n bytes (fewer only at the end): the count, or -1 with
 * plat_read_error() saying why. */
long long plat_read(plat_file *f, void *buf, size_t n);
const char *plat_read_error(const plat_file *f);
void plat_close(plat_file *f);

/* Write n bytes to `path` whole or not at all: a temporary file of this
 * process beside it ("<path>.tmp-<pid>-XXXXXX", hrir/db.py finds stale ones),
 * flushed to disk, then put in the path's place. A path another process
 * holds open (Windows refuses to replace it) is retried briefly, then left as
 * it was: the path always holds the old file or the new one, never neither. */
int plat_save(const char *path, const void *data, size_t n, hrirdb_error *err);

#ifdef _WIN32
#include <wchar.h>
/* A UTF-8 path as the absolute \\?\ UTF-16 path the Win32 calls here take
 * (malloc'd), or NULL if it is not valid UTF-8. */
wchar_t *plat_wide_path(const char *path);
#endif

int plat_cores(void);
/* Ask for [p, p + n) to be backed by large pages where the OS does that on
 * request (Linux's transparent huge pages): a DB's look-ups land anywhere in
 * tens of MB and then miss the TLB far less. A hint; elsewhere nothing. */
void plat_prefer_large_pages(void *p, size_t n);
void plat_nap_ms(int ms);

typedef struct plat_thread {
#ifdef _WIN32
    void *handle;
#else
    pthread_t id;
#endif
} plat_thread;
/* 0 when started; fn(arg) runs on it */
int plat_thread_start(plat_thread *t, void *(*fn)(void *), void *arg);
void plat_thread_join(plat_thread *t);

#endif
