"""The paper's expert follower (:class:`fleet_env.control.expert.ExpertPolicy`), the reference policy."""

from fleet_env.control.expert import ExpertPolicy

__all__ = ["ExpertPolicy"]
