"""lookup: 100 K batched exact-nearest look-ups against scipy.spatial.cKDTree on
identical data (the weighted features), same answers; then full record look-ups."""

import common
import numpy as np
from scipy.spatial import cKDTree

from hrir import db

QUERIES = 100_000
RUNS = 5


def main():
    built = db.build()
    feats = built.features()
    weights = built.feature_weights()
    points = feats.astype(np.float64) * weights.astype(np.float64)
    tree = cKDTree(points)
    rng = np.random.default_rng(0)
    top = feats[:, 0].max()
    tau = np.column_stack([rng.uniform(0, top, QUERIES), rng.random(QUERIES), rng.random(QUERIES)]).astype(np.float32)
    weighted = tau.astype(np.float64) * weights.astype(np.float64)
    phi = rng.uniform(0, 2 * np.pi, (2, QUERIES)).astype(np.float32)

    ours = built.nearest(tau, threads=1)
    _, theirs = tree.query(weighted, k=1, workers=1)
    d_ours = ((weighted - points[ours]) ** 2).sum(1)
    d_theirs = ((weighted - points[theirs]) ** 2).sum(1)
    same = bool(np.all((ours == theirs) | np.isclose(d_ours, d_theirs, rtol=1e-12, atol=0)))

    times = common.interleaved(
        RUNS,
        ours=lambda: built.nearest(tau, threads=1),
        ours_all_cores=lambda: built.nearest(tau, threads=0),
        ckdtree=lambda: tree.query(weighted, k=1, workers=1),
        ckdtree_all_cores=lambda: tree.query(weighted, k=1, workers=-1),
        blend_1thread=lambda: built.lookup(tau, phi[0], phi[1], "blend", threads=1),
        blend_all_cores=lambda: built.lookup(tau, phi[0], phi[1], "blend", threads=0),
        nearest_records_all_cores=lambda: built.lookup(tau, phi[0], phi[1], "nearest", threads=0),
    )
    figures = {
        # both sides on all cores (cKDTree workers=-1, ours threads=0)
        "vs_ckdtree": times["ckdtree_all_cores"] / times["ours_all_cores"],
        "vs_ckdtree_1thread": times["ckdtree"] / times["ours"],
        "same_answers": same,
        "nearest_ms_1thread": times["ours"] * 1e3,
        "nearest_ms_all_cores": times["ours_all_cores"] * 1e3,
        "ckdtree_ms_1thread": times["ckdtree"] * 1e3,
        "ckdtree_ms_all_cores": times["ckdtree_all_cores"] * 1e3,
        "blend_lookup_ms_1thread": times["blend_1thread"] * 1e3,
        "blend_lookup_ms_all_cores": times["blend_all_cores"] * 1e3,
        "nearest_lookup_ms_all_cores": times["nearest_records_all_cores"] * 1e3,
    }
    settings = {
        "queries": QUERIES,
        "runs": RUNS,
        "samples": built.params.samples,
        "k": 1,
        "vs_ckdtree": "all cores on both sides; vs_ckdtree_1thread: one thread each",
    }
    common.write("lookup", settings, figures, {"targets": {"vs_ckdtree": ">= 2"}})
