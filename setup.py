"""Build step beyond pyproject.toml: compile the quarter-ellipse solver with Cython.

`controllers/ellipse_quarter.py` is plain Python that also runs uncompiled. The extension is
optional: where it cannot be built (no C compiler), the install goes on and the module runs
interpreted, with the same results at about three times the placement cost."""

from Cython.Build import cythonize
from setuptools import Extension, setup

QUARTER = Extension(
    "controllers.ellipse_quarter", ["controllers/ellipse_quarter.py"], optional=True
)

setup(ext_modules=cythonize([QUARTER], compiler_directives={"language_level": 3}))
