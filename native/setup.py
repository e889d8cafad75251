"""Builds the one C extension as an abi3 (CPython 3.11+) wheel for Blender 4.2 to 5.2."""

from setuptools import Extension, setup

SOURCES = [f"src/{name}.c" for name in ("sector", "trace", "threads", "build", "index", "file", "frame", "update")]

setup(
    packages=["satf_hair_native"],
    ext_modules=[
        Extension(
            "satf_hair_native._hrirdb",
            sources=["binding/_hrirdb.c", *SOURCES],
            include_dirs=["src"],
            define_macros=[("Py_LIMITED_API", "0x030B0000")],
            extra_compile_args=["-std=c11", "-O3", "-fno-math-errno", "-Wall", "-Wextra", "-Werror"],
            libraries=["m", "pthread"],
            py_limited_api=True,
        )
    ],
    options={"bdist_wheel": {"py_limited_api": "cp311"}},
)
