"""Robot, gripper and scene descriptions, plus trained weights.

This folder is a ROS-style package (``package.xml``, package name ``qd_models``) so that
Drake resolves ``package://qd_models/...`` URLs without depending on the working directory.
"""
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
PACKAGE_NAME = "qd_models"


def package_xml() -> Path:
    """Path of this folder's ``package.xml`` (give it to ``PackageMap.AddPackageXml``)."""
    return MODELS_DIR / "package.xml"


def add_to_package_map(package_map) -> None:
    """Registers ``package://qd_models`` with a Drake ``PackageMap`` (idempotent)."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(package_xml()))
