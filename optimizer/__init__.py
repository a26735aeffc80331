"""CasADi/IPOPT refinement of B-spline paths; imports only the nnwarmstart core."""

from .config import RefinerConfig
from .refine import REFINE_STATUSES, CompilerWarning, RefineResult, Refiner

__all__ = ["Refiner", "RefinerConfig", "RefineResult", "REFINE_STATUSES", "CompilerWarning"]
