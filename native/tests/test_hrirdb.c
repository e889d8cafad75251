/* test_hrirdb.c — the native library's own tests, hard cases of NOTES §5 first.
 * Prints "N passed, N failed" and exits nonzero on any failure. */
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#define UNICODE
#include <windows.h>
#else
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>
#endif
#include "../src/hrirdb.h"
#include "../src/fibre.h"
#include "../src/frame.h"
#include "../src/global_shadow.h"
#include "../src/hidden.h"
#include "../src/platform.h"
#include "../src/update.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static int passed, failed;
static const char *current;

#define CHECK(cond)                                                                     \
    do {                                                                                \
        if (cond) {                                                                     \
            ++passed;                                                                   \
        } else {                                                                        \
            ++failed;                                                                   \
            fprintf(stderr, "FAIL %s (%s:%d): %s\n", current, __FILE__, __LINE__, #cond); \
        }                                                                               \
    } while (0)

/* --- the file system, for the tests' own files (the library's is platform.c) --- */

#ifdef _WIN32
#define SEP '\\'
#else
#define SEP '/'
#endif

/* Where test files go: $TMPDIR, %TEMP% (Wine and Windows set it), else here. */
static const char *temp_dir(void)
{
    const char *names[] = {"TMPDIR", "TEMP", "TMP"};
    for (int i = 0; i < 3; ++i)
        if (getenv(names[i]) && getenv(names[i])[0])
            return getenv(names[i]);
    return ".";
}

/* A number no other run of this suite is using now. */
static unsigned unique(void)
{
    static unsigned counter;
    return (unsigned)time(NULL) * 2654435761u ^ (unsigned)(size_t)&counter ^ ++counter;
}

static int exists(const char *path)
{
#ifdef _WIN32
    wchar_t *w = plat_wide_path(path);
    const int yes = w && GetFileAttributesW(w) != INVALID_FILE_ATTRIBUTES;
    free(w);
    return yes;
#else
    return access(path, F_OK) == 0;
#endif
}

static int make_dir(const char *path)
{
#ifdef _WIN32
    wchar_t *w = plat_wide_path(path);
    const int ok = w && CreateDirectoryW(w, NULL);
    free(w);
    return ok ? 0 : -1;
#else
    return mkdir(path, 0755);
#endif
}

static void remove_path(const char *path, int folder)
{
#ifdef _WIN32
    wchar_t *w = plat_wide_path(path);
    if (w)
        folder ? RemoveDirectoryW(w) : DeleteFileW(w);
    free(w);
#else
    folder ? rmdir(path) : unlink(path);
#endif
}

/* How many files beside `path` are its save's temporaries ("<name>.tmp-*"). */
static int temporaries_beside(const char *dir, const char *name)
{
    char prefix[512];
    snprintf(prefix, sizeof prefix, "%s.tmp-", name);
    int n = 0;
#ifdef _WIN32
    char pattern[2048];
    snprintf(pattern, sizeof pattern, "%s\\%s*", dir, prefix);
    wchar_t *w = plat_wide_path(pattern);
    WIN32_FIND_DATAW found;
    HANDLE h = w ? FindFirstFileW(w, &found) : INVALID_HANDLE_VALUE;
    free(w);
    if (h != INVALID_HANDLE_VALUE) {
        do
            ++n;
        while (FindNextFileW(h, &found));
        FindClose(h);
    }
#else
    DIR *d = opendir(dir);
    for (struct dirent *e; d && (e = readdir(d));)
        n += strncmp(e->d_name, prefix, strlen(prefix)) == 0;
    if (d)
        closedir(d);
#endif
    return n;
}

static hrirdb_params small(void)
{
    hrirdb_params p;
    hrirdb_params_default(&p);
    p.samples = 48;
    p.view_bins = 6;
    p.light_bins = 5;
    p.pixels = 12;
    p.grid = 10;
    return p;
}

static hrirdb *built(const hrirdb_params *p, int threads)
{
    hrirdb *db = NULL;
    hrirdb_error err;
    if (hrirdb_new(p, &db, &err) || hrirdb_build(db, threads, NULL, NULL, &err)) {
        fprintf(stderr, "build failed: %s\n", err.message);
        hrirdb_release(db);
        return NULL;
    }
    return db;
}

static size_t record_floats(const hrirdb_params *p)
{
    return (size_t)p->samples * p->view_bins * p->light_bins * 2u * p->pixels;
}

static int all_in_range(const float *e, const float *a, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(e[i]) || !isfinite(a[i]) || e[i] < 0.0f || a[i] < 0.0f || a[i] > 1.0f)
            return 0;
    return 1;
}

static void test_params(void)
{
    current = "params";
    hrirdb_params p;
    hrirdb_error err;
    hrirdb_params_default(&p);
    CHECK(hrirdb_params_check(&p, &err) == HRIRDB_OK);
    p.grid = 1;
    CHECK(hrirdb_params_check(&p, &err) == HRIRDB_EINVAL && strstr(err.message, "grid"));
    hrirdb_params_default(&p);
    p.c_alpha = NAN;
    CHECK(hrirdb_params_check(&p, &err) == HRIRDB_EINVAL && strstr(err.message, "c_alpha"));
    hrirdb_params_default(&p);
    p.sigma_min = 0.5;
    p.sigma_max = 0.1;
    CHECK(hrirdb_params_check(&p, &err) == HRIRDB_EINVAL && strstr(err.message, "sigma_min"));
    hrirdb_params_default(&p);
    p.samples = 1u << 20;
    p.view_bins = p.light_bins = 720;
    CHECK(hrirdb_params_check(&p, &err) == HRIRDB_EINVAL && strstr(err.message, "MiB"));
    hrirdb *db = (hrirdb *)1;
    CHECK(hrirdb_new(&p, &db, &err) == HRIRDB_EINVAL && db == NULL);
}

static void test_threads_bit_identical(void)
{
    current = "threads";
    hrirdb_params p = small();
    hrirdb *one = built(&p, 1), *three = built(&p, 3);
    CHECK(one && three);
    if (!one || !three)
        return;
    CHECK(memcmp(hrirdb_records(one), hrirdb_records(three),
                 record_floats(&p) * sizeof(float)) == 0);
    CHECK(hrirdb_checksum(one) == hrirdb_checksum(three));
    const float *r = hrirdb_records(one);
    const size_t P = p.pixels, n = record_floats(&p) / (2 * P);
    int ok = 1;
    for (size_t i = 0; i < n; ++i)
        ok &= all_in_range(r + 2 * P * i, r + 2 * P * i + P, P);
    CHECK(ok);
    hrirdb_release(one);
    hrirdb_release(three);
}

static void trace(const hrirdb_params *p, const double *rho, double sigma, double pv,
                  double pl, float *e, float *a, int *rc)
{
    hrirdb_error err;
    *rc = hrirdb_trace(p, rho, sigma, pv, pl, e, a, &err);
}

static void test_hard_sectors(void)
{
    current = "hard sectors";
    hrirdb_params p = small();
    const uint32_t G = p.grid, P = p.pixels;
    double rho[256 * 256];
    float e[256], a[256], e2[256], a2[256];
    int rc;
    /* empty: nothing reflects, nothing occludes */
    memset(rho, 0, sizeof rho);
    trace(&p, rho, 0.0, 0.3, 1.0, e, a, &rc);
    CHECK(rc == 0);
    int zero = 1;
    for (uint32_t j = 0; j < P; ++j)
        zero &= e[j] == 0.0f && a[j] == 0.0f;
    CHECK(zero);
    /* flat: grad rho = 0 everywhere, the normal falls back to the diffuse mean */
    for (uint32_t i = 0; i < G * G; ++i)
        rho[i] = 0.5;
    trace(&p, rho, 0.05, 0.3, 1.0, e, a, &rc);
    CHECK(rc == 0 && all_in_range(e, a, P));
    CHECK(fabsf(e[P / 2] / a[P / 2] - (float)(p.k_diffuse / M_PI)) < 1e-5f);
    /* saturated: alpha reaches 1 at the very first step */
    hrirdb_params sat = p;
    sat.c_alpha = 1e6;
    trace(&sat, rho, 0.05, 0.3, 1.0, e, a, &rc);
    CHECK(rc == 0 && all_in_range(e, a, P));
    int ones = 1;
    for (uint32_t j = 0; j < P; ++j)
        ones &= fabsf(a[j] - 1.0f) < 1e-6f;
    CHECK(ones);
    /* one strand; rays along both axes and both diagonals; phi at 0 and 2 pi */
    memset(rho, 0, sizeof rho);
    for (uint32_t j = 0; j < G; ++j)
        for (uint32_t i = 0; i < G; ++i) {
            double ds = (i + 0.5) / G - 0.4, dt = (j + 0.5) / G - 0.6;
            rho[j * G + i] = exp(-(ds * ds + dt * dt) / (2 * 0.08 * 0.08));
        }
    const double angles[] = {0.0, M_PI / 4, M_PI / 2, M_PI, 3 * M_PI / 4, 3 * M_PI / 2};
    hrirdb_params paper = p; /* the paper's smoothing, so one strand keeps a clear peak */
    paper.smooth_ratio = 1.5;
    int fine = 1;
    for (size_t k = 0; k < sizeof angles / sizeof *angles; ++k) {
        trace(&paper, rho, 0.08, angles[k], angles[(k + 2) % 6], e, a, &rc);
        fine &= rc == 0 && all_in_range(e, a, P);
        float peak = 0;
        for (uint32_t j = 0; j < P; ++j)
            peak = a[j] > peak ? a[j] : peak;
        fine &= peak > 0.1f;
    }
    CHECK(fine);
    trace(&p, rho, 0.08, 0.0, 0.0, e, a, &rc);
    trace(&p, rho, 0.08, 2 * M_PI, 2 * M_PI, e2, a2, &rc);
    float diff = 0;
    for (uint32_t j = 0; j < P; ++j)
        diff = fmaxf(diff, fmaxf(fabsf(e[j] - e2[j]), fabsf(a[j] - a2[j])));
    CHECK(diff < 1e-5f);
    /* bad input is refused, not traced */
    rho[3] = NAN;
    trace(&p, rho, 0.08, 0.0, 0.0, e, a, &rc);
    CHECK(rc == HRIRDB_EINVAL);
    rho[3] = -1.0;
    trace(&p, rho, 0.08, 0.0, 0.0, e, a, &rc);
    CHECK(rc == HRIRDB_EINVAL);
    rho[3] = 0.0;
    trace(&p, rho, 0.08, INFINITY, 0.0, e, a, &rc);
    CHECK(rc == HRIRDB_EINVAL);
}

static void test_tiny(void)
{
    current = "tiny";
    hrirdb_params p;
    hrirdb_params_default(&p);
    p.pixels = 1;
    p.grid = 2;
    p.samples = 1;
    p.view_bins = 1;
    p.light_bins = 1;
    hrirdb *db = built(&p, 2);
    CHECK(db != NULL);
    if (!db)
        return;
    const float *r = hrirdb_records(db);
    CHECK(all_in_range(r, r + 1, 1));
    float tau[3] = {0.1f, 0.5f, 0.5f}, pv = 7.0f, pl = -3.0f, e, a;
    hrirdb_error err;
    CHECK(hrirdb_lookup(db, 1, tau, &pv, &pl, HRIRDB_LOOKUP_BLEND, 1, &e, &a, &err) == 0);
    CHECK(e == r[0] && a == r[1]);
    hrirdb_release(db);
}

static double wdist(const hrirdb *db, const float *tau, uint32_t i)
{
    const float *f = hrirdb_features(db), *w = hrirdb_feature_weights(db);
    double d = 0;
    for (int a = 0; a < 3; ++a) {
        double x = (double)tau[a] * w[a] - (double)f[3 * i + a] * w[a];
        d += x * x;
    }
    return d;
}

static void test_lookup(void)
{
    current = "lookup";
    hrirdb_params p = small();
    p.samples = 300;
    hrirdb *db = built(&p, 2);
    CHECK(db != NULL);
    if (!db)
        return;
    hrirdb_error err;
    enum { N = 2000 };
    static float tau[N * 3], pv[N], pl[N];
    static int64_t idx[N];
    uint64_t s = 12345;
    for (int i = 0; i < N * 3; ++i) {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        tau[i] = (float)((s >> 40) / 16777216.0) * (i % 3 == 0 ? 0.3f : 1.0f);
    }
    memcpy(tau, hrirdb_features(db) + 3 * 7, sizeof(float) * 3); /* exact hit */
    CHECK(hrirdb_nearest(db, N, tau, 0, idx, &err) == 0);
    int same = 1;
    for (int i = 0; i < N; ++i) {
        uint32_t bi = 0;
        double bd = INFINITY;
        for (uint32_t k = 0; k < p.samples; ++k) {
            double d = wdist(db, tau + 3 * i, k);
            if (d < bd) {
                bd = d;
                bi = k;
            }
        }
        same &= (uint32_t)idx[i] == bi || wdist(db, tau + 3 * i, (uint32_t)idx[i]) == bd;
    }
    CHECK(same);
    CHECK(idx[0] == 7 || wdist(db, tau, (uint32_t)idx[0]) == 0.0);
    /* nearest mode at a bin angle returns the stored record itself */
    const uint32_t P = p.pixels, V = p.view_bins, L = p.light_bins;
    float e[256], a[256];
    pv[0] = (float)(2 * M_PI * 2 / V) - 1e-4f + (float)(4 * M_PI);
    pl[0] = (float)(2 * M_PI * 3 / L) - (float)(2 * M_PI);
    CHECK(hrirdb_lookup(db, 1, tau, pv, pl, HRIRDB_LOOKUP_NEAREST, 1, e, a, &err) == 0);
    const float *r = hrirdb_records(db) + (((size_t)idx[0] * V + 2) * L + 3) * 2 * P;
    CHECK(memcmp(e, r, sizeof(float) * P) == 0 && memcmp(a, r + P, sizeof(float) * P) == 0);
    /* blend mode agrees with the record at an exact sample and bin */
    pv[0] = (float)(2 * M_PI * 2 / V);
    pl[0] = (float)(2 * M_PI * 3 / L);
    CHECK(hrirdb_lookup(db, 1, tau, pv, pl, HRIRDB_LOOKUP_BLEND, 1, e, a, &err) == 0);
    float diff = 0;
    for (uint32_t j = 0; j < P; ++j)
        diff = fmaxf(diff, fmaxf(fabsf(e[j] - r[j]), fabsf(a[j] - r[P + j])));
    CHECK(diff < 1e-4f);
    /* threaded batched look-ups equal single-threaded ones */
    for (int i = 0; i < N; ++i) {
        pv[i] = (float)i * 0.37f;
        pl[i] = (float)i * -0.91f;
    }
    static float bt[8192 * 3], bv[8192], bl[8192], be1[8192 * 12], ba1[8192 * 12],
        be2[8192 * 12], ba2[8192 * 12];
    for (int i = 0; i < 8192; ++i) {
        memcpy(bt + 3 * i, tau + 3 * (i % N), sizeof(float) * 3);
        bv[i] = pv[i % N];
        bl[i] = pl[i % N];
    }
    CHECK(hrirdb_lookup(db, 8192, bt, bv, bl, HRIRDB_LOOKUP_BLEND, 1, be1, ba1, &err) == 0);
    CHECK(hrirdb_lookup(db, 8192, bt, bv, bl, HRIRDB_LOOKUP_BLEND, 2, be2, ba2, &err) == 0);
    CHECK(memcmp(be1, be2, sizeof be1) == 0 && memcmp(ba1, ba2, sizeof ba1) == 0);
    CHECK(all_in_range(be1, ba1, 8192 * 12));
    /* neighbours found once, then blended: the same records, bit for bit */
    static int64_t nid[8192 * 4];
    static double nw[8192 * 4];
    CHECK(hrirdb_neighbours(db, 8192, bt, 2, nid, nw, &err) == 0);
    CHECK(hrirdb_blend(db, 8192, nid, nw, bv, bl, 2, be2, ba2, &err) == 0);
    CHECK(memcmp(be1, be2, sizeof be1) == 0 && memcmp(ba1, ba2, sizeof ba1) == 0);
    nid[4 * 7 + 1] = (int64_t)p.samples;
    CHECK(hrirdb_blend(db, 8192, nid, nw, bv, bl, 1, be2, ba2, &err) == HRIRDB_EINVAL &&
          strstr(err.message, "query 7"));
    /* NaN queries are refused with the query's number */
    tau[3 * 5 + 1] = NAN;
    CHECK(hrirdb_nearest(db, N, tau, 0, idx, &err) == HRIRDB_EINVAL && strstr(err.message, "5"));
    CHECK(hrirdb_lookup(db, 1, tau, pv, pl, 7, 1, e, a, &err) == HRIRDB_EINVAL);
    hrirdb_release(db);
}

static int cancel_at_once(uint64_t done, uint64_t total, void *user)
{
    (void)done;
    (void)total;
    ++*(int *)user;
    return 1;
}

static int count_calls(uint64_t done, uint64_t total, void *user)
{
    int *calls = user;
    ++calls[0];
    if (done == total)
        ++calls[1];
    return 0;
}

static void test_progress_and_cancel(void)
{
    current = "progress";
    hrirdb_params p = small();
    p.samples = 2000;
    hrirdb *db = NULL;
    hrirdb_error err;
    int calls = 0;
    CHECK(hrirdb_new(&p, &db, &err) == 0);
    CHECK(hrirdb_build(db, 2, cancel_at_once, &calls, &err) == HRIRDB_ECANCELLED);
    CHECK(calls >= 1 && !hrirdb_is_built(db));
    CHECK(hrirdb_save(db, "/tmp/never.hrirdb", &err) == HRIRDB_ESTATE);
    hrirdb_release(db);
    int seen[2] = {0, 0};
    p.samples = 64;
    CHECK(hrirdb_new(&p, &db, &err) == 0);
    CHECK(hrirdb_build(db, 2, count_calls, seen, &err) == 0);
    CHECK(seen[0] >= 1 && seen[1] >= 1);
    CHECK(hrirdb_build(db, 2, NULL, NULL, &err) == HRIRDB_ESTATE);
    hrirdb_release(db);
}

static int write_bytes(const char *path, const void *data, size_t n)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    size_t w = fwrite(data, 1, n, f);
    fclose(f);
    return w == n ? 0 : -1;
}

static unsigned char *read_all(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    *n = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *b = malloc(*n);
    if (b && fread(b, 1, *n, f) != *n) {
        free(b);
        b = NULL;
    }
    fclose(f);
    return b;
}

static int load_code(const char *path, const void *data, size_t n, hrirdb_error *err)
{
    hrirdb *db = NULL;
    if (write_bytes(path, data, n))
        return -1;
    int rc = hrirdb_load(path, &db, err);
    hrirdb_release(db);
    return rc;
}

static void test_file(void)
{
    current = "file";
    hrirdb_params p = small();
    hrirdb *db = built(&p, 2);
    CHECK(db != NULL);
    if (!db)
        return;
    char path[1024], bad[1024];
    const unsigned run = unique();
    snprintf(path, sizeof path, "%s%chrirdb-test-%u.hrirdb", temp_dir(), SEP, run);
    snprintf(bad, sizeof bad, "%s%chrirdb-test-%u-bad.hrirdb", temp_dir(), SEP, run);
    hrirdb_error err;
    CHECK(hrirdb_save(db, path, &err) == 0);
    hrirdb *back = NULL;
    CHECK(hrirdb_load(path, &back, &err) == 0);
    if (back) {
        CHECK(memcmp(hrirdb_records(db), hrirdb_records(back),
                     record_floats(&p) * sizeof(float)) == 0);
        CHECK(memcmp(hrirdb_get_params(back), &p, sizeof p) == 0);
        CHECK(hrirdb_build(back, 1, NULL, NULL, &err) == HRIRDB_ESTATE);
        /* an even sample count: records at 128 bytes in memory, built or loaded (a row one cache line) */
        CHECK(p.samples % 2 || ((uintptr_t)hrirdb_records(db) % 128 == 0 && (uintptr_t)hrirdb_records(back) % 128 == 0));
    }
    hrirdb_release(back);
    size_t n = 0;
    unsigned char *good = read_all(path, &n);
    CHECK(good != NULL && n > 200);
    if (!good)
        return;
    unsigned char *b = malloc(n + 16);
    CHECK(load_code(bad, good, n - 1, &err) == HRIRDB_ETRUNCATED);
    CHECK(load_code(bad, good, 100, &err) == HRIRDB_ETRUNCATED);
    CHECK(load_code(bad, good, 0, &err) == HRIRDB_ENOTDB);
    memcpy(b, good, n);
    memset(b + n, 0, 16);
    CHECK(load_code(bad, b, n + 16, &err) == HRIRDB_EFORMAT && strstr(err.message, "after"));
    b[n - 5] ^= 0x40;
    CHECK(load_code(bad, b, n, &err) == HRIRDB_ECHECKSUM);
    memcpy(b, good, n);
    b[0] = 'X';
    CHECK(load_code(bad, b, n, &err) == HRIRDB_ENOTDB && strstr(err.message, "magic"));
    memcpy(b, good, n);
    b[8] = 2; /* version */
    CHECK(load_code(bad, b, n, &err) == HRIRDB_EVERSION);
    memcpy(b, good, n);
    unsigned char t = b[12]; /* byte order tag, reversed */
    b[12] = b[15];
    b[15] = t;
    t = b[13];
    b[13] = b[14];
    b[14] = t;
    CHECK(load_code(bad, b, n, &err) == HRIRDB_EENDIAN);
    memcpy(b, good, n);
    b[40] ^= 1; /* a build parameter */
    CHECK(load_code(bad, b, n, &err) == HRIRDB_ECHECKSUM && strstr(err.message, "header"));
    hrirdb *none = NULL;
    CHECK(hrirdb_load("/nonexistent/x.hrirdb", &none, &err) == HRIRDB_EIO && none == NULL);
    CHECK(hrirdb_save(db, "/nonexistent/x.hrirdb", &err) == HRIRDB_EIO);
    CHECK(!exists("/nonexistent/x.hrirdb.tmp"));
    free(b);
    free(good);
    remove_path(path, 0);
    remove_path(bad, 0);
    hrirdb_release(db);
}

/* Save to `path` and load it back: 1 when what comes back is `db`. */
static int round_trip(const hrirdb *db, const char *path)
{
    hrirdb_error err;
    hrirdb *back = NULL;
    const int ok = hrirdb_save(db, path, &err) == HRIRDB_OK && hrirdb_load(path, &back, &err) == HRIRDB_OK &&
                   hrirdb_checksum(back) == hrirdb_checksum(db);
    if (!ok)
        fprintf(stderr, "  round trip of %s: %s\n", path, err.message);
    hrirdb_release(back);
    return ok;
}

/* Paths a Windows user has: a user name in another script and with spaces,
 * and a cache deeper than the 260 characters of MAX_PATH. */
static void test_platform_paths(void)
{
    current = "platform paths";
    hrirdb_params p = small();
    p.samples = 8;
    hrirdb *db = built(&p, 1);
    CHECK(db != NULL);
    if (!db)
        return;
    char dir[1024], path[2400];
    snprintf(dir, sizeof dir, "%s%cSATF Hair \xc3\xbc\xc3\xb1\xc3\xaf c\xc3\xb8" "d\xc3\xa9 \xe6\x97\xa5\xe6\x9c\xac %u",
             temp_dir(), SEP, unique());
    CHECK(make_dir(dir) == 0);
    snprintf(path, sizeof path, "%s%cdb file.hrirdb", dir, SEP);
    CHECK(round_trip(db, path));
    CHECK(temporaries_beside(dir, "db file.hrirdb") == 0);
    remove_path(path, 0);
    /* six folders of 48 characters: over 300 in all */
    char deep[2048];
    snprintf(deep, sizeof deep, "%s", dir);
    int levels = 0;
    for (; levels < 6; ++levels) {
        const size_t at = strlen(deep);
        snprintf(deep + at, sizeof deep - at, "%c%s-%d", SEP, "a-folder-name-of-forty-eight-characters-----", levels);
        if (make_dir(deep) != 0)
            break;
    }
    CHECK(levels == 6);
    snprintf(path, sizeof path, "%s%chrir-0123456789abcdef.hrirdb", deep, SEP);
    CHECK(strlen(path) > 300);
    CHECK(round_trip(db, path));
    remove_path(path, 0);
    while (levels-- > 0) {
        remove_path(deep, 1);
        *strrchr(deep, SEP) = '\0';
    }
    remove_path(dir, 1);
    CHECK(!exists(dir));
    hrirdb_release(db);
}

/* A DB file another process holds open while it is replaced: Windows refuses
 * to rename over it, POSIX does not; either way the path ends with the old
 * file or the new one, never neither, and no temporary is left. A read-only
 * file (Windows) is kept as it is, said by name. */
static void test_replace_held_open(void)
{
    current = "replace a file held open";
    hrirdb_params p = small();
    p.samples = 8;
    hrirdb *old_db = built(&p, 1);
    p.seed += 1;
    hrirdb *new_db = built(&p, 1);
    CHECK(old_db && new_db && hrirdb_checksum(old_db) != hrirdb_checksum(new_db));
    if (!old_db || !new_db)
        return;
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s%csatf-held-%u", temp_dir(), SEP, unique());
    CHECK(make_dir(dir) == 0);
    snprintf(path, sizeof path, "%s%cheld.hrirdb", dir, SEP);
    CHECK(round_trip(old_db, path));
    hrirdb_error err;
    hrirdb *now = NULL;
#ifdef _WIN32
    /* open as most programs open a file: no FILE_SHARE_DELETE */
    wchar_t *w = plat_wide_path(path);
    HANDLE h = CreateFileW(w, GENERIC_READ, FILE_SHARE_READ, NULL, OPEN_EXISTING, 0, NULL);
    CHECK(h != INVALID_HANDLE_VALUE);
    const int rc = hrirdb_save(new_db, path, &err);
    CHECK(rc == HRIRDB_EIO && strstr(err.message, "holds it open") && strstr(err.message, "kept as it was"));
    CloseHandle(h);
    CHECK(hrirdb_load(path, &now, &err) == HRIRDB_OK && hrirdb_checksum(now) == hrirdb_checksum(old_db));
    hrirdb_release(now);
    now = NULL;
    CHECK(temporaries_beside(dir, "held.hrirdb") == 0);
    /* let go: the save goes through */
    CHECK(round_trip(new_db, path));
    /* a read-only file is kept, and the reason named */
    CHECK(SetFileAttributesW(w, FILE_ATTRIBUTE_READONLY));
    CHECK(hrirdb_save(old_db, path, &err) == HRIRDB_EIO && strstr(err.message, "read-only"));
    CHECK(hrirdb_load(path, &now, &err) == HRIRDB_OK && hrirdb_checksum(now) == hrirdb_checksum(new_db));
    SetFileAttributesW(w, FILE_ATTRIBUTE_NORMAL);
    free(w);
#else
    FILE *held = fopen(path, "rb");
    CHECK(held != NULL);
    CHECK(hrirdb_save(new_db, path, &err) == HRIRDB_OK);
    CHECK(hrirdb_load(path, &now, &err) == HRIRDB_OK && hrirdb_checksum(now) == hrirdb_checksum(new_db));
    /* the holder still reads the whole old file */
    static unsigned char image[1 << 20];
    const size_t n = held ? fread(image, 1, sizeof image, held) : 0;
    hrirdb *was = NULL;
    CHECK(hrirdb_load_memory(image, n, &was, &err) == HRIRDB_OK && hrirdb_checksum(was) == hrirdb_checksum(old_db));
    hrirdb_release(was);
    if (held)
        fclose(held);
    CHECK(temporaries_beside(dir, "held.hrirdb") == 0);
    /* a folder that cannot be written: refused by name, nothing left (root writes anyway) */
    if (geteuid() != 0) {
        CHECK(chmod(dir, 0555) == 0);
        CHECK(hrirdb_save(old_db, path, &err) == HRIRDB_EIO && strstr(err.message, "temporary file"));
        CHECK(temporaries_beside(dir, "held.hrirdb") == 0);
        chmod(dir, 0755);
    }
#endif
    hrirdb_release(now);
    remove_path(path, 0);
    remove_path(dir, 1);
    hrirdb_release(old_db);
    hrirdb_release(new_db);
}

/* An orthographic camera looking down -z at a unit-per-pixel screen: a quad
 * x, y in [0, 4] x [0, 2] of a 8 x 4 image covers exactly 4 x 2 pixel centres. */
static void frame_setup(satf_frame *f, int samples)
{
    memset(f, 0, sizeof *f);
    const double pos[3] = {4, 2, 10}, fwd[3] = {0, 0, -1}, right[3] = {1, 0, 0}, up[3] = {0, 1, 0};
    memcpy(f->position, pos, sizeof pos);
    memcpy(f->forward, fwd, sizeof fwd);
    memcpy(f->right, right, sizeof right);
    memcpy(f->up, up, sizeof up);
    f->scale = 1.0;
    f->ortho = 1;
    f->width = 8, f->height = 4, f->samples = samples, f->two_sided = 1;
    f->lobe_v[0] = f->lobe_v[1] = f->lobe_v[2] = f->lobe_v[3] = 1.0;
    f->tint[0] = f->tint[1] = f->tint[2] = 1.0;
}

/* A slice that only the residual lights: Ā_res = 2π, so S̄ = M_res (v = 1). */
static double frame_terms[2 * 2 * 10], frame_albedo[2 * 10];
static void frame_slice(satf_frame_inputs *in)
{
    memset(frame_terms, 0, sizeof frame_terms);
    for (int k = 0; k < 4; ++k)
        for (int c = 0; c < 3; ++c)
            frame_terms[10 * k + 7 + c] = 6.283185307179586;
    for (int k = 0; k < 20; ++k)
        frame_albedo[k] = 0.25;
    in->fibre_terms = frame_terms, in->fibre_albedo = frame_albedo;
    in->fibre_theta = in->fibre_phi = 2;
}

static void test_frame(void)
{
    current = "frame";
    float positions[12] = {0, 0, 0, 4, 0, 0, 4, 2, 0, 0, 2, 0};
    const float tangents[12] = {0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0};
    const float normals[12] = {0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1};
    int64_t faces[4] = {0, 1, 2, 3};
    const float uv[8] = {0, 0, 1, 0, 1, 1, 0, 1};
    const float alpha[1] = {1.0f}, re[1] = {1.0f};
    const float *refl[1] = {re};
    satf_light sun;
    memset(&sun, 0, sizeof sun);
    sun.kind = SATF_LIGHT_SUN;
    sun.direction[0] = -1; /* l = +x, perpendicular to t: sin(t, l) = 1 */
    sun.colour[0] = sun.colour[1] = sun.colour[2] = 1.0;
    sun.strength = 1.0;
    sun.cutoff = -1;
    satf_frame_inputs in = {positions, tangents, normals, 4, faces, uv, NULL, 1,
                              alpha, NULL, refl, 1, 1, &sun, 1, NULL, NULL, NULL, NULL, 0, 0};
    frame_slice(&in);
    const float lit = (float)satf_fibre_longitudinal(0.0, 1.0, 0.0, 1.0, 1.0); /* θ_i = θ_o = 0 */
    float out[8 * 4 * 4];
    satf_frame f;
    hrirdb_error err;
    frame_setup(&f, 1);
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_OK);
    double covered = 0;
    int exact = 1;
    for (int y = 0; y < 4; ++y)
        for (int x = 0; x < 8; ++x) {
            const float *o = out + 4 * (y * 8 + x);
            const int inside = x < 4 && y >= 2; /* rows top first: the quad is the bottom two */
            covered += o[3];
            exact &= fabsf(o[3] - (inside ? 1.0f : 0.0f)) < 1e-5f;
            exact &= fabsf(o[0] - (inside ? lit : 0.0f)) < 1e-5f; /* S̄ = M_res, alpha 1 */
        }
    CHECK(exact);
    CHECK(fabs(covered - 8.0) < 1e-4);
    /* 2 x 2 samples of a quad edge through the middle of pixel column 4: half covered */
    for (int k = 1; k <= 2; ++k)
        positions[3 * k] = 4.5f;
    frame_setup(&f, 2);
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_OK);
    CHECK(fabsf(out[4 * (3 * 8 + 4) + 3] - 0.5f) < 1e-5f);
    CHECK(fabsf(out[4 * (3 * 8 + 3) + 3] - 1.0f) < 1e-5f);
    /* a NaN corner drops its triangles and nothing else */
    positions[0] = NAN;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_OK);
    int finite = 1;
    for (int i = 0; i < 8 * 4 * 4; ++i)
        finite &= isfinite(out[i]) != 0;
    CHECK(finite);
    positions[0] = 0;
    /* refused: a corner outside the vertices, NaN settings, absurd sizes */
    faces[2] = 4;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL && strstr(err.message, "vertex 4"));
    faces[2] = -1;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL);
    faces[2] = 2;
    float bad_tangents[12];
    memcpy(bad_tangents, tangents, sizeof bad_tangents);
    bad_tangents[4] = INFINITY;
    in.tangents = bad_tangents;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL && strstr(err.message, "tangent"));
    in.tangents = tangents;
    f.position[1] = NAN;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL);
    frame_setup(&f, 9);
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL);
    frame_setup(&f, 1);
    sun.kind = 7;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL);
    sun.kind = SATF_LIGHT_SUN;
    /* the shares' per-channel powers: re = 1/2 lights channel k by (1/2)^tint[k] */
    float half[1] = {0.5f};
    const float *refl_half[1] = {half};
    in.reflectance = refl_half;
    f.tint[0] = 2.0, f.tint[1] = 1.0, f.tint[2] = 0.5;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_OK);
    const float *o = out + 4 * (3 * 8 + 1); /* inside the quad */
    CHECK(fabsf(o[0] - 0.25f * lit) < 1e-5f && fabsf(o[1] - 0.5f * lit) < 1e-5f);
    CHECK(fabsf(o[2] - (float)sqrt(0.5) * lit) < 1e-5f);
    in.reflectance = refl;
    f.tint[1] = 0.0; /* a power of 0 would light an object's shadow (0^0 = 1): refused */
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL && strstr(err.message, "power"));
    f.tint[1] = NAN;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL && strstr(err.message, "power"));
    frame_setup(&f, 1);
    in.map_width = 0;
    CHECK(satf_frame_render(&f, &in, out, &err) == HRIRDB_EINVAL);
}


/* The on-line update on one cluster of 3 sections x 2 layers x 2 sectors:
 * κ = 0 makes every HSV show its sectors' own records, which must be
 * hrirdb_blend's at the same neighbours and angles; threads change nothing;
 * bad input is named. */
/* The white furnace (HAIR_SHADING §4.6): with σ_a = 0 the far-field S̄ of the baked table and
 * Cycles' M integrates to 1 ± 0.01 over the sphere of light directions, at several views. */
static void test_fibre_furnace(void)
{
    current = "fibre furnace";
    enum { T = 32, U = 32, F = 128, H = 512 };
    double *table = malloc(sizeof(double) * T * U * F * 4);
    hrirdb_error err;
    CHECK(table && satf_fibre_bake(T, U, F, H, 1.55, 0.3, 2, table, &err) == HRIRDB_OK);
    if (!table)
        return;
    const double v = 0.0846, alpha = 0.0349; /* roughness 0.3, offset 2° */
    const double lobe_v[4] = {v, v / 4, 4 * v, 4 * v};
    const double views[3] = {0.0, 0.35, 0.87};
    for (int w = 0; w < 3; ++w) {
        const double so = sin(views[w]), co = cos(views[w]);
        const double x = so * (T - 1);
        const int i = (int)x < T - 2 ? (int)x : T - 2;
        const double fx = x - i;
        const double a = -alpha, s1 = sin(a), c1 = cos(a), s2 = 2 * s1 * c1, c2 = c1 * c1 - s1 * s1;
        const double s4 = 2 * s2 * c2, c4 = c2 * c2 - s2 * s2;
        const double tilt[8] = {so * c2 - co * s2, fabs(co * c2 + so * s2), so * c1 + co * s1, fabs(co * c1 - so * s1),
                                so * c4 + co * s4, fabs(co * c4 - so * s4), so, co};
        double total = 0;
        const int nt = 400, nphi = 128;
        for (int ti = 0; ti < nt; ++ti) {
            const double th = (ti + 0.5) * M_PI / nt - M_PI / 2, si = sin(th), ci = cos(th);
            double m[4];
            for (int p = 0; p < 4; ++p)
                m[p] = satf_fibre_longitudinal(si, ci, tilt[2 * p], tilt[2 * p + 1], lobe_v[p]);
            for (int k = 0; k < F; ++k) { /* φ on the table's nodes, the trapezoid over [0, π], twice */
                const double wk = (k == 0 || k == F - 1) ? 0.5 : 1.0;
                const double *lo = table + (((size_t)i * U + (U - 1)) * F + k) * 4;
                const double *hi = table + (((size_t)(i + 1) * U + (U - 1)) * F + k) * 4;
                double s = 0;
                for (int p = 0; p < 3; ++p)
                    s += m[p] * (lo[p] * (1 - fx) + hi[p] * fx);
                s += m[3] * (lo[3] * (1 - fx) + hi[3] * fx) / (2 * M_PI);
                total += 2 * wk * s * ci * (M_PI / nt) * (M_PI / (F - 1));
            }
        }
        (void)nphi;
        CHECK(fabs(total - 1.0) < 0.01);
    }
    free(table);
}

/* The table against a direct quadrature of its definition at one (θ_o, u, φ): TT's h-integral
 * with 20 000 midpoints and the logistic sampled at the bin's centre, where the bin is far
 * narrower than the lobe (β_N = 0.6), and the bake's refusals. */
static void test_fibre_table(void)
{
    current = "fibre table";
    enum { T = 8, U = 8, F = 257, H = 2048 };
    double *table = malloc(sizeof(double) * T * U * F * 4);
    hrirdb_error err;
    CHECK(table && satf_fibre_bake(T, U, F, H, 1.55, 0.6, 1, table, &err) == HRIRDB_OK);
    if (!table)
        return;
    const double eta = 1.55, b = 0.6, s = sqrt(M_PI / 8) * (0.265 * b + 1.194 * b * b + 5.372 * pow(b, 22));
    const int ti = 3, ui = 5, k = 100;
    const double so = (double)ti / (T - 1), co = sqrt(1 - so * so), u = (double)ui / (U - 1), phi = k * M_PI / (F - 1);
    const double st = so / eta, ct = sqrt(1 - st * st);
    double direct = 0;
    const int n = 20000;
    for (int j = 0; j < n; ++j) {
        const double h = -1 + (j + 0.5) * 2.0 / n, go = asin(h);
        const double sgt = h * co / sqrt(eta * eta - so * so), gt = asin(sgt);
        const double c = fabs(co * cos(go)), g = sqrt(eta * eta - 1 + c * c);
        const double A = (g - c) / (g + c), B = (c * (g + c) - 1) / (c * (g - c) + 1), fr = 0.5 * A * A * (1 + B * B);
        const double tr = pow(u, 2 * sqrt(1 - sgt * sgt) / ct);
        double x = phi - (2 * gt - 2 * go + M_PI);
        x = x - 2 * M_PI * floor((x + M_PI) / (2 * M_PI));
        const double e = exp(-fabs(x) / s), lg = e / (s * (1 + e) * (1 + e));
        const double trim = 1 - 2 / (1 + exp(M_PI / s));
        direct += 0.5 * (1 - fr) * (1 - fr) * tr * lg / trim * (2.0 / n);
    }
    const double baked = table[(((size_t)ti * U + ui) * F + k) * 4 + 1];
    CHECK(fabs(baked - direct) < 1e-3);
    CHECK(satf_fibre_bake(T, U, F, H, 0.5, 0.3, 1, table, &err) == HRIRDB_EINVAL);
    CHECK(satf_fibre_bake(T, U, F, H, NAN, 0.3, 1, table, &err) == HRIRDB_EINVAL);
    CHECK(satf_fibre_bake(1, U, F, H, 1.5, 0.3, 1, table, &err) == HRIRDB_EINVAL);
    CHECK(satf_fibre_bake(T, U, F, H, 1.5, 0.3, 1, NULL, &err) == HRIRDB_EINVAL);
    /* the hard cases: IOR 1, radial roughness 0.001 and 1, every value finite and >= 0 */
    const double cases[3][2] = {{1.0, 0.3}, {3.0, 0.001}, {1.55, 1.0}};
    for (int c = 0; c < 3; ++c) {
        CHECK(satf_fibre_bake(T, U, F, H, cases[c][0], cases[c][1], 2, table, &err) == HRIRDB_OK);
        int finite = 1;
        for (size_t q = 0; q < (size_t)T * U * F * 4; ++q)
            finite &= isfinite(table[q]) && table[q] >= 0;
        CHECK(finite);
    }
    free(table);
}

static void test_global_shadow(void)
{
    current = "global_shadow";
    hrirdb_error err;
    satf_global_shadow_grid g = {.origin = {0, 0, 0}, .basis = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}},
                                 .half = 0.0, .h = 1.0, .volume = 1.0, .cells = 4};
    /* one unit mass in cell (1, 1, 2): a point half-way between the cells below it has depth 1, itself 0 */
    double pts[6] = {1, 1, 2, 1, 1, 0.5}, mass[2] = {1, 0}, depth[2];
    CHECK(satf_global_shadow_depth(&g, pts, mass, 2, 1, depth, &err) == HRIRDB_OK);
    CHECK(depth[0] == 0.0 && depth[1] == 1.0);
    enum { M = 5000 };
    double *many = malloc(sizeof(double) * 3 * M), *w = malloc(sizeof(double) * M);
    double *one = malloc(sizeof(double) * M), *three = malloc(sizeof(double) * M);
    CHECK(many && w && one && three);
    if (many && w && one && three) {
        uint64_t r = 7;
        for (int i = 0; i < 3 * M; ++i)
            r = r * 6364136223846793005ull + 1442695040888963407ull, many[i] = (double)(r >> 11) / 9007199254740992.0 * 5 - 1;
        for (int i = 0; i < M; ++i)
            w[i] = 0.5 + many[3 * i] * 0.1;
        g.cells = 6, g.half = 0.5, g.h = 0.9, g.volume = 0.729;
        CHECK(satf_global_shadow_depth(&g, many, w, M, 1, one, &err) == HRIRDB_OK);
        CHECK(satf_global_shadow_depth(&g, many, w, M, 3, three, &err) == HRIRDB_OK);
        CHECK(memcmp(one, three, sizeof(double) * M) == 0); /* any thread count, the same depths */
        int ok = 1;
        for (int i = 0; i < M; ++i)
            ok &= isfinite(one[i]) && one[i] >= 0.0;
        CHECK(ok);
    }
    free(many), free(w), free(one), free(three);
    pts[4] = NAN;
    CHECK(satf_global_shadow_depth(&g, pts, mass, 2, 1, depth, &err) == HRIRDB_EINVAL && strstr(err.message, "point 1"));
    pts[4] = 1.0;
    g.cells = 1;
    CHECK(satf_global_shadow_depth(&g, pts, mass, 2, 1, depth, &err) == HRIRDB_EINVAL && strstr(err.message, "cells"));
    g.cells = 4, g.volume = 0.0;
    CHECK(satf_global_shadow_depth(&g, pts, mass, 2, 1, depth, &err) == HRIRDB_EINVAL && strstr(err.message, "volume"));
    g.volume = 1e-300, mass[0] = 1e300;
    CHECK(satf_global_shadow_depth(&g, pts, mass, 2, 1, depth, &err) == HRIRDB_EINVAL &&
          strstr(err.message, "overflows"));
    CHECK(satf_global_shadow_depth(NULL, pts, mass, 2, 1, depth, &err) == HRIRDB_EINVAL);
    CHECK(satf_global_shadow_depth(&g, NULL, NULL, 0, 1, NULL, &err) == HRIRDB_OK); /* no points: nothing */
}

static void test_update(void)
{
    current = "update";
    hrirdb_params p = small();
    hrirdb *db = built(&p, 2);
    CHECK(db != NULL);
    if (!db)
        return;
    enum { S = 3, L = 2, U = 2, N = S * L * U, H = (S - 1) * L * U };
    const int P = (int)p.pixels, W = U * P, HT = L * 2 * (S - 1);
    double centres[N * 3], es[N * 3], et[N * 3], sw[N * HRIRDB_KMAX], mw[H * HRIRDB_KMAX], dtau2[H];
    int32_t sid[N * HRIRDB_KMAX], mid[H * HRIRDB_KMAX]; /* the update's ids are 32-bit */
    int64_t texel[H];
    for (int n = 0; n < N; ++n) {
        const double a = 0.7 * n;
        centres[3 * n] = 0.01 * n, centres[3 * n + 1] = 0.02 * (n % 3), centres[3 * n + 2] = 0.05;
        es[3 * n] = cos(a), es[3 * n + 1] = sin(a), es[3 * n + 2] = 0;
        et[3 * n] = -sin(a), et[3 * n + 1] = cos(a), et[3 * n + 2] = 0;
        for (int k = 0; k < HRIRDB_KMAX; ++k)
            sid[HRIRDB_KMAX * n + k] = k < 2 ? (n * 7 + k) % (int)p.samples : -1, sw[HRIRDB_KMAX * n + k] = k < 2 ? 0.5 : 0;
    }
    for (int h = 0; h < H; ++h) {
        const int l = h / ((S - 1) * U), s = (h / U) % (S - 1), u = h % U;
        texel[h] = (int64_t)((l * (S - 1) + s) * 2) * W + u * P;
        dtau2[h] = 0;
        for (int k = 0; k < HRIRDB_KMAX; ++k)
            mid[HRIRDB_KMAX * h + k] = k == 0 ? h % (int)p.samples : -1, mw[HRIRDB_KMAX * h + k] = k == 0 ? 1 : 0;
    }
    satf_update u = {0};
    u.clusters = 1, u.sections = S, u.layers = L, u.sectors = U;
    u.centres = centres, u.e_s = es, u.e_t = et, u.sector_ids = sid, u.sector_w = sw;
    u.mean_ids = mid, u.mean_w = mw, u.dtau2 = dtau2, u.texel = texel;
    u.map_width = W, u.map_height = HT;
    u.camera = (satf_update_source){1, {0.3, -0.4, 0.2}};
    u.lights[0] = (satf_update_source){0, {0.2, 0.5, 0.8}};
    u.n_lights = 1, u.kappa = 0.0, u.shadow_form = SATF_SHADOW_SUM, u.k_shadow = 0.6;
    float alpha[W * HT], re[W * HT], shade[W * HT], alpha2[W * HT], re2[W * HT], shade2[W * HT];
    uint8_t uni[H];
    satf_update_maps out = {.stride = 1, .alpha = alpha, .reflectance = {re}, .shadow = shade, .uniform = uni};
    hrirdb_error err;
    u.threads = 1;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_OK);
    CHECK(out.lookups == N);
    int finite = 1, none_uniform = 1;
    for (int i = 0; i < W * HT; ++i)
        finite &= isfinite(alpha[i]) && isfinite(re[i]) && isfinite(shade[i]) && shade[i] >= 0 && shade[i] <= 1;
    for (int h = 0; h < H; ++h)
        none_uniform &= uni[h] == 0;
    CHECK(finite && none_uniform);
    /* the bottom row of HSV 0 (layer 0, section 0, sector 0) is sector (l 0, s 1, u 0)'s own record
     * (sectors C x L x S x U, the geometry's order) */
    const int n = (0 * S + 1) * U + 0;
    double d[3] = {0.3 - centres[3 * n], -0.4 - centres[3 * n + 1], 0.2 - centres[3 * n + 2]};
    const double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    const float pv = (float)atan2((d[0] * et[3 * n] + d[1] * et[3 * n + 1]) / len, (d[0] * es[3 * n] + d[1] * es[3 * n + 1]) / len);
    const float pl = (float)atan2(0.2 * et[3 * n] + 0.5 * et[3 * n + 1], 0.2 * es[3 * n] + 0.5 * es[3 * n + 1]);
    float e1[64], a1[64];
    int64_t ids_n[HRIRDB_KMAX]; /* hrirdb_blend's are 64-bit */
    for (int k = 0; k < HRIRDB_KMAX; ++k)
        ids_n[k] = sid[HRIRDB_KMAX * n + k];
    CHECK(hrirdb_blend(db, 1, ids_n, sw + HRIRDB_KMAX * n, &pv, &pl, 1, e1, a1, &err) == HRIRDB_OK);
    double worst = 0;
    for (int j = 0; j < P; ++j)
        worst = fmax(worst, fabs(alpha[texel[0] + W + j] - a1[j]));
    CHECK(worst < 1e-6);
    satf_update_maps out2 = {.stride = 1, .alpha = alpha2, .reflectance = {re2}, .shadow = shade2};
    u.threads = 3;
    CHECK(satf_update_run(db, &u, &out2, &err) == HRIRDB_OK);
    CHECK(memcmp(alpha, alpha2, sizeof alpha) == 0 && memcmp(re, re2, sizeof re) == 0 && memcmp(shade, shade2, sizeof shade) == 0);
    /* the same maps as channels of one RGBA image */
    float *rgba = calloc((size_t)W * HT * 4, sizeof(float));
    satf_update_maps out4 = {.stride = 4, .alpha = rgba, .reflectance = {rgba + 1}, .shadow = rgba + 2};
    CHECK(rgba && satf_update_run(db, &u, &out4, &err) == HRIRDB_OK);
    int same = rgba != NULL;
    for (int i = 0; same && i < W * HT; ++i)
        same = rgba[4 * i] == alpha[i] && rgba[4 * i + 1] == re[i] && rgba[4 * i + 2] == shade[i] && rgba[4 * i + 3] == 0;
    CHECK(same);
    /* written whole: R alpha, G shadow, B 1 (no world), A the light's; the padding as it was */
    for (int i = 0; rgba && i < W * HT * 4; ++i)
        rgba[i] = -1.0f;
    satf_update_maps whole = {.stride = 4, .whole_texels = 1, .alpha = rgba, .reflectance = {rgba + 3}, .shadow = rgba + 1};
    CHECK(rgba && satf_update_run(db, &u, &whole, &err) == HRIRDB_OK);
    int hsv_texels = 0;
    for (int h = 0; same && h < H; ++h)
        for (int row = 0; row < 2; ++row)
            for (int j = 0; j < P; ++j, ++hsv_texels) {
                const int64_t i = texel[h] + row * W + j;
                same = rgba[4 * i] == alpha[i] && rgba[4 * i + 1] == shade[i] && rgba[4 * i + 2] == 1.0f &&
                       rgba[4 * i + 3] == re[i];
                rgba[4 * i] = -1.0f;
            }
    for (int i = 0; same && i < W * HT; ++i)
        same = rgba[4 * i] == -1.0f; /* no texel outside the HSVs' was touched */
    CHECK(same && hsv_texels == H * 2 * P);
    whole.shadow = NULL; /* no shadow form: G written as 1 */
    u.shadow_form = SATF_SHADOW_NONE;
    CHECK(satf_update_run(db, &u, &whole, &err) == HRIRDB_OK && rgba[4 * texel[0] + 1] == 1.0f);
    u.shadow_form = SATF_SHADOW_SUM;
    whole.shadow = rgba + 2; /* another channel than G: refused, by name */
    CHECK(satf_update_run(db, &u, &whole, &err) == HRIRDB_EINVAL && strstr(err.message, "whole texels"));
    free(rgba);
    out4.stride = 5;
    CHECK(satf_update_run(db, &u, &out4, &err) == HRIRDB_EINVAL && strstr(err.message, "stride"));
    /* bad input, named */
    u.camera.at[1] = NAN;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_EINVAL && strstr(err.message, "camera"));
    u.camera.at[1] = -0.4;
    sid[HRIRDB_KMAX * 3] = (int32_t)p.samples;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_EINVAL && strstr(err.message, "sector 3"));
    sid[HRIRDB_KMAX * 3] = 0;
    texel[1] = (int64_t)W * HT;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_EINVAL && strstr(err.message, "HSV 1's texel"));
    texel[1] = P;
    u.kappa = NAN;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_EINVAL && strstr(err.message, "kappa"));
    u.kappa = 0;
    u.layers = 65;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_EINVAL && strstr(err.message, "layers"));
    u.layers = L;
    out.shadow = NULL;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_EINVAL && strstr(err.message, "shadow"));
    CHECK(satf_update_run(NULL, &u, &out, &err) == HRIRDB_ESTATE);
    out.shadow = shade;
    double lit[N];
    for (int i = 0; i < N; ++i)
        lit[i] = 0.5;
    lit[5] = NAN;
    u.lit[0] = lit;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_EINVAL && strstr(err.message, "sector 5's share"));
    lit[5] = 0.5;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_OK);
    /* hidden sections: the last section (and only it, the one beside it hidden too) keeps its rows */
    uint8_t hidden[S] = {0, 1, 1};
    float kept[W * HT];
    for (int i = 0; i < W * HT; ++i)
        kept[i] = -1.0f;
    satf_update_maps part = {.stride = 1, .alpha = kept, .reflectance = {re2}, .shadow = shade2};
    u.hidden = hidden;
    CHECK(satf_update_run(db, &u, &part, &err) == HRIRDB_OK);
    int rows_right = 1;
    for (int h = 0; h < H; ++h) {
        const int s = (h / U) % (S - 1);
        for (int j = 0; j < P; ++j) {
            rows_right &= kept[texel[h] + j] == alpha[texel[h] + j];        /* top rows: sections 0, 1 */
            rows_right &= s == S - 2 ? kept[texel[h] + W + j] == -1.0f       /* the last section's: kept */
                                     : kept[texel[h] + W + j] == alpha[texel[h] + W + j];
        }
    }
    CHECK(rows_right);
    hidden[0] = 1; /* all hidden: nothing looked up, nothing written */
    for (int i = 0; i < W * HT; ++i)
        kept[i] = -1.0f;
    CHECK(satf_update_run(db, &u, &part, &err) == HRIRDB_OK && part.lookups == 0);
    int untouched = 1;
    for (int i = 0; i < W * HT; ++i)
        untouched &= kept[i] == -1.0f;
    CHECK(untouched);
    u.hidden = NULL;
    /* records every 2nd section (level 1: sections 0 and 2) filling every section's rows (mesh level 0):
     * section 1's rows are the lerp of theirs at its place, 0.5 */
    uint8_t level1 = 1, fine = 0;
    float lerped[W * HT];
    satf_update_maps mid_maps = {.stride = 1, .alpha = lerped, .reflectance = {re2}, .shadow = shade2};
    u.kappa = 0;
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_OK); /* every sector its own record */
    u.level = &level1, u.mesh_level = &fine;
    CHECK(satf_update_run(db, &u, &mid_maps, &err) == HRIRDB_OK && mid_maps.lookups == (uint64_t)(2 * L * U));
    int lerp_right = 1;
    for (int l = 0; l < L; ++l)
        for (int c = 0; c < U; ++c) {
            const int64_t h0 = ((int64_t)l * (S - 1) + 0) * U + c, h1 = h0 + U; /* HSVs (l, 0, c), (l, 1, c) */
            for (int j = 0; j < P; ++j) {
                const float a0 = alpha[texel[h0] + j], a2 = alpha[texel[h1] + W + j];
                lerp_right &= lerped[texel[h0] + j] == a0 && lerped[texel[h1] + W + j] == a2;
                lerp_right &= lerped[texel[h1] + j] == 0.5f * a0 + 0.5f * a2;            /* section 1's row */
                lerp_right &= lerped[texel[h0] + W + j] == lerped[texel[h1] + j];       /* at both HSVs beside it */
            }
        }
    CHECK(lerp_right);
    u.level = NULL, u.mesh_level = NULL;
    /* a standing light's azimuths made once (satf_update_azimuths): the same maps, bit for bit */
    double phi[N];
    CHECK(satf_update_azimuths(&u.lights[0], centres, es, et, N, 1, phi, &err) == HRIRDB_OK);
    CHECK(fabs(phi[n] - pl) < 1e-6);
    u.light_phi[0] = phi;
    float alpha3[W * HT], re3[W * HT], shade3[W * HT];
    satf_update_maps out3 = {.stride = 1, .alpha = alpha3, .reflectance = {re3}, .shadow = shade3};
    CHECK(satf_update_run(db, &u, &out, &err) == HRIRDB_OK && satf_update_run(db, &u, &out3, &err) == HRIRDB_OK);
    u.light_phi[0] = NULL;
    CHECK(satf_update_run(db, &u, &out2, &err) == HRIRDB_OK);
    CHECK(memcmp(alpha3, alpha2, sizeof alpha3) == 0 && memcmp(re3, re2, sizeof re3) == 0);
    u.light_phi[0] = phi; /* a kept azimuth that is not finite or not in [-π, π]: refused, naming the sector */
    phi[4] = INFINITY;
    CHECK(satf_update_run(db, &u, &out3, &err) == HRIRDB_EINVAL && strstr(err.message, "sector 4"));
    phi[4] = 4.0; /* finite, but no azimuth atan2 gives */
    CHECK(satf_update_run(db, &u, &out3, &err) == HRIRDB_EINVAL && strstr(err.message, "kept azimuth at sector 4"));
    u.light_phi[0] = NULL;
    satf_update_source bad = {0, {NAN, 0, 1}};
    CHECK(satf_update_azimuths(&bad, centres, es, et, N, 1, phi, &err) == HRIRDB_EINVAL && strstr(err.message, "source"));
    CHECK(satf_update_azimuths(&u.lights[0], NULL, es, et, N, 1, phi, &err) == HRIRDB_EINVAL);
    centres[3 * 7] = NAN; /* from a point: the direction at sector 7 is not finite */
    CHECK(satf_update_azimuths(&u.camera, centres, es, et, N, 2, phi, &err) == HRIRDB_EINVAL &&
          strstr(err.message, "sector 7"));
    centres[3 * 7] = 0.07;
    CHECK(satf_update_azimuths(&u.camera, centres, es, et, 0, 1, NULL, &err) == HRIRDB_OK);
    hrirdb_release(db);
}

static void test_hidden(void)
{
    current = "hidden";
    hrirdb_error err;
    /* a wide ring in front of a narrow one inside it: the narrow one reads the wide one's chord
       profile at its cells farthest from the line (1.5 cells of a half width of 8) */
    double rings[3 * SATF_HIDDEN_RING] = {10, 16, 22, 16, 8, 2, 14, 16, 18, 16, 2, 1, 40, 40, 44, 40, 2, 1};
    int64_t order[3] = {0, 1, 2};
    double out[3];
    CHECK(satf_hidden_depth(rings, order, 3, 64, 64, 1, out, &err) == HRIRDB_OK);
    const double rho = 1.5 / 8.0, want = 2.0 * 4.0 / 3.14159265358979324 * sqrt(1.0 - rho * rho);
    CHECK(out[0] == 0.0 && out[2] == 0.0 && fabs(out[1] - want) < 1e-12);
    int64_t flipped[3] = {1, 0, 2};
    CHECK(satf_hidden_depth(rings, flipped, 3, 64, 64, 1, out, &err) == HRIRDB_OK && out[1] == 0.0);
    /* any thread count, the same depths */
    enum { M = 2000 };
    double *many = malloc(sizeof(double) * M * SATF_HIDDEN_RING), one[M], three[M];
    uint32_t state = 12345;
    for (int i = 0; many && i < M * SATF_HIDDEN_RING; ++i) {
        state = state * 1664525u + 1013904223u;
        const double x = (state >> 8) / 16777216.0;
        many[i] = i % SATF_HIDDEN_RING == 4 ? 6 * x : (i % SATF_HIDDEN_RING == 5 ? 2 * x : 300 * x);
    }
    CHECK(many && satf_hidden_depth(many, NULL, M, 300, 260, 1, one, &err) == HRIRDB_OK);
    CHECK(many && satf_hidden_depth(many, NULL, M, 300, 260, 3, three, &err) == HRIRDB_OK);
    CHECK(many && memcmp(one, three, sizeof one) == 0);
    free(many);
    /* bad input, named */
    rings[5] = NAN;
    CHECK(satf_hidden_depth(rings, order, 3, 64, 64, 1, out, &err) == HRIRDB_EINVAL && strstr(err.message, "ring 0"));
    rings[5] = -1;
    CHECK(satf_hidden_depth(rings, order, 3, 64, 64, 1, out, &err) == HRIRDB_EINVAL && strstr(err.message, ">= 0"));
    rings[5] = 2;
    order[2] = 0;
    CHECK(satf_hidden_depth(rings, order, 3, 64, 64, 1, out, &err) == HRIRDB_EINVAL && strstr(err.message, "once"));
    order[2] = 2;
    CHECK(satf_hidden_depth(rings, order, 3, 0, 64, 1, out, &err) == HRIRDB_EINVAL && strstr(err.message, "buffer"));
    CHECK(satf_hidden_depth(rings, order, 3, 64, 5000, 1, out, &err) == HRIRDB_EINVAL);
    CHECK(satf_hidden_depth(rings, order, 3, 64, 64, -1, out, &err) == HRIRDB_EINVAL && strstr(err.message, "threads"));
    CHECK(satf_hidden_depth(NULL, NULL, 3, 64, 64, 1, out, &err) == HRIRDB_EINVAL);
    CHECK(satf_hidden_depth(NULL, NULL, 0, 64, 64, 1, NULL, &err) == HRIRDB_OK); /* no rings: nothing */
}

int main(void)
{
    test_params();
    test_threads_bit_identical();
    test_hard_sectors();
    test_tiny();
    test_lookup();
    test_progress_and_cancel();
    test_file();
    test_platform_paths();
    test_replace_held_open();
    test_frame();
    test_fibre_furnace();
    test_fibre_table();
    test_update();
    test_global_shadow();
    test_hidden();
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
