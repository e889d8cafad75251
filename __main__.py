"""`python -m satf_hair COMMAND ...` on the PyPI bpy module (or the same through
`blender -b --python-expr`, see the README):

    render SCENE.blend --frames 1-48 --output DIR/####.png [--workers N | --scheduler ADDR] [--chunk K] [--resume]
    bake-db --preset NAME
    farm-renderer SCENE.blend --output PATTERN --db PATH   (a farm worker's kept renderer: operators/jobs/farm_task.py)
    demo [--output DIR]
"""

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m satf_hair", description="SATF Hair batch commands")
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render frames of a .blend through the pipeline (the .blend is not written)")
    r.add_argument("blend")
    r.add_argument("--frames", default=None, help="1-48, 7, or 1-10,20 (default: the scene's range)")
    r.add_argument("--output", required=True, help="output path; a run of # is the frame number")
    r.add_argument("--workers", type=int, default=None, help="render on a local Dask cluster of N worker processes")
    r.add_argument("--scheduler", default=None, help="render on an existing Dask cluster (tcp://HOST:8786)")
    r.add_argument("--chunk", type=int, default=1, help="frames a farm task renders (default 1)")
    r.add_argument("--resume", action="store_true", help="farm: render only the frames missing or corrupt")
    r.add_argument("--db", default=None, help="use this HRIR-DB file and never build one (what farm tasks run)")
    b = sub.add_parser("bake-db", help="build and cache an HRIR-DB ahead of renders")
    b.add_argument("--preset", default="default")
    f = sub.add_parser("farm-renderer", help="what a farm worker keeps running: renders the frames sent on stdin")
    f.add_argument("blend")
    f.add_argument("--output", required=True, help="the job's output path (its extension chooses the format)")
    f.add_argument("--db", required=True, help="the HRIR-DB file (never built)")
    d = sub.add_parser("demo", help="the main job: a real groom through the whole pipeline to out/demo.png")
    d.add_argument("--output", default="out")
    args = parser.parse_args(argv)

    from pathlib import Path

    from .operators.jobs import farm_task

    farm_task.die_with_parent()  # a farm task's renderer goes with its worker

    import bpy

    from . import register
    from .operators.jobs import batch

    if not hasattr(bpy.types, "SATF_OT_build_clusters"):  # not already enabled (blender -b with the extension)
        register()
    try:
        if args.command == "render":
            frames = batch.parse_frames(args.frames) if args.frames is not None else None
            if args.workers is not None or args.scheduler is not None:
                return _farm(args, frames)
            if args.resume:
                raise batch.BatchError("--resume is for farm jobs: give --workers N or --scheduler ADDRESS")
            if args.db is not None:
                from .operators.adapters import cache

                cache.use_db(args.db)
            batch.render(args.blend, frames, args.output)
        elif args.command == "farm-renderer":
            from .operators.jobs import farm

            return farm.serve(args.blend, args.output, args.db)
        elif args.command == "bake-db":
            batch.bake_db(args.preset)
        else:
            from .operators.jobs import demo

            demo.run(Path(args.output))
    except batch.Interrupted as exc:
        print(f"satf_hair {args.command}: interrupted: {exc}", file=sys.stderr)
        return 128 + exc.signum  # 130 for SIGINT, 143 for SIGTERM, as shells and schedulers expect
    except batch.BatchError as exc:
        print(f"satf_hair {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # anything else is still a failure with a message, never a silent 0
        print(f"satf_hair {args.command}: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


def _farm(args, frames) -> int:
    """A farm job (operators/jobs/farm.py): 0 when every frame is whole and recorded, 1
    with the missing ones listed (or the manifest unsaved), 128 + the signal when
    it was cancelled."""
    from .operators.jobs import farm

    result = farm.run(args.blend, frames, args.output, args.workers, args.scheduler, args.chunk, args.resume)
    print(farm.summary(result))
    if result.interrupted is not None:
        return 128 + result.interrupted
    if result.missing:
        print(f"satf_hair render: {len(result.missing)} frame(s) missing: {sorted(result.missing)}", file=sys.stderr)
        return 1
    if result.unsaved:
        print(f"satf_hair render: the manifest could not be saved: {result.unsaved}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
