"""CrowdNav-v0: crowd navigation seen through density maps built from imperfect detections.

Importing this package registers ``CrowdNav-v0`` with Gymnasium; ``gymnasium.make(
"crowdnav_env:CrowdNav-v0")`` imports it for you. The package does not need torch.
"""

from gymnasium.envs.registration import register, registry

from .density import MAP_SIZE_PX, SIGMA_PX, WorldGrid, rasterize_px, rasterize_px_frames
from .env import CrowdNavEnv, default_config
from .forecasters import FORECASTERS, T_OBS, T_PRED, Forecaster, resolve_forecaster
from .perception import MISS_MODES, DetectionConfig, DetectionModel
from .scenarios import DEFAULT_SCENARIO, SCENARIOS

__all__ = [
    "CrowdNavEnv", "default_config", "WorldGrid", "rasterize_px", "rasterize_px_frames", "MAP_SIZE_PX",
    "SIGMA_PX", "Forecaster", "FORECASTERS", "resolve_forecaster", "T_OBS", "T_PRED", "MISS_MODES",
    "DetectionConfig", "DetectionModel", "SCENARIOS", "DEFAULT_SCENARIO",
]

if "CrowdNav-v0" not in registry:
    register(
        id="CrowdNav-v0",
        entry_point="crowdnav_env.env:CrowdNavEnv",
        vector_entry_point="crowdnav_env.vector:make_vector_env",
        disable_env_checker=False,
    )
