"""Seed 003's unfolding planner: corner analysis, folding patterns, the action selector, the
controller API over exported ONNX models, and closed-loop attempts in the simulated cell."""
import edgenet as _edgenet  # noqa: F401  (first: its import-order guard must run before MuJoCo's)
from .controller import Controller, OracleController, check_observation
from .corners import analyse
from .policy import Decision, FoldingPolicy

__all__ = ["Controller", "OracleController", "check_observation", "analyse", "Decision", "FoldingPolicy"]
