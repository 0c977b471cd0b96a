# MoveIt joint limits (SI units) of the thesis's 3R arm, as a MoveIt configuration package holds
# them: used by task_controller_ready.toml
default_velocity_scaling_factor: 0.1
default_acceleration_scaling_factor: 0.1
joint_limits:
  joint1:
    has_velocity_limits: true
    max_velocity: 3.0
    has_acceleration_limits: true
    max_acceleration: 30.0
    has_jerk_limits: true
    max_jerk: 1000.0
  joint2:
    has_velocity_limits: true
    max_velocity: 3.0
    has_acceleration_limits: true
    max_acceleration: 30.0
    has_jerk_limits: true
    max_jerk: 1000.0
  joint3:
    has_velocity_limits: true
    max_velocity: 4.0
    has_acceleration_limits: true
    max_acceleration: 40.0
    has_jerk_limits: false
    max_jerk: 0.0
