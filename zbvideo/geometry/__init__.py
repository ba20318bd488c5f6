"""Pure geometry of the Zorin–Barr viewing transformation (numpy/scipy only, no media I/O)."""

from zbvideo.geometry.camera import Camera, CameraSpec
from zbvideo.geometry.grid import PlaneLayout, RemapGrid
from zbvideo.geometry.projection import (
    LambdaField,
    inverse_r,
    inverse_t,
    inverse_theta,
    rho_of_r,
    rho_of_theta,
)
from zbvideo.geometry.transform import Crop, Framing, ViewTransform

__all__ = [
    "Camera",
    "CameraSpec",
    "Crop",
    "Framing",
    "LambdaField",
    "PlaneLayout",
    "RemapGrid",
    "ViewTransform",
    "inverse_r",
    "inverse_t",
    "inverse_theta",
    "rho_of_r",
    "rho_of_theta",
]
