"""taichirod: dynamics of thin, twisted, elastic rods (Klapper 1996) on Taichi."""

import os as _os

_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")  # keep stdout clean for tools

from .errors import BlowUpError, SceneError, UserError
from .scene import Scene, load_scene, scene_from_dict
from .simulation import Ensemble, Simulation
from .sweep import sweep  # noqa: E402 - parameter sweeps on Dask (Dask is imported when a sweep runs)
from .version import __version__
from .writhe import linking_number, writhe

__all__ = ["Scene", "SceneError", "UserError", "BlowUpError", "Simulation", "Ensemble", "load_scene", "scene_from_dict",
           "writhe", "linking_number", "sweep", "__version__"]
