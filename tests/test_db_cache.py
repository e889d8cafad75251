"""The DB file and cache folder under what happens to files: changed or truncated
while loaded, saved by many threads and processes at once, interrupted saves,
FIFOs, and folders that cannot be written."""

import multiprocessing
import os
import signal
import stat
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from hrir import db, db_cache


def test_a_loaded_db_does_not_follow_its_file(small_db, small_params, tmp_path):
    """Overwritten in place (cp onto it) or truncated after loading: the loaded DB
    keeps the records and checksum it was verified with, and nothing crashes."""
    path = small_db.save(tmp_path / "x.hrirdb")
    loaded = db.load(path)
    records, checksum = loaded.records(), loaded.checksum
    other = db.build(small_params.replace(seed=7), threads=2)
    with open(path, "r+b") as f:  # the same inode written over, as cp does
        f.write(other.save(tmp_path / "other.hrirdb").read_bytes())
    tau = np.array([[0.3, 0.5, 0.5]], np.float32)
    np.testing.assert_array_equal(loaded.records(), records)
    assert loaded.checksum == checksum
    e, _ = loaded.lookup(tau, 0.3, 1.0)
    np.testing.assert_array_equal(e, small_db.lookup(tau, 0.3, 1.0)[0])
    os.truncate(path, 100)  # with a mapping, touching the records now raised SIGBUS
    assert np.isfinite(loaded.lookup(tau, 0.3, 1.0)[1]).all()
    np.testing.assert_array_equal(loaded.records(), records)


def test_a_fifo_is_refused_not_waited_on(tmp_path):
    fifo = tmp_path / "pipe.hrirdb"
    os.mkfifo(fifo)
    started = time.perf_counter()
    with pytest.raises(OSError, match="not a regular file"):
        db.load(fifo)
    assert time.perf_counter() - started < 5


def test_threads_saving_into_one_cache_never_collide(small_params, tmp_path):
    """Eight threads ask the cache for one DB at once; others save two different
    DBs to one path: no OSError, and the file is always a whole, valid DB."""
    errors, results = [], []

    def ask():
        try:
            results.append(db_cache.cached(tmp_path, small_params, threads=1).checksum)
        except Exception as exc:  # collected, asserted below
            errors.append(exc)

    workers = [threading.Thread(target=ask) for _ in range(8)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert not errors and len(set(results)) == 1
    a, b = db.build(small_params, threads=1), db.build(small_params.replace(seed=3), threads=1)
    target = tmp_path / "shared.hrirdb"

    def save(d):
        try:
            for _ in range(10):
                d.save(target)
        except Exception as exc:
            errors.append(exc)

    workers = [threading.Thread(target=save, args=(d,)) for d in (a, b, a, b)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert not errors
    assert db.load(target).checksum in (a.checksum, b.checksum)
    assert not list(tmp_path.glob("*.tmp-*"))  # every temporary renamed away
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o644  # readable by the other users of a shared cache


def _ask_cache(folder, params_dict, queue):
    from hrir import db as child_db
    from hrir import db_cache as child_cache

    queue.put(child_cache.cached(folder, child_db.DBParams(**params_dict), threads=1).checksum)


def test_processes_sharing_a_cache_folder(small_params, tmp_path):
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_ask_cache, args=(tmp_path, small_params.as_dict(), queue)) for _ in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert all(p.exitcode == 0 for p in procs)
    sums = {queue.get(timeout=5) for _ in procs}
    assert len(sums) == 1 and db.load(db_cache.cache_path(tmp_path, small_params)).checksum in sums


def test_an_interrupted_save_is_found_counted_and_cleared(small_params, tmp_path):
    """A process killed while saving leaves its temporary: Clear Cache's count and
    size include it and it is removed; a save in progress (live, fresh) is not."""
    target = str(db_cache.cache_path(tmp_path, small_params))
    code = (
        f"import sys, os; sys.path.insert(0, {os.getcwd()!r}); from hrir import db\n"
        f"d = db.build(db.DBParams(**{small_params.as_dict()!r}), threads=1)\n"
        "os.write(1, b'ready\\n')\n"
        f"while True: d.save({target!r})\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    assert proc.stdout.readline() == b"ready\n"
    deadline = time.time() + 30
    final = db_cache.cache_path(tmp_path, small_params)
    while not (final.exists() and list(tmp_path.glob("*.tmp-*"))) and time.time() < deadline:
        pass  # killed mid-save, once one save has landed
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = sorted(tmp_path.glob("*.tmp-*"))
    # a kill between the temporary's creation and its rename leaves one; make one if the kill missed
    if not left:
        left = [tmp_path / f"{db_cache.cache_path(tmp_path, small_params).name}.tmp-{proc.pid}-abc123"]
        left[0].write_bytes(b"x" * 1000)
    live = tmp_path / f"{db_cache.cache_path(tmp_path, small_params).name}.tmp-{os.getpid()}-live00"
    live.write_bytes(b"y" * 10)
    assert db_cache.stale_temporaries(tmp_path) == []  # too fresh: it could still be renamed
    old = time.time() - 2 * db_cache.STALE_SECONDS[0]
    for f in [*left, live]:
        os.utime(f, (old, old))
    assert db_cache.stale_temporaries(tmp_path) == left  # this process is alive: its file is kept
    use = db_cache.cache_usage(tmp_path)
    assert use["stale"] == len(left) and use["stale_bytes"] == sum(f.stat().st_size for f in left)
    assert use["databases"] == 1 and use["bytes"] > use["stale_bytes"]
    gone = db_cache.clear_cache(tmp_path)
    assert gone["stale"] == len(left) and gone["databases"] == 1
    assert sorted(tmp_path.iterdir()) == [live]
    ancient = time.time() - 2 * db_cache.STALE_SECONDS[1]
    os.utime(live, (ancient, ancient))  # untouched for hours: another machine's, long dead
    assert db_cache.stale_temporaries(tmp_path) == [live]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_cache_names_the_folder_and_the_cause(small_params, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(db_cache.CacheError, match=r"cannot write the HRIR-DB cache in .*ro: Permission denied"):
            db_cache.cached(folder, small_params, threads=1)
    finally:
        folder.chmod(0o700)


def test_an_unwritable_cache_names_the_folder_and_the_cause(small_params, tmp_path):
    """A cache 'folder' that is a file (works as root too, unlike permissions)."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_bytes(b"")
    with pytest.raises(db_cache.CacheError, match=r"cannot write the HRIR-DB cache in .*not-a-folder") as info:
        db_cache.cached(blocker / "cache", small_params, threads=1)
    assert isinstance(info.value, OSError)
