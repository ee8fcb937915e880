"""Closed-loop DDR simulation that writes ordinary ROS 2 logs (the toolkit's own realistic data).

The plant is the paper's reduced dynamics plus what the controller does not know (friction, floor
profiles, actuator lag, the Create3's own wheel-speed loop and limits); the sensors run at the
Create3's rates with noise; the controller in the loop is ``ddr_replay.control``'s, fed by the
project's EKF (paper preset) at 20 Hz. Deterministic for a given seed.
"""

from ddr_replay.simulation.simulator import SimulationConfig, simulate

__all__ = ["SimulationConfig", "simulate"]
