"""Floor profiles: the disturbance the controller does not model, as decelerations of the body.

``a_v`` (m/s^2, against the motion) and ``a_w`` (rad/s^2, against the turn), so that one profile
means the same for a heavy and a light robot, and a wheel slip fraction (the ground moves less than
the wheels turn). Part of each disturbance depends on the velocity only (friction: what an RBF
network of the velocity can learn), part on where the robot is (uneven resistance, bumps: what it
cannot), which is the pattern of the paper's Table I.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Floor:
    name: str
    rolling: float  # m/s^2 Coulomb-like resistance
    viscous: float  # 1/s, times v
    yaw_coulomb: float  # rad/s^2
    yaw_viscous: float  # 1/s, times omega
    uneven: float = 0.0  # m/s^2 amplitude of a spatially varying resistance
    uneven_yaw: float = 0.0  # rad/s^2 amplitude of a spatially varying turning resistance
    bump_height: float = 0.0  # m/s^2 of a bump's push
    bump_spacing: float = 0.3  # m of travel between bumps
    bump_length: float = 0.02  # m of travel a bump lasts
    slip: float = 0.0  # fraction of wheel motion lost to the ground

    def disturbance(self, x: float, y: float, v: float, omega: float, travelled: float) -> tuple[float, float]:
        a_v = self.rolling * math.tanh(v / 0.02) + self.viscous * v
        a_w = self.yaw_coulomb * math.tanh(omega / 0.05) + self.yaw_viscous * omega
        if self.uneven:
            a_v += (
                self.uneven
                * (1.0 + math.sin(2 * math.pi * x / 0.6) * math.cos(2 * math.pi * y / 0.8))
                * math.tanh(v / 0.02)
            )
        if self.uneven_yaw:
            a_w += self.uneven_yaw * math.sin(2 * math.pi * x / 0.45 + 0.7) * math.cos(2 * math.pi * y / 0.55)
        if self.bump_height and (travelled % self.bump_spacing) < self.bump_length:
            a_v += self.bump_height * math.tanh(v / 0.02)
        return a_v, a_w

    def to_json(self) -> dict:
        return asdict(self)


FLOORS = {
    "smooth": Floor("smooth", rolling=0.015, viscous=0.04, yaw_coulomb=0.02, yaw_viscous=0.04),
    "rugged": Floor(
        "rugged",
        rolling=0.02,
        viscous=0.06,
        yaw_coulomb=0.025,
        yaw_viscous=0.06,
        uneven=0.02,
        uneven_yaw=0.05,
        bump_height=0.4,
        bump_spacing=0.3,
        bump_length=0.015,
    ),
    "soft": Floor("soft", rolling=0.025, viscous=0.06, yaw_coulomb=0.02, yaw_viscous=0.05, slip=0.006),
}
