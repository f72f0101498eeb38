"""Builds the package with the repository's CMake (../CMakeLists.txt): the target
frametree_python assembles <build>/python/frametree (the pure-Python files, the extensions
frametree.core and frametree._mirror, the generated frametree.v1 stubs), which is copied into
the wheel. Nothing is downloaded: the build uses Debian's compilers, pybind11, numpy, gRPC and
Protobuf.

Environment:
  FRAMETREE_PYTHON_BUILD_DIR  the CMake build directory (default: <repo>/build-python; kept,
                              so that a reinstall rebuilds only what changed)
  FRAMETREE_BUILD_JOBS        parallel jobs (default: 2)
  CCACHE_BASEDIR              default <repo>, so that ccache shares objects across checkouts
"""

import os
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


def build_dir():
    return os.path.abspath(os.environ.get("FRAMETREE_PYTHON_BUILD_DIR") or
                           os.path.join(REPO, "build-python"))


def run(cmd, env):
    print("+ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=env)


class CMakeBuild(build_ext):
    """Configures and builds the CMake target frametree_python, then copies the assembled
    package (extensions and generated stubs) into the build's lib directory."""

    def run(self):
        if not os.path.exists(os.path.join(REPO, "CMakeLists.txt")):
            sys.exit("setup.py: the frametree repository is not at " + REPO)
        out = build_dir()
        env = dict(os.environ)
        env.setdefault("CCACHE_BASEDIR", REPO)
        env.setdefault("CCACHE_NOHASHDIR", "1")
        generator = ["-G", "Ninja"] if shutil.which("ninja") else []
        if os.path.exists(os.path.join(out, "CMakeCache.txt")):
            generator = []  # an existing build directory keeps its generator
        # Configured every time (a few seconds): the interpreter may be another one than the
        # last install's (the extensions are built for sys.executable).
        run(["cmake", "-S", REPO, "-B", out, *generator, "-DCMAKE_BUILD_TYPE=Release",
             "-DFRAMETREE_BUILD_TESTS=OFF", "-DFRAMETREE_BUILD_PYTHON=ON",
             f"-DPython_EXECUTABLE={sys.executable}"], env)
        jobs = os.environ.get("FRAMETREE_BUILD_JOBS", "2")
        run(["cmake", "--build", out, "--target", "frametree_python", "-j", jobs], env)
        assembled = os.path.join(out, "python", "frametree")
        dest = os.path.join(os.path.abspath(self.build_lib), "frametree")
        os.makedirs(dest, exist_ok=True)
        for name in os.listdir(assembled):
            src = os.path.join(assembled, name)
            if name == "__pycache__":
                continue
            if os.path.isdir(src):
                shutil.copytree(src, os.path.join(dest, name), dirs_exist_ok=True,
                                ignore=shutil.ignore_patterns("__pycache__"))
            elif name.endswith((".so", ".py", ".typed", ".pyi")):
                shutil.copy2(src, os.path.join(dest, name))

    def get_outputs(self):
        return []


class BuildPy(build_py):
    """The pure-Python files come with the assembled package (build_ext)."""

    def run(self):
        self.run_command("build_ext")


setup(
    # frametree.v1 (generated) comes with the assembled package too.
    packages=["frametree"],
    package_dir={"": "."},
    # Placeholders: CMakeBuild builds both extensions with CMake. They make the wheel
    # platform-specific (not "any").
    ext_modules=[Extension("frametree.core", sources=[]),
                 Extension("frametree._mirror", sources=[])],
    cmdclass={"build_ext": CMakeBuild, "build_py": BuildPy},
    zip_safe=False,
)
