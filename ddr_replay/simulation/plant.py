"""The simulated robot: the paper's reduced dynamics driven by the Create3's own wheel-speed loop.

Body (true parameters): ``m v' = (tau_R + tau_L) / R - m a_v``, ``I w' = (b/2)(tau_R - tau_L) / R - I a_w``
(the paper's ``M v' + C v + tau_d = B tau`` with d = 0 and the floor's disturbance as ``tau_d``).
Wheels: the robot takes a (v, omega) command, holds it, and stops when it is older than
``cmd_timeout``; after ``actuator_delay`` the command becomes wheel set-points clipped to
``max_speed``, slewed at most ``max_wheel_accel``, and tracked by a proportional torque loop
(finite bandwidth, torque limit): a constant load leaves a steady speed deficit, the disturbance a
controller without integral action cannot remove. Integrated with explicit Euler at ``dt``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from ddr_replay.simulation.floors import Floor
from ddr_replay.simulation.robots import RobotParams


@dataclass
class PlantState:
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    v: float = 0.0  # body forward speed over the ground
    omega: float = 0.0
    v_dot: float = 0.0
    omega_dot: float = 0.0
    wheel_left: float = 0.0  # wheel surface speeds (what the encoders see), m/s
    wheel_right: float = 0.0
    angle_left: float = 0.0  # wheel rotation, rad
    angle_right: float = 0.0
    travelled: float = 0.0  # m of path


class Plant:
    def __init__(self, robot: RobotParams, floor: Floor) -> None:
        self.robot = robot
        self.floor = floor
        self.s = PlantState()
        self._setpoint = [0.0, 0.0]  # left, right wheel set-points after the slew limit
        self._queue: deque[tuple[float, float, float]] = deque()  # (effective time, v, omega)
        self._command = (0.0, 0.0)
        self._command_time = -math.inf
        self.t = 0.0

    def command(self, t: float, v: float, omega: float) -> None:
        """A /cmd_vel received at ``t`` (seconds); it acts after the actuator delay."""
        self._queue.append((t + self.robot.actuator_delay, v, omega))

    def step(self, dt: float) -> None:
        r, s = self.robot, self.s
        while self._queue and self._queue[0][0] <= self.t + 1e-12:
            eff, v_c, w_c = self._queue.popleft()
            self._command, self._command_time = (v_c, w_c), eff
        v_c, w_c = self._command if self.t - self._command_time <= r.cmd_timeout else (0.0, 0.0)
        half = 0.5 * r.wheel_base
        targets = (v_c - w_c * half, v_c + w_c * half)
        torques = []
        wheels = (s.wheel_left, s.wheel_right)
        for k in range(2):
            target = max(-r.max_speed, min(r.max_speed, targets[k]))
            step_max = r.max_wheel_accel * dt
            self._setpoint[k] += max(-step_max, min(step_max, target - self._setpoint[k]))
            tau = r.motor_gain * (self._setpoint[k] - wheels[k])
            torques.append(max(-r.torque_limit, min(r.torque_limit, tau)))
        tau_l, tau_r = torques
        a_v, a_w = self.floor.disturbance(s.x, s.y, s.v, s.omega, s.travelled)
        v_dot = (tau_r + tau_l) / (r.wheel_radius * r.mass) - a_v
        w_dot = half * (tau_r - tau_l) / (r.wheel_radius * r.inertia) - a_w
        # integrate: speeds by explicit Euler, the pose by the trapezoidal rule over the step (the
        # heading at t is the integral of the yaw rates at the steps' ends, so a rate derived from
        # poses and one measured at an instant agree in time; explicit Euler on the heading would
        # put every pose half a step late against the rate)
        v_new, w_new = s.v + v_dot * dt, s.omega + w_dot * dt
        turn = 0.5 * (s.omega + w_new) * dt
        theta_mid = s.theta + 0.5 * turn
        s.x += 0.5 * (s.v + v_new) * math.cos(theta_mid) * dt
        s.y += 0.5 * (s.v + v_new) * math.sin(theta_mid) * dt
        s.theta = math.atan2(math.sin(s.theta + turn), math.cos(s.theta + turn))
        s.travelled += abs(0.5 * (s.v + v_new)) * dt
        s.v, s.omega = v_new, w_new
        s.v_dot, s.omega_dot = v_dot, w_dot
        keep = 1.0 - self.floor.slip  # the ground moves less than the wheels turn
        s.wheel_left = (s.v - s.omega * half) / keep
        s.wheel_right = (s.v + s.omega * half) / keep
        s.angle_left += s.wheel_left / r.wheel_radius * dt
        s.angle_right += s.wheel_right / r.wheel_radius * dt
        self.t += dt
