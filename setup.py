"""Ships the top-level configs/ and sim/ folders inside the package (as quatgimbal/_data/)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = ("configs", "sim")


class BuildPyWithData(build_py):
    """build_py, plus a copy of the shipped folders into the built package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads them from the checkout
        for name in SHIPPED:
            shutil.copytree(Path(name), Path(self.build_lib) / "quatgimbal" / "_data" / name, dirs_exist_ok=True)


setup(cmdclass={"build_py": BuildPyWithData})
