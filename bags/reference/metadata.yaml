rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 428967303
  starting_time:
    nanoseconds_since_epoch: 1797097285855165737
  message_count: 968
  topics_with_message_count:
  - topic_metadata:
      name: /diagnostics
      type: diagnostic_msgs/msg/DiagnosticArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 121
  - topic_metadata:
      name: /sensor_0/cmd_vel
      type: geometry_msgs/msg/TwistStamped
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64
    message_count: 121
  - topic_metadata:
      name: /observer/error
      type: sensor_msgs/msg/PointCloud2
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5
    message_count: 121
  - topic_metadata:
      name: /observer/l2_error
      type: geometry_msgs/msg/Vector3Stamped
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
    message_count: 121
  - topic_metadata:
      name: /plant/field
      type: sensor_msgs/msg/PointCloud2
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5
    message_count: 121
  - topic_metadata:
      name: /sensor_0/measurement
      type: sensor_msgs/msg/PointCloud2
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5
    message_count: 121
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 121
  - topic_metadata:
      name: /sensor_0/odom
      type: nav_msgs/msg/Odometry
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
    message_count: 121
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - reference_0.mcap
  files:
  - path: reference_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797097285855165737
    duration:
      nanoseconds: 428967303
    message_count: 968
  custom_data:
    hazard_guidance.format: '1'
    hazard_guidance.scenario: "name: paper-coarse-reference\ndescription: 'Section\
      \ VI of the paper: 2D advection-diffusion on the unit square with\n  Dirichlet\
      \ conditions all round, one interior mobile Dirac sensor, observer gain\n  63,\
      \ m_max = 5, m_thresh = 0.5 m_max, eps = 0.2 m_max, over [0, 10] s.'\nparameters:\n\
      \  source_amplitude: 37.75\n  source_x: 0.78\n  source_y: 0.2371\n  source_width:\
      \ 0.2177\n  source_decay: 0.3895\ndomain:\n  lx: 1.0\n  ly: 1.0\nmesh:\n  nx:\
      \ 10\n  ny: 10\n  quadrature: 4\npde:\n  diffusion_x: 0.01*(1 + 0.3*sin(2*pi*x)*(sin(x**3)**3\
      \ + sin((lx - x)**3)**3))\n  diffusion_y: 0.5*0.01*(1 + 0.3*sin(2*pi*y)*(sin(y**3)**3\
      \ + sin((ly - y)**3)**3))\n  advection_x: 5.0\n  advection_y: -6.0\n  reaction:\
      \ 0.01*((pi/lx)**2 + (pi/ly)**2)\n  source_b: source_amplitude*exp(-((x - source_x)**2\
      \ + (y - source_y)**2)/(2*source_width**2))\n  source_f: exp(-source_decay*t)\n\
      \  initial: sin(pi*x)*(2 + sin(2*pi*y))\ntime:\n  t_end: 1.2\n  dt: 0.01\n \
      \ scheme: bdf2\nboundary:\n  left:\n    type: dirichlet\n  right:\n    type:\
      \ dirichlet\n  bottom:\n    type: dirichlet\n  top:\n    type: dirichlet\nobserver:\n\
      \  kappa_interior: 63.0\n  kappa_top: 63.0\n  kappa_right: 63.0\n  initial:\
      \ 0.0\n  model_source: false\nguidance:\n  policy: ternary\n  m_max: 5.0\n \
      \ m_thresh: 2.5\n  eps: 1.0\n  neutral: level_set\n  neutral_speed_factor: 0.2\n\
      \  direction: sign\n  gradient: element\n  mass_coupling: individual\nsensors:\n\
      \  sensor_0:\n    edge: interior\n    position:\n    - 0.3913\n    - 0.7908\n\
      \    vehicle:\n      model: kinematic\n      v_max: 0.3736\n      time_constant:\
      \ 0.2\n      max_accel: 2.0\n    model: dirac\n    sigma: 0.02\nrationale:\n\
      \  mesh.nx: '20 linear splines per direction after removing the Dirichlet nodes:\
      \ 21\n    elements, 20 x 20 = 400 states (the other reading, 20 elements, gives\
      \ 361)'\n  mesh.quadrature: 4 Gauss points per axis integrate the bilinear products\
      \ exactly\n    and alpha(x) to ~1e-8\n  pde.source_b: the paper gives no b(x,\
      \ y); without a source the field is swept out\n    within ~0.2 s, so a Gaussian\
      \ plume upstream (the flow is (-5, +6)) keeps multi-second\n    events possible\n\
      \  pde.source_f: f_d(t) decays so the exposure at a sensor falls off over seconds,\n\
      \    as the paper's event spacing implies (m reaches 2.5 by 1.24 s but 5 only\
      \ by 5.52\n    s)\n  observer.model_source: 'f_d is a disturbance (its subscript\
      \ d): the estimator does\n    not know it, so the error it leaves is what the\
      \ sensors chase; with it known the\n    error would vanish in 0.2 s'\n  parameters.source_amplitude:\
      \ fitted (tools/tune_paper.py --robust) to the paper's\n    four event times\n\
      \  parameters.source_x: fitted with the other source values; upstream of the\
      \ domain's\n    centre\n  parameters.source_y: fitted with the other source\
      \ values\n  parameters.source_width: fitted with the other source values\n \
      \ parameters.source_decay: 'fitted: decay rate of f_d(t) = exp(-source_decay\
      \ t), 1/s'\n  sensors.sensor_0.position: the paper gives no start; fitted with\
      \ the source\n  sensors.sensor_0.vehicle.v_max: the paper gives no v_max; fitted\
      \ with the source,\n    m/s per axis\n  time.dt: the paper gives no dt; 0.01\
      \ s with event times located inside the step\n    (dt/2 moves them by the amounts\
      \ the robustness table shows)\n  time.scheme: 'BDF2: L-stable (the 63-delta\
      \ injection is stiff, design.md 5) and\n    second order'\n  guidance.neutral:\
      \ 'the paper''s primary neutral motion: along the level set of the\n    error'\n\
      \  guidance.direction: 'the paper''s 2D simplification: per-axis signs of the\
      \ error\n    gradient'\n"
    hazard_guidance.policy: ternary
  ros_distro: jazzy
