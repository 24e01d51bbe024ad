"""Package list for setuptools: the library plus cli/ and pipelines/ mapped under its namespace."""

from setuptools import find_packages, setup


def _tree(root: str, prefix: str) -> list[str]:
    return [prefix] + [f"{prefix}.{name}" for name in find_packages(root)]


setup(
    packages=_tree("sgmos_tools", "sgmos_tools")
    + _tree("cli", "sgmos_tools.cli")
    + _tree("pipelines", "sgmos_tools.pipelines")
)
