"""Non-rigid registration for trajectory transfer: TPS, TPS-RPM and TSM-RPM.

Tang, Liu, Chen and Tomizuka, "Robotic Manipulation of Deformable Objects by Tangent Space
Mapping and Non-Rigid Registration", IROS 2016. numpy and scipy, with numba compiling the
annealing (see RPMConfig.backend).
"""

__version__ = "0.2.0"

from tsmrpm.many import tps_rpm_many
from tsmrpm.rotations import orthogonalize
from tsmrpm.rpm import Registration, RPMConfig, tps_rpm
from tsmrpm.shape import StretchCheck, shape_distortion, shape_rms_distance, stretch_check
from tsmrpm.tps import TPS, fit_tps
from tsmrpm.transfer import TPSTransfer, tps_transfer
from tsmrpm.tsm import TSMTransfer, resample_curve, tsm_transfer, unit_tangents

__all__ = [
    "__version__",
    "TPS",
    "RPMConfig",
    "Registration",
    "StretchCheck",
    "TPSTransfer",
    "TSMTransfer",
    "fit_tps",
    "orthogonalize",
    "resample_curve",
    "shape_distortion",
    "shape_rms_distance",
    "stretch_check",
    "tps_rpm",
    "tps_rpm_many",
    "tps_transfer",
    "tsm_transfer",
    "unit_tangents",
]
