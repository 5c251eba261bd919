"""Camera models of calibration.json: rays <-> pixels, vectorised, float64, no bpy, no OpenCV.

Conventions (as OpenCV and the calibration manual):

* Rays are in the OpenCV camera frame: X right, Y down, Z forward. ``project`` accepts rays of any
  non-zero length (every model is invariant to positive scaling); ``unproject`` returns unit rays.
* Pixel coordinates put the centre of pixel (0, 0) at (0, 0).
* Where a model is undefined or not invertible (behind a pinhole camera, beyond a fisheye's valid
  angle, where a radial polynomial folds back) the result row is NaN, never a wrong value.

Models, by the calibration.json ``model`` field:

* ``pinhole``: no coefficients, or ``[k1, k2, k3]`` (radial only);
* ``brown-conrady``: 4, 5, 8, 12 or 14 coefficients in OpenCV's order
  ``[k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tauX, tauY]`` and OpenCV's equations
  (rational radial, tangential, thin prism, tilted sensor), as ``cv2.projectPoints``;
* ``kannala-brandt4``: ``[k0, k1, k2, k3]``, OpenCV's fisheye model with ``theta = atan2(r, z)``
  so that lenses wider than 180 degrees work;
* ``kannala-brandt18``: the manual's full Kannala-Brandt model,
  ``[k0..k3, l1..l3, m1..m3, i1..i4, j1..j4]`` (the order SDK 1.54.0 writes and reads);
* ``omnidir``: Mei's unified model as ``cv2.omnidir``, ``[k1, k2, s, xi, p1, p2]`` where ``s`` is
  the skew in ``u = fx*x + s*y + cx``;
* ``doublesphere``: ``[xi, alpha]``, Usenko, Demmel and Cremers' Double Sphere model (2018);
* ``eucm``: ``[alpha, beta]``, Khomutenko, Garcia and Martinet's Enhanced Unified Camera Model
  (2016); both closed-form both ways (``unified.py``).

Unprojection of the polynomial models inverts the radially symmetric part with a lookup table of the inverse (nearest node
plus its exact slope), then takes Newton steps with the analytic Jacobian, and polishes only the
few points that have not converged. The invertible region is bounded by the first radius where
the radial function stops increasing (fold-back); outside it the result is NaN.
"""

from .base import MODEL_COEFFICIENT_COUNTS, ValidRegion, CameraModel
from .brown_conrady import BrownConrady, pinhole
from .kannala_brandt import KannalaBrandt4, KannalaBrandt18
from .omnidir import Omnidir
from .unified import DoubleSphere, ExtendedUnified
from .from_json import camera_model_from_json

__all__ = [
    "CameraModel",
    "BrownConrady",
    "KannalaBrandt4",
    "KannalaBrandt18",
    "Omnidir",
    "DoubleSphere",
    "ExtendedUnified",
    "ValidRegion",
    "MODEL_COEFFICIENT_COUNTS",
    "camera_model_from_json",
    "pinhole",
]
