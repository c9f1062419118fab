"""fleet_env: leader-follower formations of car-like vehicles (Vilca, Adouane, Mezouar, IEEE T-ITS 2018).

Modules: :mod:`fleet_env.vehicle` (kinematics, eq. (1)), :mod:`fleet_env.world` (pymunk world),
:mod:`fleet_env.sensors` (lidar), :mod:`fleet_env.formation` (targets, SFR, leader limits).
"""

from fleet_env._version import __version__

__all__ = ["__version__"]
