"""The true robots the simulator drives. They differ from the controller's model on purpose: the
controller knows the paper's (m, I_z, R, L), the plant has the robot's own values."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class RobotParams:
    name: str
    mass: float  # kg
    inertia: float  # kg m^2 about z
    wheel_radius: float  # m
    wheel_base: float  # m, wheel separation
    speed_bandwidth: float  # 1/s: the wheel-speed loop's closed-loop bandwidth on v (sets the motor gain)
    torque_limit: float  # N m per wheel
    max_speed: float  # m/s per wheel (the configured maximum)
    max_wheel_accel: float  # m/s^2: the Create3 slews its wheel set-points at most this fast
    cmd_timeout: float  # s: no command for this long and the wheels stop
    actuator_delay: float  # s before a command reaches the wheel loop
    ticks_per_rev: float = 508.8

    @property
    def motor_gain(self) -> float:
        """Torque per m/s of wheel-speed error giving ``speed_bandwidth`` on v: beta = 2 K / (R m)."""
        return self.speed_bandwidth * self.wheel_radius * self.mass / 2.0

    def to_json(self) -> dict:
        return asdict(self)


ROBOTS = {
    "create3": RobotParams(
        name="create3",
        mass=2.3,
        inertia=0.05,
        wheel_radius=0.03575,
        wheel_base=0.233,
        speed_bandwidth=30.0,
        torque_limit=0.25,
        max_speed=0.46,
        max_wheel_accel=0.9,
        cmd_timeout=0.5,
        actuator_delay=0.02,
    ),
    # The paper's Gazebo robot: small and light.
    "bumperbot": RobotParams(
        name="bumperbot",
        mass=0.10054,
        inertia=0.003,
        wheel_radius=0.034,
        wheel_base=0.17,
        speed_bandwidth=10.0,
        torque_limit=0.05,
        max_speed=1.0,
        max_wheel_accel=2.0,
        cmd_timeout=0.5,
        actuator_delay=0.01,
    ),
}
