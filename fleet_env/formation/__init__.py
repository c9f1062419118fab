"""The paper's formation layer (SPEC 2-4): shapes, leader trajectory, virtual targets, SFR, leader limits.

Formations are arrays of shape (N, 2) of (h_i, l_i) rows.
"""

from fleet_env.formation.design import Certificate, InfeasibleReconfiguration, certify, design
from fleet_env.formation.limits import LeaderLimits, leader_curvature_bound, leader_limits, leader_speed_bound
from fleet_env.formation.sfr import (
    PAPER_A,
    Reconfiguration,
    formation_error,
    formation_rate,
    lyapunov,
    lyapunov_rate,
    pair_coefficient,
    pair_condition,
    propagate,
    reconfiguration_matrix,
    step_all,
    time_to_reach,
    validate_matrix,
)
from fleet_env.formation.shapes import (
    PAPER_LINE,
    PAPER_TRIANGLE,
    SHAPES,
    as_formation,
    diamond,
    echelon,
    from_offsets,
    line,
    make,
    min_pair,
    pairwise_distances,
    triangle,
    wedge,
)
from fleet_env.formation.targets import Targets, batch_preview, batch_targets, target_poses, target_velocities, virtual_targets
from fleet_env.formation.trajectory import Trajectories, TrajectoryBuffer

__all__ = [
    "PAPER_A",
    "PAPER_LINE",
    "PAPER_TRIANGLE",
    "SHAPES",
    "Certificate",
    "InfeasibleReconfiguration",
    "LeaderLimits",
    "Reconfiguration",
    "Targets",
    "Trajectories",
    "TrajectoryBuffer",
    "as_formation",
    "certify",
    "design",
    "diamond",
    "echelon",
    "formation_error",
    "formation_rate",
    "from_offsets",
    "leader_curvature_bound",
    "leader_limits",
    "leader_speed_bound",
    "line",
    "lyapunov",
    "lyapunov_rate",
    "make",
    "min_pair",
    "pair_coefficient",
    "pair_condition",
    "pairwise_distances",
    "propagate",
    "reconfiguration_matrix",
    "step_all",
    "batch_preview",
    "batch_targets",
    "target_poses",
    "target_velocities",
    "time_to_reach",
    "triangle",
    "validate_matrix",
    "virtual_targets",
    "wedge",
]
