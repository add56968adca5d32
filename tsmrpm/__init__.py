"""Non-rigid registration for trajectory transfer: TPS, TPS-RPM and TSM-RPM.

Tang, Liu, Chen and Tomizuka, "Robotic Manipulation of Deformable Objects by Tangent Space
Mapping and Non-Rigid Registration", IROS 2016. numpy and scipy only.
"""

from tsmrpm.rpm import Registration, RPMConfig, tps_rpm
from tsmrpm.tps import TPS, fit_tps

__all__ = ["TPS", "RPMConfig", "Registration", "fit_tps", "tps_rpm"]
