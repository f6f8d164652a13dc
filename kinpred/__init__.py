"""kinpred: kinematics-aware prediction of two-person motion in physical assistance."""

from kinpred.errors import KinpredError

__version__ = "0.1.0"
__all__ = ["KinpredError", "__version__"]
