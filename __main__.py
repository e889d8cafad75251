"""`python -m satf_hair COMMAND ...` on the PyPI bpy module (or the same through
`blender -b --python-expr`, see the README):

    render SCENE.blend --frames 1-48 --output DIR/####.png
    bake-db --preset NAME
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
    b = sub.add_parser("bake-db", help="build and cache an HRIR-DB ahead of renders")
    b.add_argument("--preset", default="default")
    d = sub.add_parser("demo", help="the main job: a real groom through the whole pipeline to out/demo.png")
    d.add_argument("--output", default="out")
    args = parser.parse_args(argv)

    from pathlib import Path

    import bpy

    from . import register
    from .operators import batch

    if not hasattr(bpy.types, "SATF_OT_build_clusters"):  # not already enabled (blender -b with the extension)
        register()
    try:
        if args.command == "render":
            frames = batch.parse_frames(args.frames) if args.frames is not None else None
            batch.render(args.blend, frames, args.output)
        elif args.command == "bake-db":
            batch.bake_db(args.preset)
        else:
            from .operators import demo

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


if __name__ == "__main__":
    sys.exit(main())
