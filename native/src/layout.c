/* layout.c — where the DB image's arrays lie, its allocation and the pointers
 * into it: what building a DB (build.c) and loading one (file.c) share. */
#include "internal.h"
#include "platform.h"

#include <stdlib.h>
#include <string.h>

int hrirdb_layout_of(const hrirdb_params *p, hrirdb_layout *lay)
{
    const size_t S = p->samples;
    const size_t rec = (size_t)p->view_bins * p->light_bins * 2u * p->pixels;
    lay->features = 0;
    lay->weights = lay->features + sizeof(float) * S * 3;
    lay->sigma = lay->weights + sizeof(float) * 4;
    lay->records = lay->sigma + sizeof(float) * (S + (S & 1u));
    lay->end = lay->records + sizeof(float) * S * rec;
    return HRIRDB_OK;
}

#define LARGE_PAGES_FROM ((size_t)4 << 20) /* a DB this large asks for large pages (the default one is 31 MB) */

unsigned char *hrirdb_image_alloc(size_t size, size_t records_at, int zero, unsigned char **block)
{
    *block = NULL;
    if (size > SIZE_MAX - HRIRDB_RECORD_ALIGN)
        return NULL;
    unsigned char *b = zero ? calloc(1, size + HRIRDB_RECORD_ALIGN) : malloc(size + HRIRDB_RECORD_ALIGN);
    if (!b)
        return NULL;
    const uintptr_t at = (uintptr_t)b + records_at % HRIRDB_RECORD_ALIGN;
    const size_t shift = (HRIRDB_RECORD_ALIGN - at % HRIRDB_RECORD_ALIGN) % HRIRDB_RECORD_ALIGN;
    *block = b;
    if (size >= LARGE_PAGES_FROM)
        plat_prefer_large_pages(b, size + HRIRDB_RECORD_ALIGN); /* before its pages are first touched */
    return b + (shift & ~(size_t)7); /* the header's 8-byte fields stay aligned (records then may not be) */
}

size_t hrirdb_records_at(const void *header, size_t bytes)
{
    hrirdb_header h;
    if (!header || bytes < sizeof h)
        return 0;
    memcpy(&h, header, sizeof h);
    hrirdb_layout lay;
    if (hrirdb_params_check(&h.params, NULL) || hrirdb_layout_of(&h.params, &lay))
        return 0;
    return sizeof(hrirdb_header) + lay.records;
}

void hrirdb_bind_pointers(hrirdb *db, const hrirdb_layout *lay)
{
    unsigned char *payload = db->base + sizeof(hrirdb_header);
    db->header = (hrirdb_header *)db->base;
    db->features = (float *)(payload + lay->features);
    db->weights = (float *)(payload + lay->weights);
    db->sigma = (float *)(payload + lay->sigma);
    db->records = (float *)(payload + lay->records);
}
