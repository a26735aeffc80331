"""The closed loop above the planner: a global route, local goals, replanning, tracking, a picture that moves.

``route``       :func:`plan_route`: a 2-D shortest path on the car's clearance field over the whole map.
``controller``  the kinematic bicycle (steering angle and rate limits, forward and reverse), the speed
                profile, the tracked path (segments and cusps), the tracker.
``simulate``    :func:`drive`: route -> local goal inside the window -> ``Planner.plan`` -> track -> replan.
``animate``     ``drive.gif`` and ``route.png`` of a :class:`DriveResult`.

It uses :class:`nnwarmstart.Planner` as any user does (docs/design.md §17).
"""

from .controller import CarLimits, CarState, TrackedPath, Tracker, speed_profile, step
from .route import Route, RouteConfig, clearance_field, plan_route
from .simulate import DriveConfig, DriveResult, PlanEvent, drive, local_goal_candidates

__all__ = ["CarLimits", "CarState", "DriveConfig", "DriveResult", "PlanEvent", "Route", "RouteConfig", "TrackedPath",
           "Tracker", "clearance_field", "drive", "local_goal_candidates", "plan_route", "speed_profile", "step"]
