"""Builds the native library for each platform Blender runs on, with one
toolchain (Zig's clang, from PyPI's `ziglang`) and the same sources and flags,
and packs each into a wheel of its own; builds the C test suite for each and
checks the binaries' format, architecture and exported entry points.

    python native/build.py wheel PLATFORM... --out wheels
    python native/build.py tests PLATFORM... --out build/platforms
    python native/build.py report --out build/platforms --json FILE

The library is a plain shared library opened by ctypes
(satf_hair_native/_hrirdb.py), so no platform's Python headers or import
library are needed. Linux builds target glibc 2.17 (manylinux2014), so the
wheel's tag is true on every distribution Blender supports.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
NAME, VERSION = "satf_hair_native", "0.2.0"
SOURCES = [HERE / "src" / f"{n}.c" for n in ("sector", "trace", "threads", "layout", "build", "index", "file", "frame")]
SOURCES += [HERE / "src" / f"{n}.c" for n in ("fibre", "update", "global_shadow", "hidden", "platform", "abi")]
# -ffp-contract=off: no a * b + c fused where the target has FMA (arm64 always does): the
# native update and frame stay bit-identical to their numpy oracles on every platform.
FLAGS = ["-std=c11", "-O3", "-fno-math-errno", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]
FLAGS += ["-fvisibility=hidden"]

# Blender's platform -> (Zig target, wheel platform tag, library name, binary format, machine)
PLATFORMS = {
    "linux-x64": ("x86_64-linux-gnu.2.17", "manylinux_2_17_x86_64", "libsatf_hrirdb.so", "ELF", "x86-64"),
    "linux-arm64": ("aarch64-linux-gnu.2.17", "manylinux_2_17_aarch64", "libsatf_hrirdb.so", "ELF", "aarch64"),
    "windows-x64": ("x86_64-windows-gnu", "win_amd64", "satf_hrirdb.dll", "PE32+", "x86-64"),
    "macos-arm64": ("aarch64-macos.11.0", "macosx_11_0_arm64", "libsatf_hrirdb.dylib", "Mach-O", "arm64"),
    "macos-x64": ("x86_64-macos.10.13", "macosx_10_13_x86_64", "libsatf_hrirdb.dylib", "Mach-O", "x86_64"),
}
# The C suite runs here for these, under an emulator: a static musl build for
# Linux (no sysroot needed), the Windows build under Wine.
TEST_TARGETS = {
    "linux-x64": ("x86_64-linux-musl", []),
    "linux-arm64": ("aarch64-linux-musl", ["qemu-aarch64-static"]),
    "windows-x64": ("x86_64-windows-gnu", ["wine64"]),
}
# where Debian's packages put them (wine64 has no link on PATH without the `wine` package)
EMULATORS = {"wine64": "/usr/lib/wine/wine64", "qemu-aarch64-static": "/usr/bin/qemu-aarch64-static"}


def zig_cc(target: str, args: list[str], cwd: Path) -> None:
    """Zig's clang for `target`; its cache goes where CI can reuse it."""
    cmd = [sys.executable, "-m", "ziglang", "cc", "-target", target, *args]
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"zig cc for {target} failed:\n{done.stdout}{done.stderr}")


def library(platform: str, out: Path) -> Path:
    """The shared library for `platform`, stripped, at out/<library name>."""
    target, _, lib, _, _ = PLATFORMS[platform]
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:  # the DLL's import library and .pdb stay behind
        args = [*FLAGS, "-DHRIRDB_SHARED", "-shared", "-s", *map(str, SOURCES), "-o", lib]
        zig_cc(target, args + ([] if "windows" in target else ["-lm"]), Path(tmp))
        shutil.copy2(Path(tmp) / lib, out / lib)
    return out / lib


def _record_line(path: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{path},sha256={digest},{len(data)}"


def wheel(platform: str, out: Path) -> Path:
    """A wheel holding the binding and `platform`'s library, tagged for it."""
    _, tag, lib, _, _ = PLATFORMS[platform]
    with tempfile.TemporaryDirectory() as tmp:
        binary = library(platform, Path(tmp)).read_bytes()
        files = {f"{NAME}/{p.name}": p.read_bytes() for p in sorted((HERE / NAME).glob("*.py"))}
        files[f"{NAME}/{lib}"] = binary
    info = f"{NAME}-{VERSION}.dist-info"
    files[f"{info}/METADATA"] = (
        f"Metadata-Version: 2.1\nName: {NAME}\nVersion: {VERSION}\nLicense: GPL-3.0-or-later\n"
        "Requires-Python: >=3.11\nRequires-Dist: numpy\n"
        "Summary: The native HRIR-DB of SATF Hair: planar ray tracing, threaded build, index, file format.\n"
    ).encode()
    files[f"{info}/WHEEL"] = (
        f"Wheel-Version: 1.0\nGenerator: satf-hair native/build.py\nRoot-Is-Purelib: false\nTag: py3-none-{tag}\n"
    ).encode()
    record = [_record_line(p, d) for p, d in files.items()] + [f"{info}/RECORD,,"]
    files[f"{info}/RECORD"] = ("\n".join(record) + "\n").encode()
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{NAME}-{VERSION}-py3-none-{tag}.whl"
    tmp_path = path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(zipfile.ZipInfo(name, (2026, 1, 1, 0, 0, 0)), data)  # reproducible
    os.replace(tmp_path, path)
    return path


def test_suite(platform: str, out: Path) -> Path:
    """native/tests/test_hrirdb.c built for `platform` (statically, where it runs under emulation)."""
    target, _ = TEST_TARGETS[platform]
    out.mkdir(parents=True, exist_ok=True)
    exe = out / f"test_hrirdb-{platform}{'.exe' if 'windows' in target else ''}"
    with tempfile.TemporaryDirectory() as tmp:
        args = [*FLAGS, "-g0", *map(str, SOURCES), str(HERE / "tests" / "test_hrirdb.c"), "-o", exe.name]
        zig_cc(target, args + ([] if "windows" in target else ["-lm", "-static"]), Path(tmp))
        shutil.copy2(Path(tmp) / exe.name, exe)
    return exe


def run_suite(platform: str, exe: Path) -> dict:
    """Run a C suite binary (under its emulator): passed, total and how long."""
    import time

    _, runner = TEST_TARGETS[platform]
    runner = [shutil.which(r) or EMULATORS.get(r, r) for r in runner]
    env = dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(exe.parent.resolve() / "wineprefix"))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        command = [*runner, str(exe.resolve())]
        done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp, timeout=900)
        seconds = time.perf_counter() - start
    last = [line for line in done.stdout.splitlines() if line.endswith(" failed")]
    try:
        words = last[-1].split()
        passed, failed = int(words[0]), int(words[2])
    except (IndexError, ValueError):
        passed, failed = 0, -1
    return {
        "runner": " ".join(runner) or "native",
        "passed": passed,
        "failed": failed,
        "total": passed + max(failed, 0),
        "exit": done.returncode,
        "seconds": round(seconds, 2),
        "output": (done.stdout + done.stderr)[-2000:] if done.returncode else "",
    }


def _parse(path: Path):
    import lief

    lief.logging.disable()
    return lief, lief.parse(str(path))


def signed(path: Path) -> bool:
    """Whether a Mach-O carries a code signature (Apple silicon loads no unsigned
    code; Zig's linker signs ad hoc)."""
    lief, b = _parse(path)
    return isinstance(b, lief.MachO.Binary) and b.has_code_signature


def describe(path: Path) -> tuple[str, str, set[str]]:
    """A shared library's format, machine and exported symbols, read by LIEF
    (ELF, PE and Mach-O alike; Mach-O's leading underscore dropped)."""
    lief, b = _parse(path)
    if isinstance(b, lief.ELF.Binary):
        fmt, machine = "ELF", {"X86_64": "x86-64", "AARCH64": "aarch64"}.get(b.header.machine_type.name, "?")
    elif isinstance(b, lief.PE.Binary):
        fmt = "PE32+" if b.optional_header.magic == lief.PE.PE_TYPE.PE32_PLUS else "PE32"
        machine = {"AMD64": "x86-64", "ARM64": "arm64"}.get(b.header.machine.name, "?")
    elif isinstance(b, lief.MachO.Binary):
        fmt, machine = "Mach-O", {"X86_64": "x86_64", "ARM64": "arm64"}.get(b.header.cpu_type.name, "?")
    else:
        return "unknown", "?", set()
    names = {f.name for f in b.exported_functions}
    if fmt == "Mach-O":
        names = {n[1:] if n.startswith("_") else n for n in names}
    return fmt, machine, names


def check(platform: str, path: Path) -> dict:
    """A built library's format, architecture and the entry points the binding needs."""
    _, _, _, fmt, machine = PLATFORMS[platform]
    found_fmt, found_machine, names = describe(path)
    needed = set(binding_entry_points())
    must_sign = platform == "macos-arm64"
    is_signed = signed(path) if fmt == "Mach-O" else None
    return {
        "platform": platform,
        "file": path.name,
        "bytes": path.stat().st_size,
        "format": found_fmt,
        "machine": found_machine,
        "signed": is_signed,
        "format_ok": found_fmt == fmt and found_machine == machine and (not must_sign or bool(is_signed)),
        "exports": len(names),
        "missing_entry_points": sorted(needed - names),
        # the API only (-fvisibility=hidden); the linker's own (leading _) aside
        "unexpected_exports": sorted(n for n in names - needed if not n.startswith(("hrirdb_", "satf_", "_"))),
    }


def binding_entry_points() -> list[str]:
    """The C functions the ctypes binding calls, read from its source (not imported:
    importing it opens this machine's library)."""
    import ast

    tree = ast.parse((HERE / NAME / "_hrirdb.py").read_text())
    names = {"hrirdb_abi_offset", "hrirdb_abi_constant"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "_SIGNATURES" for t in node.targets):
            names |= {k.value for k in node.value.keys}
    return sorted(names)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("action", choices=["wheel", "library", "tests", "report"])
    ap.add_argument("platforms", nargs="*", help=f"of {', '.join(PLATFORMS)} (default: all)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--json", type=Path, help="report: where to write the figures")
    args = ap.parse_args(argv)
    chosen = args.platforms or list(PLATFORMS)
    for p in chosen:
        if p not in PLATFORMS:
            ap.error(f"unknown platform {p!r}; known: {', '.join(PLATFORMS)}")
    if args.action == "wheel":
        for p in chosen:
            print(wheel(p, args.out))
    elif args.action == "library":
        for p in chosen:
            print(library(p, args.out / p))
    elif args.action == "tests":
        failed = 0
        for p in (p for p in chosen if p in TEST_TARGETS):
            result = run_suite(p, test_suite(p, args.out))
            print(
                f"{p}: {result['passed']} passed, {result['failed']} failed under {result['runner']} "
                f"({result['seconds']} s)"
            )
            if result["exit"] or result["failed"]:
                print(result["output"])
                failed += 1
            (args.out / f"suite-{p}.json").write_text(json.dumps(result, indent=1))
        return 1 if failed else 0
    else:
        report = {"platforms": []}
        bad = 0
        for p in chosen:
            row = check(p, library(p, args.out / p))
            suite = args.out / f"suite-{p}.json"
            if suite.is_file():
                row["suite"] = {k: v for k, v in json.loads(suite.read_text()).items() if k != "output"}
            bad += not row["format_ok"] or bool(row["missing_entry_points"])
            report["platforms"].append(row)
            print(json.dumps(row))
        if args.json:
            args.json.write_text(json.dumps(report, indent=1))
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
