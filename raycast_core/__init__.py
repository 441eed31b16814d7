"""raycast_core: a Whitted ray caster with a NumPy reference and a C++ (nanobind) core.

Nothing in this package imports bpy. See docs/core-api.md for the contract both backends follow.
"""
from .scene import (Scene, SceneBuilder, SceneError, Material, Light, VIS_ALL, VIS_CAMERA,
                    VIS_SHADOW, VIS_REFLECTION, VIS_TRANSMISSION)
from .settings import RenderSettings
from .camera import PerspectiveCamera, OrthographicCamera, PanoramicCamera, CameraError, CameraRays
from .hits import Hits, ShadeResult
from .backends import make_tracer
from .plan import EffectPlan, plan_effects
from .renderer import render, RenderResult, RenderStats, RenderError, check_resolution

__all__ = ["Scene", "SceneBuilder", "SceneError", "Material", "Light", "VIS_ALL", "VIS_CAMERA",
           "VIS_SHADOW", "VIS_REFLECTION", "VIS_TRANSMISSION", "RenderSettings",
           "PerspectiveCamera", "OrthographicCamera", "PanoramicCamera", "CameraError",
           "CameraRays", "Hits", "ShadeResult", "make_tracer", "EffectPlan", "plan_effects",
           "render", "RenderResult", "RenderStats", "RenderError", "check_resolution"]
