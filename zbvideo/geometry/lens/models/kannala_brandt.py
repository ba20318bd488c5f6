"""Kannala–Brandt fisheye, as OpenCV's ``cv2.fisheye``.

``rd = θ (1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from zbvideo.geometry.lens.base import F64, LensModel, fold_limit, register

__all__ = ["KannalaBrandt"]


@register
class KannalaBrandt(LensModel):
    """Kannala–Brandt (OpenCV fisheye, Gyroflow's ``opencv_fisheye``, ROS's ``equidistant``).

    Coefficients ``k1 k2 k3 k4``. Valid up to the first fold of the polynomial
    (where ``d rd/dθ`` reaches 0), inverted by bracketed Newton.
    """

    name = "fisheye"
    aliases = ("kb", "kannala-brandt", "kannala_brandt", "opencv_fisheye", "opencv-fisheye")
    file_names = (("opencv", "equidistant"), ("gyroflow", "opencv_fisheye"))
    param_names = ("k1", "k2", "k3", "k4")
    param_counts = (4,)

    def _find_theta_limit(self) -> float:
        return fold_limit(self.radial_slope, self.max_theta)

    def radial(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        k1, k2, k3, k4 = self.params
        t2 = th * th
        return th * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def radial_slope(self, theta: ArrayLike) -> F64:
        th = np.asarray(theta, dtype=np.float64)
        k1, k2, k3, k4 = self.params
        t2 = th * th
        return 1.0 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
