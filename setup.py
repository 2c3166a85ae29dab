from setuptools import setup

setup(
    cffi_modules=[
        "gateway/_build.py:ffibuilder",
        "gateway/_build.py:ffibuilder_f32",
        "gateway/_build.py:ffibuilder_frames",
    ]
)
