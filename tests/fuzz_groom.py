"""atheris (libFuzzer for Python) over the groom readers: any bytes as a `.hair`
or `.tfx` file must give a Groom or a GroomError, nothing else.

    python tests/fuzz_groom.py -max_total_time=10 tests/fuzz_groom_corpus

`make test` runs it for 10 s (FUZZ_SECONDS), `make fuzz` for ten minutes;
every input that ever failed is kept in tests/fuzz_groom_corpus (regress-*)
and replayed by tests/test_groom.py."""

import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports():
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from hrir import groom

FOLDER = Path(tempfile.mkdtemp(prefix="satf-fuzz-groom-"))


def one_input(data: bytes) -> None:
    if not data:
        return
    path = FOLDER / ("x.tfx" if data[0] & 1 else "x.hair")
    path.write_bytes(data[1:])
    try:
        g = groom.load(path, skip_bad=bool(data[0] & 2))
    except groom.GroomError:
        return
    assert np.isfinite(g.points).all() and g.offsets[0] == 0 and g.offsets[-1] == len(g.points)


if __name__ == "__main__":
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()
