"""Build step beyond pyproject.toml: compile the quarter-ellipse solver with Cython.

`controllers/ellipse_quarter.py` is plain Python that also runs uncompiled. Where it cannot be
compiled (no C compiler), the install goes on with a warning and the module runs as Python,
with the same results at 6-10 times the placement cost (33 against 5 µs at N = 5)."""

import os

from Cython.Build import cythonize
from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class OptionalBuildExt(build_ext):
    """build_ext that warns instead of failing: setuptools' `optional=True` does not cover a
    compiler that cannot run, at least not in editable installs."""

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # any failure leaves the Python form in place
            self.warn(f"controllers.ellipse_quarter stays uncompiled: {exc}")

    def get_outputs(self) -> list[str]:
        return [path for path in super().get_outputs() if os.path.exists(path)]


QUARTER = Extension("controllers.ellipse_quarter", ["controllers/ellipse_quarter.py"])

setup(
    ext_modules=cythonize([QUARTER], compiler_directives={"language_level": 3}),
    cmdclass={"build_ext": OptionalBuildExt},
)
