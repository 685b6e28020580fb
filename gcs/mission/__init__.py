"""Mission files (TOML) and scene files (.npz), and synthetic scene generators.

``load_mission(path)`` reads and checks a mission file; ``load_mission_scene(mission)``
gives its :class:`Scene`. Errors are :class:`MissionFileError` / :class:`SceneFileError`,
whose text is ``"{path}: {field}: {reason}"``.
"""

from gcs.mission.generators import (
    GENERATOR_NAMES,
    GeneratorParamError,
    blobs,
    blobs_truth_density,
    check_generator_params,
    generate_scene,
)
from gcs.mission.scene import Scene, SceneFileError, load_scene, save_scene
from gcs.mission.schema import (
    Mission,
    MissionFileError,
    SceneSpec,
    SimSpec,
    VehicleSpec,
    load_mission,
    load_mission_scene,
)

__all__ = [
    "GENERATOR_NAMES",
    "GeneratorParamError",
    "Mission",
    "MissionFileError",
    "Scene",
    "SceneFileError",
    "SceneSpec",
    "SimSpec",
    "VehicleSpec",
    "blobs",
    "blobs_truth_density",
    "check_generator_params",
    "generate_scene",
    "load_mission",
    "load_mission_scene",
    "load_scene",
    "save_scene",
]
