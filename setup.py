"""The build step of the viewer's front end (everything else is in pyproject.toml)."""

import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

sys.path.insert(0, str(Path(__file__).resolve().parent / "tools"))


class BuildPyWithFrontend(build_py):
    """Vendor three.js (tools/vendor_frontend.py) before the package's files are copied."""

    def run(self):
        import vendor_frontend

        vendor_frontend.vendor()
        super().run()


setup(cmdclass={"build_py": BuildPyWithFrontend})
