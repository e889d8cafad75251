"""`make bench` runs every benchmark; `make bench BENCH=NAME` runs one."""

import importlib
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

BENCHES = ("db_build", "lookup", "binding", "clusters", "online", "frame", "eevee", "scene", "study", "study_scene")
BENCHES += ("farm", "fallback", "colour", "colour_unseen")


def main(names: list[str]) -> int:
    for name in names or BENCHES:
        if name not in BENCHES:
            print(f"unknown benchmark {name!r}; known: {', '.join(BENCHES)}", file=sys.stderr)
            return 2
        print(f"== {name}", flush=True)
        importlib.import_module(f"bench_{name}").main()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
