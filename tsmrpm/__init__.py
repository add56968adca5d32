"""Non-rigid registration for trajectory transfer: TPS, TPS-RPM and TSM-RPM.

Tang, Liu, Chen and Tomizuka, "Robotic Manipulation of Deformable Objects by Tangent Space
Mapping and Non-Rigid Registration", IROS 2016. It needs numpy, scipy and numba, which
compiles the annealing on a machine's first registration (see RPMConfig.backend).
Non-rigid Coherent Point Drift (Myronenko and Song, TPAMI 2010) is an alternative
registration with the same trajectory transfer (cpd, cpd_transfer). Tracing a rope in a
point cloud (trace_rope, polyline_distance) turns a camera's view into the ordered rope the
tangent mapping needs; knot_type names the knot a rope ties (trefoil, figure-eight, ...).
"""

__version__ = "0.7.0"

from tsmrpm.cpd import CPDConfig, CPDRegistration, CPDTransform, cpd
from tsmrpm.cpd_transfer import CPDTransfer, cpd_transfer
from tsmrpm.knot import knot_type
from tsmrpm.many import tps_rpm_many
from tsmrpm.rotations import orthogonalize
from tsmrpm.rpm import Registration, RPMConfig, tps_rpm
from tsmrpm.shape import StretchCheck, shape_distortion, shape_rms_distance, stretch_check
from tsmrpm.tps import TPS, fit_tps
from tsmrpm.trace import polyline_distance, trace_rope
from tsmrpm.transfer import TPSTransfer, tps_transfer
from tsmrpm.tsm import TSMTransfer, resample_curve, tsm_transfer, unit_tangents

__all__ = [
    "__version__",
    "TPS",
    "CPDConfig",
    "CPDRegistration",
    "CPDTransfer",
    "CPDTransform",
    "RPMConfig",
    "Registration",
    "StretchCheck",
    "TPSTransfer",
    "TSMTransfer",
    "cpd",
    "cpd_transfer",
    "fit_tps",
    "knot_type",
    "orthogonalize",
    "polyline_distance",
    "resample_curve",
    "shape_distortion",
    "shape_rms_distance",
    "stretch_check",
    "tps_rpm",
    "tps_rpm_many",
    "tps_transfer",
    "trace_rope",
    "tsm_transfer",
    "unit_tangents",
]
