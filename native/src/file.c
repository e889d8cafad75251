/* file.c — the HRIR-DB file: checksum, atomic save, verified load into memory.
 * The operating system's part (open, read, replace) is platform.h's. */
#include "internal.h"
#include "platform.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* A fuzzing build (-DHRIRDB_FUZZING) does not insist on checksums, so that
 * mutated files reach the checks behind them. Never in a release build. */
#ifdef HRIRDB_FUZZING
#define FUZZING 1
#else
#define FUZZING 0
#endif

static uint64_t rotl(uint64_t x, int r) { return (x << r) | (x >> (64 - r)); }

#define P1 0x9E3779B185EBCA87ull
#define P2 0xC2B2AE3D27D4EB4Full

/* A Fletcher-style sum over 64-bit words in four lanes (a += w; b += a, so
 * order matters), then an avalanche: cheap enough to verify 32 MiB in a few
 * milliseconds. Not cryptographic: it catches corruption, not malice. The data
 * is also read as float32s for NaN or Inf, in the same pass. Incremental, so
 * that a file is hashed chunk by chunk as it is read (while in cache). */
typedef struct hash_state {
    uint64_t a[4], s[4], bad[4];
} hash_state;

static void hash_init(hash_state *st)
{
    for (int k = 0; k < 4; ++k)
        st->a[k] = (uint64_t)k + 1, st->s[k] = 0, st->bad[k] = 0;
}

/* Fold in the whole 32-byte blocks of `n` bytes; returns the bytes consumed. */
static size_t hash_blocks(hash_state *st, const unsigned char *b, size_t n)
{
    const uint64_t mask = 0x7f8000007f800000ull;
    size_t i = 0;
    for (; i + 32 <= n; i += 32)
        for (int k = 0; k < 4; ++k) {
            uint64_t w;
            memcpy(&w, b + i + 8 * k, 8);
            st->a[k] += w;
            st->s[k] += st->a[k];
            /* a half is all ones in its exponent iff that float is not finite */
            const uint64_t e = (w & mask) ^ mask;
            st->bad[k] |= ((e & 0xffffffffull) == 0) | ((e >> 32) == 0);
        }
    return i;
}

/* The hash of `total` bytes whose blocks are folded in, `tail` the last
 * total % 32 of them. */
static uint64_t hash_finish(const hash_state *st, const unsigned char *tail, size_t total,
                            int *nonfinite)
{
    uint64_t acc = (uint64_t)total * P1;
    for (int k = 0; k < 4; ++k) {
        acc = rotl(acc ^ st->a[k], 27) * P1 + P2;
        acc = rotl(acc ^ st->s[k], 31) * P2 + P1;
    }
    int any = (st->bad[0] | st->bad[1] | st->bad[2] | st->bad[3]) != 0;
    const size_t n = total % 32;
    size_t i = 0;
    for (; i + 4 <= n; i += 4) {
        uint32_t w;
        memcpy(&w, tail + i, 4);
        any |= (w & 0x7f800000u) == 0x7f800000u;
        acc = rotl(acc ^ (w * P1), 23) * P2;
    }
    for (; i < n; ++i)
        acc = rotl(acc ^ (tail[i] * P1), 11) * P2;
    acc ^= acc >> 33;
    acc *= P2;
    acc ^= acc >> 29;
    acc *= P1;
    if (nonfinite)
        *nonfinite = any;
    return acc ^ (acc >> 32);
}

uint64_t hrirdb_hash_checked(const void *data, size_t n, int *nonfinite)
{
    hash_state st;
    hash_init(&st);
    const size_t done = hash_blocks(&st, data, n);
    return hash_finish(&st, (const unsigned char *)data + done, n, nonfinite);
}

uint64_t hrirdb_hash(const void *data, size_t n) { return hrirdb_hash_checked(data, n, NULL); }

void hrirdb_release(hrirdb *db)
{
    if (!db)
        return;
    hrirdb_index_free(db);
    free(db->block);
    free(db);
}

int hrirdb_save(const hrirdb *db, const char *path, hrirdb_error *err)
{
    if (!db || !path)
        return hrirdb_fail(err, HRIRDB_EINVAL, "db or path is NULL");
    if (!db->built)
        return hrirdb_fail(err, HRIRDB_ESTATE, "the DB is not built; nothing to save");
    return plat_save(path, db->base, db->size, err);
}

static uint32_t swap32(uint32_t x)
{
    return (x >> 24) | ((x >> 8) & 0xff00u) | ((x << 8) & 0xff0000u) | (x << 24);
}

/* Check a header against the file's size; code and message on failure. */
static int check_header(const hrirdb_header *h, size_t file_size, const char *path,
                        hrirdb_error *err)
{
    int rc;
    if (memcmp(h->magic, "HRIRDB\r\n", 8) != 0)
        return hrirdb_fail(err, HRIRDB_ENOTDB, "%s is not an HRIR-DB file (bad magic)",
                           path);
    if (h->byte_order == swap32(HRIRDB_BYTE_ORDER_TAG))
        return hrirdb_fail(err, HRIRDB_EENDIAN,
                           "%s was written with the other byte order", path);
    if (h->byte_order != HRIRDB_BYTE_ORDER_TAG)
        return hrirdb_fail(err, HRIRDB_EFORMAT, "%s has a corrupt byte-order tag", path);
    if (h->version != HRIRDB_FORMAT_VERSION)
        return hrirdb_fail(err, HRIRDB_EVERSION,
                           "%s has format version %u; this build reads version %u", path,
                           h->version, HRIRDB_FORMAT_VERSION);
    if (h->header_bytes != sizeof(hrirdb_header))
        return hrirdb_fail(err, HRIRDB_EFORMAT, "%s has a header of %u bytes, not %zu",
                           path, h->header_bytes, sizeof(hrirdb_header));
    hrirdb_header copy = *h;
    copy.header_checksum = 0;
    if (hrirdb_hash(&copy, sizeof copy) != h->header_checksum && !FUZZING)
        return hrirdb_fail(err, HRIRDB_ECHECKSUM, "%s: the header checksum does not match",
                           path);
    hrirdb_error inner;
    if ((rc = hrirdb_params_check(&h->params, &inner)))
        return hrirdb_fail(err, HRIRDB_EFORMAT, "%s: bad build parameters: %s", path,
                           inner.message);
    hrirdb_layout lay;
    hrirdb_layout_of(&h->params, &lay);
    const hrirdb_params *p = &h->params;
    if (h->payload_bytes != lay.end ||
        h->record_count != (uint64_t)p->samples * p->view_bins * p->light_bins)
        return hrirdb_fail(err, HRIRDB_EFORMAT,
                           "%s: the record counts disagree with the parameters", path);
    if (file_size < sizeof(hrirdb_header) + lay.end)
        return hrirdb_fail(err, HRIRDB_ETRUNCATED,
                           "%s is truncated: %zu bytes of %zu", path, file_size,
                           sizeof(hrirdb_header) + lay.end);
    if (file_size > sizeof(hrirdb_header) + lay.end)
        return hrirdb_fail(err, HRIRDB_EFORMAT, "%s has %zu bytes after its records", path,
                           file_size - sizeof(hrirdb_header) - lay.end);
    return HRIRDB_OK;
}

/* Feature weights positive: a file that passes its checksum can still be
 * crafted, and the index divides by nothing but relies on these. */
static int weights_are_positive(const hrirdb_header *h)
{
    const unsigned char *payload = (const unsigned char *)h + sizeof *h;
    hrirdb_layout lay;
    hrirdb_layout_of(&h->params, &lay);
    float wt[3];
    memcpy(wt, payload + lay.weights, sizeof wt);
    return wt[0] > 0.0f && wt[1] > 0.0f && wt[2] > 0.0f;
}

/* The payload's hash and non-finite flag, computed while it was read. */
typedef struct payload_digest {
    uint64_t hash;
    int nonfinite;
} payload_digest;

/* Verify a whole file image (in `block`, from hrirdb_image_alloc) and wrap it
 * in a handle that owns it; on failure the block is freed here. `digest`, when
 * not NULL, is the hash of everything after the header, taken as it was read. */
static int adopt(unsigned char *base, unsigned char *block, size_t size, const payload_digest *digest,
                 const char *name, hrirdb **out, hrirdb_error *err)
{
    int rc = HRIRDB_OK;
    const hrirdb_header *h = (const hrirdb_header *)(void *)base;
    if (size < sizeof(hrirdb_header)) {
        const size_t n = size < 8 ? size : 8;
        if (n > 0 && memcmp(base, "HRIRDB\r\n", n) == 0)
            rc = hrirdb_fail(err, HRIRDB_ETRUNCATED,
                             "%s is truncated inside its header (%zu bytes)", name, size);
        else
            rc = hrirdb_fail(err, HRIRDB_ENOTDB, "%s is not an HRIR-DB file (%zu bytes)",
                             name, size);
    }
    if (!rc)
        rc = check_header(h, size, name, err);
    payload_digest d = {0, 0};
    if (!rc && digest)
        d = *digest; /* check_header made the file size header + payload_bytes */
    else if (!rc)
        d.hash = hrirdb_hash_checked(base + sizeof(hrirdb_header), h->payload_bytes,
                                     &d.nonfinite);
    const int nonfinite = d.nonfinite;
    if (!rc && d.hash != h->payload_checksum && !FUZZING)
        rc = hrirdb_fail(err, HRIRDB_ECHECKSUM,
                         "%s is corrupt: the records do not match their checksum", name);
    if (!rc && (nonfinite || !weights_are_positive(h)))
        rc = hrirdb_fail(err, HRIRDB_EFORMAT,
                         "%s holds NaN, Inf or out-of-range values", name);
    hrirdb *db = rc ? NULL : calloc(1, sizeof *db);
    if (!rc && !db)
        rc = hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for the DB handle");
    if (rc) {
        free(block);
        return rc;
    }
    db->block = block;
    db->base = base;
    db->size = size;
    db->loaded = 1;
    hrirdb_layout lay;
    hrirdb_layout_of(&h->params, &lay);
    hrirdb_bind_pointers(db, &lay);
    if (hrirdb_index_build(db)) {
        hrirdb_release(db);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for the index");
    }
    db->built = 1;
    *out = db;
    return HRIRDB_OK;
}

int hrirdb_load(const char *path, hrirdb **out, hrirdb_error *err)
{
    if (!out || !path)
        return hrirdb_fail(err, HRIRDB_EINVAL, "out or path is NULL");
    *out = NULL;
    plat_file *f = NULL;
    uint64_t file_size = 0;
    int rc = plat_open_read(path, &f, &file_size, err);
    if (rc)
        return rc;
    if (file_size > (uint64_t)PTRDIFF_MAX) {
        plat_close(f);
        return hrirdb_fail(err, HRIRDB_EFORMAT, "%s is too large to be an HRIR-DB", path);
    }
    /* Read, not mapped: a DB must stay what it was verified to be whatever later
     * happens to its file (a private mapping's page not yet copied follows writes
     * to the file, and a truncated file raises SIGBUS on access). */
    const size_t size = (size_t)file_size;
    /* the header first: where its records start places the image (hrirdb_image_alloc) */
    unsigned char header[sizeof(hrirdb_header)];
    const size_t head = size < sizeof(hrirdb_header) ? size : sizeof(hrirdb_header);
    int got = plat_read(f, header, head) == (long long)head ? 0 : -1;
    unsigned char *block;
    unsigned char *image = hrirdb_image_alloc(size, got ? 0 : hrirdb_records_at(header, head), 0, &block);
    if (!image) {
        plat_close(f);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for %s (%zu bytes)", path, size);
    }
    memcpy(image, header, head);
    /* then the rest in chunks hashed as they arrive (still in cache) */
    hash_state hs;
    hash_init(&hs);
    const size_t chunk = (size_t)1 << 20; /* a multiple of the hash's 32-byte blocks */
    for (size_t at = head; got == 0 && at < size; at += chunk) {
        const size_t n = size - at < chunk ? size - at : chunk;
        if ((got = plat_read(f, image + at, n) == (long long)n ? 0 : -1) == 0)
            hash_blocks(&hs, image + at, n); /* only the last chunk leaves a tail */
    }
    /* one byte more means the file grew while read: what was verified is not the file */
    unsigned char extra;
    const long long more = got == 0 ? plat_read(f, &extra, 1) : 0;
    char why[160];
    snprintf(why, sizeof why, "%s", plat_read_error(f));
    plat_close(f);
    if (got != 0 || more != 0) {
        free(block);
        if (got != 0)
            return hrirdb_fail(err, HRIRDB_ETRUNCATED, "%s changed size while it was read%s%s",
                               path, why[0] ? ": " : "", why);
        return hrirdb_fail(err, HRIRDB_EFORMAT, "%s grew while it was read", path);
    }
    payload_digest digest = {0, 0};
    if (size > head)
        digest.hash = hash_finish(&hs, image + size - (size - head) % 32, size - head,
                                  &digest.nonfinite);
    return adopt(image, block, size, size > head ? &digest : NULL, path, out, err);
}

int hrirdb_load_memory(const void *data, size_t size, hrirdb **out, hrirdb_error *err)
{
    if (!out || (!data && size))
        return hrirdb_fail(err, HRIRDB_EINVAL, "out or data is NULL");
    *out = NULL;
    unsigned char *block;
    unsigned char *copy = hrirdb_image_alloc(size, hrirdb_records_at(data, size), 0, &block);
    if (!copy)
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for %zu bytes", size);
    if (size)
        memcpy(copy, data, size);
    return adopt(copy, block, size, NULL, "the buffer", out, err);
}
