/**:
  ros__parameters:
    scenario: paper
    name: paper
    description: 'Section VI of the paper: 2D advection-diffusion on the unit square with Dirichlet conditions
      all round, one interior mobile Dirac sensor, observer gain 63, m_max = 5, m_thresh = 0.5 m_max,
      eps = 0.2 m_max, over [0, 10] s.'
    parameters:
      source_amplitude: 49.87738977285747
      source_x: 0.8744756152020707
      source_y: 0.21367192715691374
      source_width: 0.23250862287463403
      source_decay: 0.5089230270172256
    domain:
      lx: 1.0
      ly: 1.0
    mesh:
      nx: 21
      ny: 21
      quadrature: 4
      stabilization: none
    pde:
      diffusion_x: 0.01*(1 + 0.3*sin(2*pi*x)*(sin(x**3)**3 + sin((lx - x)**3)**3))
      diffusion_y: 0.5*0.01*(1 + 0.3*sin(2*pi*y)*(sin(y**3)**3 + sin((ly - y)**3)**3))
      advection_x: 5.0
      advection_y: -6.0
      reaction: 0.01*((pi/lx)**2 + (pi/ly)**2)
      source_b: source_amplitude*exp(-((x - source_x)**2 + (y - source_y)**2)/(2*source_width**2))
      source_f: exp(-source_decay*t)
      initial: sin(pi*x)*(2 + sin(2*pi*y))
    boundary:
      left:
        type: dirichlet
      right:
        type: dirichlet
      bottom:
        type: dirichlet
      top:
        type: dirichlet
    time:
      t_end: 10.0
      dt: 0.01
      scheme: bdf2
      seed: 0
    observer:
      kappa_interior: 63.0
      kappa_top: 63.0
      kappa_right: 63.0
      initial: 0.0
      model_source: false
      kind: luenberger
      process_noise: 1.0
      process_correlation: 0.1
      initial_variance: 1.0
    guidance:
      policy: ternary
      m_max: 5.0
      m_thresh: 2.5
      eps: 1.0
      neutral: level_set
      neutral_speed_factor: 0.2
      direction: sign
      gradient: smoothed
      mass_coupling: individual
      information: error
      averse: information
      lawnmower_spacing: 0.2
      dose: positive
    sensors:
      sensor_0:
        edge: interior
        position:
        - 0.34802582077172195
        - 0.6948454538284237
        vehicle:
          model: kinematic
          v_max: 0.29510433093940525
          time_constant: 0.2
          max_accel: 2.0
        model: dirac
        sigma: 0.02
        noise: 0.0
