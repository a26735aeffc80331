"""CasADi/IPOPT refinement of B-spline paths; imports only the nnwarmstart core."""

from .config import RefinerConfig
from .refine import STATUSES, RefineResult, Refiner

__all__ = ["Refiner", "RefinerConfig", "RefineResult", "STATUSES"]
