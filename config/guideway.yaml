# Guideway node parameters. The model part is the reconstructed Table 1 of Wang et al.,
# J. Sound Vib. 305 (2007) 621-640, and the moving-load case of its section 5.2.
# SI units throughout. Deflections are positive downward.
# Parameters of guideway_node. The key `/**` (any node name, any namespace) makes the file apply under
# -r __ns:=/line1 or a launch file's namespace too; pass it to guideway_node only.
/**:
  ros__parameters:
    span_length: 24.0              # m, L (bridge and rail)
    sleeper_stiffness: 6.958e6     # N/m^2, k: distributed sleeper stiffness per unit length
    bridge:
      EI: 9.0e9                    # N*m^2, E_b I_b
      mass_per_length: 2697.0      # kg/m, rho_b
      damping: 0.008               # N*s/m^2, c_b (viscous, per unit length; damping.model=viscous)
    rail:
      EI: 2.7993e10                # N*m^2, E_r I_r (implausible for a real rail, but Table 2 needs it)
      mass_per_length: 103.0       # kg/m, rho_r
      damping: 0.001               # N*s/m^2, c_r
      continuity: jointed          # jointed: a free-free rail per span | continuous: one rail over every span
    damping:
      model: viscous               # viscous: c_b, c_r above | modal: every coupled mode gets damping.ratio
      ratio: 0.02                  # 1, modal damping ratio (used only when damping.model=modal)
    model:
      formulation: corrected       # corrected | paper | bridge_only | fe
      modes: 10                    # flexible modes per deck (corrected adds the rail's 2 rigid-body modes)
      paper_rail_integrals: printed  # paper only: printed (Table 2's a_n) | exact
      fe_elements: 48              # fe only: Hermite elements per deck
    integrator:
      method: exact                # exact | wilson | newmark
      dt: 0.001                    # s
      wilson_theta: 1.4            # 1, Wilson-theta parameter (the paper's value)
    load:
      length: 12.0                 # m, L_v
      force_per_length: 22400.0    # N/m, f_m
      speed: 27.78                 # m/s, v (100 km/h)
    simulate:
      free_vibration_time: 1.0     # s, simulated after the load has left the span
    spans: 1                       # identical spans of span_length from x = 0 (a viaduct: docs/viaduct.md)
    irregularity:                  # the rail's deviation u(x) from its design line (m, downward positive), added
                                   # to the deflection under the magnets; docs/irregularity_comfort.md
      type: none                   # none (the paper's smooth rail) | harmonic | psd | file | span, or a sum: psd+span
      amplitude: 0.001             # m, harmonic: u = amplitude sin(2 pi x / wavelength)
      wavelength: 6.0              # m, harmonic
      psd:
        preset: none               # none (use A, omega_r, omega_c) | german_low
        A: 4.032e-7                # m^2*rad/m, S = A Oc^2/((O^2+Or^2)(O^2+Oc^2)) (German low disturbance)
        omega_r: 0.0206            # rad/m
        omega_c: 0.8246            # rad/m
      wavelength_min: 1.0          # m, psd: shortest wavelength sampled
      wavelength_max: 100.0        # m, psd: longest wavelength sampled
      length: 2000.0               # m, psd: period of the random profile (at least the length run over)
      seed: 0                      # psd: seed of the random phases
      file: ''                     # file: CSV x_m,u_m (a relative path: to this file's folder)
      camber: 0.0                  # m, span: camber per span (> 0 sags)
      pier_offsets: [0.0]          # m, span: offsets at the piers x = k L, cycled
      joint_step: 0.0              # m, span: step at each joint
      spans: 0                     # span: spans from x = 0 carrying the span effects (0: every span of the line)
    # ---- guideway_node only (not model keys; the model's loader accepts exactly these). Contract and policies:
    # ---- msg_schemas/README.md. "runtime": may be changed with `ros2 param set` while running.
    mode: lockstep                 # lockstep: owns /clock, steps when the loads stamped t_k arrive | realtime: steady clock
    executor: events               # events (rclpy EventsExecutor) | single (SingleThreadedExecutor)
    frame_id: guideway             # frame of the profile: x along the guideway from the start of span 1, z up
    summary_path: ''               # JSON summary written at shutdown ('' = none)
    vehicles: ['']                 # namespaces of the vehicles ('' = one, on this node's topics); e.g. [train_a, train_b]
    probes:
      positions: []                # m, runtime, x from the start of span 1 on [0, spans*L]; [] = every span's midspan
                                   # (i - 1/2) L of the configured line: [12.0] here (bridge@12.000, rail@12.000),
                                   # [12.0, 36.0, 60.0] with spans: 3 (bridge@36.000, ...)
      enabled: true                # runtime; guideway/probes once per step, built only while it has a
                                   # subscriber or is recorded (the summary's probe peaks: every step)
    profile:
      rate: 20.0                   # Hz of sim time, runtime; guideway/profile (PointCloud2) + profile_markers; 0 = off;
                                   # each built only while subscribed (the cloud also while recorded)
      points: 49                   # runtime; points per deck per span (the profile covers the whole line)
      exaggeration: 200.0          # 1, runtime; vertical scale of the drawn shapes (visualisation only)
      deck_spacing: 1.5            # m, runtime; drawn distance of the bridge line below the rail line
    clock:
      rate: 0.0                    # Hz of sim time, runtime; lockstep /clock; 0 = every step. Lower (Gazebo's
                                   # gazebo_ros_init: 10 Hz) spares each use_sim_time subscriber a callback a step
    diagnostics:
      period: 1.0                  # s (wall), runtime; /diagnostics
    lockstep:
      timeout_s: 1.0               # s (wall), runtime; waiting longer for the loads of t_k: warn, apply the policy
      timeout_policy: wait         # runtime; wait: keep waiting | hold: one step with the last loads per timeout_s
      resend_period: 0.5           # s (wall), runtime; while waiting, re-publish the request (rail_at_magnets, /clock)
      max_rejections: 20           # runtime; this many rejected answers in a row to one request end the run
                                   # with an error (exit status 1) instead of a deadlock; 0 = keep waiting
      horizon: 10                  # steps per exchange with a controller on guideway/rail_forecast (1..20): the
                                   # exact rail forecast of H steps with each request, the H steps' loads at
                                   # once (vehicle/load_plan); the same steps as H exchanges of one; 1 = one
                                   # exchange a step (rail_prediction). One vehicle, exact
    realtime:
      load_timeout_s: 0.1          # s, runtime; no loads for this long: zero load + warning
      max_lag_s: 0.5               # s, runtime; further behind schedule: skip ahead (counted) instead of catching up
      stamp_tolerance_s: 0.05      # s, runtime; loads stamped further ahead of the guideway's clock: rejected (stamp_ahead)
      forecast_horizon: 8          # steps of guideway/rail_forecast (for a controller that subscribes: lead + delay + every)
      forecast_every: 4            # steps between two forecasts (1 .. forecast_horizon); the controller reads the newest
      thread_priority: 0           # SCHED_FIFO priority (1..99) of the stepping thread (ros2_control's loop: 50); 0 = the
                                   # OS default. Needs CAP_SYS_NICE or ulimit -r >= it; refused: a warning, the default
    limits:                        # runtime; loads beyond these are rejected (counted in /diagnostics)
      max_force: 1.0e7             # N per magnet, |effort|
      max_speed: 500.0             # m/s, |velocity| (the paper's sweeps reach 1500 km/h = 417 m/s)
      max_position: 1.0e5          # m, |position|
      max_magnets: 1000            # magnets per message
    record:
      path: ''                     # MCAP rosbag2 folder ('' = no recording); in-process, log time = sim time
      writer: auto                 # auto: process in realtime, thread in lockstep; thread: the MCAP written by a thread of the node; process: by a child process (own GIL)
      topics: [vehicle/magnet_loads, guideway/rail_at_magnets, guideway/probes, guideway/profile, vehicle/gaps, vehicle/body_motion, /clock, /diagnostics]
