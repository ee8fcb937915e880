"""The seed paper's controller: Kanayama outer loop, feedback linearization, adaptive RBF network.

``IntelligentController`` is the one implementation that both the open-loop re-simulation
(``resim``) and the closed-loop simulator step; ``eta = 0`` makes it exactly the FBL baseline.
"""

from ddr_replay.control.controller import ControlStep, IntelligentController
from ddr_replay.control.references import Circle, FigureEight, Line, Path2D, fit_circle, make_reference

__all__ = [
    "Circle",
    "ControlStep",
    "FigureEight",
    "IntelligentController",
    "Line",
    "Path2D",
    "fit_circle",
    "make_reference",
]
