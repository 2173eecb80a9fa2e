# Default parameters of every bench node (Ioi et al., Table I, Table II case 1, Table III).
#   ros2 run caster_sim sim_node --ros-args --params-file config/defaults.yaml
#   ros2 run caster_bench treadmill_node --ros-args --params-file config/defaults.yaml
# Each node takes the parameters it declares and ignores the rest. Doubles are written with
# a decimal point: rclpy rejects an integer for a double parameter in a parameter file.
# These are also the values the nodes use without any file (caster_sim.physics.params).
/**:
  ros__parameters:
    # --- /caster_sim: the caster (physics.params.SPECS) --------------------------------
    case: 1                     # Table II preset 1..7 (eccentric_length, r_a, I_C)
    m_C: 0.709                  # mass of caster with wheel [kg], Table I
    eccentric_length: 0.020     # r_a + r_p [m], Table II case 1
    r_a: 0.00371                # swivel axis A to mass centre C [m], Table II case 1
    I_C: 0.0004495              # yaw inertia about C [kg m^2], Table II case 1
    W: 57.7                     # vertical load on the wheel [N], Table III
    K_Ay: 32400.0               # equivalent lateral fork stiffness at A [N/m], Table III
    c_A: 0.0139                 # viscous coefficient about the swivel axis [N m s/rad], Table III
    mu_R: 0.00784               # rolling friction coefficient [-], Table III
    mu_theta: 0.00128           # Coulomb friction coefficient about the swivel axis [-], Table III
    l_N: 0.015                  # friction radius of the swivel bearing, N_W = W l_N [m] (docs/model.md)
    K: 34400.0                  # cornering power [N/rad], Table III
    mu_S: 0.34                  # friction coefficient, F_Cmax = mu_S W [-], Table III
    eps_v: 0.001                # width of the regularised rolling-friction sign [m/s] (docs/model.md)
    # --- /caster_sim: output and pacing ------------------------------------------------
    imu_rate_hz: 1000           # Imu samples per simulated second [Hz]
    state_rate_hz: 100          # /caster/state messages per simulated second [Hz]
    real_time_factor: 1.0       # simulated seconds per wall-clock second
    publish_clock: true         # publish /clock (for use_sim_time in the other nodes)
    accel_noise_std: 0.0        # accelerometer noise std [m/s^2]; 0 = exact simulation
    gyro_noise_std: 0.0         # gyro noise std [rad/s]; 0 = exact simulation
    noise_seed: 0               # seed of the noise generator
    # --- /treadmill ---------------------------------------------------------------------
    speed: 0.0                  # roller speed set point [m/s]
    max_speed: 15.0             # highest accepted set point [m/s]
    acceleration: 2.0           # bounded roller acceleration [m/s^2]
    publish_rate_hz: 100.0      # rate of /treadmill/speed [Hz] (node clock)

# Parameters whose names two nodes share (`duration`) are given per node.
/pendulum:
  ros__parameters:
    peak_force: 20.0            # peak of the half-sine force pulse [N]
    duration: 0.010             # length of the pulse [s]
    direction: 1                # +1 = +y, -1 = -y
    rearm_time: 3.0             # a fire is refused this long after a hit [s]
    lead_time: 0.5              # simulated time between the fire call and the hit [s]

/shimmy_detector:
  ros__parameters:
    threshold: 1.0              # lateral amplitude below which the vibration is over [m/s^2]
    duration: 10.0              # the paper's ten seconds [s]
    window: 0.2                 # amplitude window [s]
