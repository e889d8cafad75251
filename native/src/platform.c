/* platform.c — platform.h on POSIX (Linux, macOS) and on Win32: the one file
 * with operating-system calls in it. */
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#define UNICODE
#include <windows.h>
#else
#define _POSIX_C_SOURCE 200809L
#define _DARWIN_C_SOURCE /* sysconf's _SC_NPROCESSORS_ONLN on macOS */
#define _DEFAULT_SOURCE  /* madvise's MADV_HUGEPAGE on Linux */
#endif

#include "platform.h"
#include "internal.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define READ_CHUNK ((size_t)1 << 30) /* one read or write at most: 1 GiB */

#ifndef _WIN32 /* ------------------------------------------------------ POSIX */
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

struct plat_file {
    int fd;
    char error[128];
};

int plat_open_read(const char *path, plat_file **out, uint64_t *size, hrirdb_error *err)
{
    *out = NULL;
    /* O_NONBLOCK: opening a FIFO must not wait for a writer; it is refused below */
    const int fd = open(path, O_RDONLY | O_NONBLOCK);
    if (fd < 0)
        return hrirdb_fail(err, HRIRDB_EIO, "cannot open %s: %s", path, strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(fd);
        return hrirdb_fail(err, HRIRDB_EIO, "%s is not a regular file", path);
    }
    plat_file *f = calloc(1, sizeof *f);
    if (!f) {
        close(fd);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory");
    }
    f->fd = fd;
    *size = (uint64_t)st.st_size;
    *out = f;
    return HRIRDB_OK;
}

long long plat_read(plat_file *f, void *buf, size_t n)
{
    size_t got = 0;
    while (got < n) {
        const size_t want = n - got < READ_CHUNK ? n - got : READ_CHUNK;
        const ssize_t k = read(f->fd, (unsigned char *)buf + got, want);
        if (k < 0 && errno == EINTR)
            continue;
        if (k < 0) {
            snprintf(f->error, sizeof f->error, "%s", strerror(errno));
            return -1;
        }
        if (k == 0)
            break;
        got += (size_t)k;
    }
    return (long long)got;
}

const char *plat_read_error(const plat_file *f) { return f->error; }

void plat_close(plat_file *f)
{
    if (f) {
        close(f->fd);
        free(f);
    }
}

static int write_all(int fd, const unsigned char *p, size_t n)
{
    while (n > 0) {
        const size_t chunk = n < READ_CHUNK ? n : READ_CHUNK;
        const ssize_t k = write(fd, p, chunk);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return -1;
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

int plat_save(const char *path, const void *data, size_t n, hrirdb_error *err)
{
    /* A name no other thread or process can have: the pid says whose it was,
     * mkstemp makes it unique within the pid. */
    const size_t len = strlen(path);
    char *tmp = malloc(len + 48);
    if (!tmp)
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory");
    snprintf(tmp, len + 48, "%s.tmp-%ld-XXXXXX", path, (long)getpid());
    const int fd = mkstemp(tmp);
    if (fd < 0) {
        const int e = errno;
        free(tmp);
        return hrirdb_fail(err, HRIRDB_EIO, "cannot create a temporary file beside %s: %s", path,
                           strerror(e));
    }
    int ok = fchmod(fd, 0644) == 0; /* mkstemp makes 0600; the cache is shared */
    ok = ok && write_all(fd, data, n) == 0 && fsync(fd) == 0;
    int e = errno;
    ok = (close(fd) == 0) && ok;
    if (ok && rename(tmp, path) != 0) { /* rename replaces even a file others hold open */
        e = errno;
        ok = 0;
    }
    if (!ok) {
        unlink(tmp);
        free(tmp);
        return hrirdb_fail(err, HRIRDB_EIO, "cannot write %s: %s", path, strerror(e));
    }
    free(tmp);
    return HRIRDB_OK;
}

int plat_cores(void)
{
    const long cores = sysconf(_SC_NPROCESSORS_ONLN);
    return cores < 1 ? 1 : (cores > 1 << 16 ? 1 << 16 : (int)cores);
}

void plat_prefer_large_pages(void *p, size_t n)
{
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    const uintptr_t huge = (uintptr_t)1 << 21; /* the 2 MiB pages of transparent huge pages */
    const uintptr_t lo = ((uintptr_t)p + huge - 1) & ~(huge - 1), hi = ((uintptr_t)p + n) & ~(huge - 1);
    if (hi > lo)
        (void)madvise((void *)lo, hi - lo, MADV_HUGEPAGE); /* a hint: refused, the pages stay small */
#else
    (void)p, (void)n;
#endif
}

void plat_nap_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

int plat_thread_start(plat_thread *t, void *(*fn)(void *), void *arg)
{
    return pthread_create(&t->id, NULL, fn, arg) == 0 ? 0 : -1;
}

void plat_thread_join(plat_thread *t) { pthread_join(t->id, NULL); }

#else /* ---------------------------------------------------------------- Win32 */

struct plat_file {
    HANDLE h;
    char error[160];
};

/* The text of a Win32 error code, in UTF-8, without its trailing newline. */
static const char *win_text(DWORD code, char *buf, size_t size)
{
    wchar_t w[160];
    DWORD n = FormatMessageW(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, code, 0, w,
                             (DWORD)(sizeof w / sizeof *w), NULL);
    while (n > 0 && (w[n - 1] == L'\n' || w[n - 1] == L'\r' || w[n - 1] == L' ' || w[n - 1] == L'.'))
        --n;
    int k = n ? WideCharToMultiByte(CP_UTF8, 0, w, (int)n, buf, (int)size - 1, NULL, NULL) : 0;
    if (k <= 0)
        k = snprintf(buf, size, "Windows error %lu", (unsigned long)code);
    buf[k < (int)size ? k : (int)size - 1] = '\0';
    return buf;
}

/* A UTF-8 path as an absolute UTF-16 one with the \\?\ prefix (no 260-character
 * limit, no reinterpretation of its characters); NULL if not valid UTF-8. */
wchar_t *plat_wide_path(const char *path)
{
    const int n = MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, path, -1, NULL, 0);
    if (n <= 0)
        return NULL;
    wchar_t *w = malloc((size_t)n * sizeof *w);
    if (!w || MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, path, -1, w, n) <= 0) {
        free(w);
        return NULL;
    }
    if (wcsncmp(w, L"\\\\?\\", 4) == 0 || wcsncmp(w, L"\\\\.\\", 4) == 0)
        return w; /* already \\?\ or a device */
    const DWORD full = GetFullPathNameW(w, 0, NULL, NULL);
    wchar_t *abs = full ? malloc(((size_t)full + 1) * sizeof *abs) : NULL;
    const DWORD got = abs ? GetFullPathNameW(w, full + 1, abs, NULL) : 0;
    free(w);
    if (got == 0 || got > full) {
        free(abs);
        return NULL;
    }
    const int unc = wcsncmp(abs, L"\\\\", 2) == 0; /* \\server\share\… → \\?\UNC\server\share\… */
    const wchar_t *prefix = unc ? L"\\\\?\\UNC" : L"\\\\?\\";
    const size_t np = wcslen(prefix), skip = unc ? 1 : 0;
    wchar_t *out = malloc((np + got + 1) * sizeof *out);
    if (out) {
        memcpy(out, prefix, np * sizeof *out);
        memcpy(out + np, abs + skip, (got - skip + 1) * sizeof *out);
    }
    free(abs);
    return out;
}

int plat_open_read(const char *path, plat_file **out, uint64_t *size, hrirdb_error *err)
{
    *out = NULL;
    char why[160];
    wchar_t *w = plat_wide_path(path);
    if (!w)
        return hrirdb_fail(err, HRIRDB_EIO, "cannot open %s: not a valid UTF-8 path", path);
    const DWORD attributes = GetFileAttributesW(w);
    if (attributes != INVALID_FILE_ATTRIBUTES && (attributes & FILE_ATTRIBUTE_DIRECTORY)) {
        free(w);
        return hrirdb_fail(err, HRIRDB_EIO, "%s is not a regular file", path);
    }
    /* every share mode: reading a DB never stops another process replacing it */
    HANDLE h = CreateFileW(w, GENERIC_READ, FILE_SHARE_READ | FILE_SHARE_WRITE | FILE_SHARE_DELETE, NULL,
                           OPEN_EXISTING, FILE_ATTRIBUTE_NORMAL | FILE_FLAG_SEQUENTIAL_SCAN, NULL);
    const DWORD e = GetLastError();
    free(w);
    if (h == INVALID_HANDLE_VALUE)
        return hrirdb_fail(err, HRIRDB_EIO, "cannot open %s: %s", path, win_text(e, why, sizeof why));
    LARGE_INTEGER n;
    if (GetFileType(h) != FILE_TYPE_DISK || !GetFileSizeEx(h, &n) || n.QuadPart < 0) {
        CloseHandle(h);
        return hrirdb_fail(err, HRIRDB_EIO, "%s is not a regular file", path);
    }
    plat_file *f = calloc(1, sizeof *f);
    if (!f) {
        CloseHandle(h);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory");
    }
    f->h = h;
    *size = (uint64_t)n.QuadPart;
    *out = f;
    return HRIRDB_OK;
}

long long plat_read(plat_file *f, void *buf, size_t n)
{
    size_t got = 0;
    while (got < n) {
        const size_t want = n - got < READ_CHUNK ? n - got : READ_CHUNK;
        DWORD k = 0;
        if (!ReadFile(f->h, (unsigned char *)buf + got, (DWORD)want, &k, NULL)) {
            win_text(GetLastError(), f->error, sizeof f->error);
            return -1;
        }
        if (k == 0)
            break;
        got += k;
    }
    return (long long)got;
}

const char *plat_read_error(const plat_file *f) { return f->error; }

void plat_close(plat_file *f)
{
    if (f) {
        CloseHandle(f->h);
        free(f);
    }
}

int plat_save(const char *path, const void *data, size_t n, hrirdb_error *err)
{
    char why[160];
    wchar_t *wpath = plat_wide_path(path);
    if (!wpath)
        return hrirdb_fail(err, HRIRDB_EIO, "cannot write %s: not a valid UTF-8 path", path);
    const size_t len = strlen(path);
    char *tmp = malloc(len + 48);
    wchar_t *wtmp = NULL;
    if (!tmp) {
        free(wpath);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory");
    }
    /* "<path>.tmp-<pid>-XXXXXX" as POSIX's mkstemp makes it; CREATE_NEW makes it ours alone */
    static volatile LONG counter;
    HANDLE h = INVALID_HANDLE_VALUE;
    DWORD e = 0;
    for (int attempt = 0; attempt < 64 && h == INVALID_HANDLE_VALUE; ++attempt) {
        uint64_t x = (uint64_t)InterlockedIncrement(&counter) * 0x9E3779B97F4A7C15ull ^ GetTickCount64() ^
                     (uint64_t)(uintptr_t)&x;
        char six[7];
        for (int i = 0; i < 6; ++i, x /= 36)
            six[i] = "0123456789abcdefghijklmnopqrstuvwxyz"[x % 36];
        six[6] = '\0';
        snprintf(tmp, len + 48, "%s.tmp-%lu-%s", path, (unsigned long)GetCurrentProcessId(), six);
        free(wtmp);
        wtmp = plat_wide_path(tmp);
        h = wtmp ? CreateFileW(wtmp, GENERIC_WRITE, 0, NULL, CREATE_NEW, FILE_ATTRIBUTE_NORMAL, NULL)
                 : INVALID_HANDLE_VALUE;
        e = GetLastError();
        if (h == INVALID_HANDLE_VALUE && e != ERROR_FILE_EXISTS && e != ERROR_ALREADY_EXISTS)
            break;
    }
    if (h == INVALID_HANDLE_VALUE) {
        free(tmp), free(wtmp), free(wpath);
        return hrirdb_fail(err, HRIRDB_EIO, "cannot create a temporary file beside %s: %s", path,
                           win_text(e, why, sizeof why));
    }
    int ok = 1;
    for (size_t done = 0; ok && done < n;) {
        const size_t chunk = n - done < READ_CHUNK ? n - done : READ_CHUNK;
        DWORD k = 0;
        ok = WriteFile(h, (const unsigned char *)data + done, (DWORD)chunk, &k, NULL) && k > 0;
        done += k;
    }
    ok = ok && FlushFileBuffers(h);
    e = GetLastError();
    ok = CloseHandle(h) && ok;
    int held = 0, readonly = 0;
    /* Replacing a file another process holds open fails (sharing violation or
     * access denied) until it lets go: a virus scanner lets go in moments, a
     * reader of ours never holds it (every share mode), anyone else may not. */
    const DWORD target = GetFileAttributesW(wpath); /* Windows will not replace a read-only file (Wine would) */
    readonly = target != INVALID_FILE_ATTRIBUTES && (target & FILE_ATTRIBUTE_READONLY);
    ok = ok && !readonly;
    for (int attempt = 0; ok; ++attempt) {
        if (MoveFileExW(wtmp, wpath, MOVEFILE_REPLACE_EXISTING | MOVEFILE_WRITE_THROUGH))
            break;
        e = GetLastError();
        held = e == ERROR_SHARING_VIOLATION || e == ERROR_ACCESS_DENIED || e == ERROR_LOCK_VIOLATION;
        if (!held || attempt == 20)
            ok = 0;
        else
            Sleep(25);
    }
    int rc = HRIRDB_OK;
    if (!ok) {
        DeleteFileW(wtmp);
        if (readonly)
            rc = hrirdb_fail(err, HRIRDB_EIO, "cannot replace %s: it is read-only; it is kept as it was", path);
        else if (held)
            rc = hrirdb_fail(err, HRIRDB_EIO, "cannot replace %s: another program holds it open (%s); it is kept as it was",
                             path, win_text(e, why, sizeof why));
        else
            rc = hrirdb_fail(err, HRIRDB_EIO, "cannot write %s: %s", path, win_text(e, why, sizeof why));
    }
    free(tmp), free(wtmp), free(wpath);
    return rc;
}

int plat_cores(void)
{
    const DWORD n = GetActiveProcessorCount(ALL_PROCESSOR_GROUPS);
    return n < 1 ? 1 : (n > 1 << 16 ? 1 << 16 : (int)n);
}

void plat_prefer_large_pages(void *p, size_t n)
{
    (void)p, (void)n; /* large pages need a privilege Windows grants no artist by default */
}

void plat_nap_ms(int ms) { Sleep((DWORD)ms); }

typedef struct trampoline {
    void *(*fn)(void *);
    void *arg;
} trampoline;

static DWORD WINAPI run_trampoline(LPVOID p)
{
    trampoline t = *(trampoline *)p;
    free(p);
    t.fn(t.arg);
    return 0;
}

int plat_thread_start(plat_thread *t, void *(*fn)(void *), void *arg)
{
    trampoline *tr = malloc(sizeof *tr);
    if (!tr)
        return -1;
    tr->fn = fn, tr->arg = arg;
    t->handle = CreateThread(NULL, 0, run_trampoline, tr, 0, NULL);
    if (!t->handle) {
        free(tr);
        return -1;
    }
    return 0;
}

void plat_thread_join(plat_thread *t)
{
    WaitForSingleObject(t->handle, INFINITE);
    CloseHandle(t->handle);
}

#endif
