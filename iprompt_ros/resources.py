"""Where the package's data (config, scenes, URDF) lives: the source tree or an install's share/."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = 'iprompt_ros'


def share_dir() -> Path:
    """The directory holding ``config/`` (and, later, ``urdf/``, ``launch/``).

    Looked for, in order: ``$IPROMPT_ROS_SHARE``; the source checkout this module sits in; the
    ``share/iprompt_ros`` of the prefix this module is installed under (colcon or pip); the ament index.
    """
    override = os.environ.get('IPROMPT_ROS_SHARE')
    if override:
        return Path(override)
    here = Path(__file__).resolve().parent
    source_root = here.parent
    if (source_root / 'package.xml').is_file() and (source_root / 'config').is_dir():
        return source_root
    for parent in here.parents:
        candidate = parent / 'share' / PACKAGE
        if (candidate / 'config').is_dir():
            return candidate
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception as exc:  # noqa: BLE001 - any failure means "not found" here
        raise FileNotFoundError(
            f'cannot find the {PACKAGE} share directory (set IPROMPT_ROS_SHARE): {exc}') from exc


def config_path(*parts: str) -> Path:
    """A file under ``config/``, e.g. ``config_path('scenes', 'c_iv.yaml')``."""
    return share_dir().joinpath('config', *parts)


def scene_paths() -> list[Path]:
    """Every bundled scene file, sorted by name."""
    return sorted(config_path('scenes').glob('*.yaml'))
