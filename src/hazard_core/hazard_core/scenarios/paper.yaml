name: paper
description: >-
  Section VI of the paper: 2D advection-diffusion on the unit square with Dirichlet conditions
  all round, one interior mobile Dirac sensor, observer gain 63, m_max = 5, m_thresh = 0.5 m_max,
  eps = 0.2 m_max, over [0, 10] s.
parameters:
  source_amplitude: 49.87738977285747
  source_x: 0.8744756152020707
  source_y: 0.21367192715691374
  source_width: 0.23250862287463403
  source_decay: 0.5089230270172256
domain: {lx: 1.0, ly: 1.0}
mesh: {nx: 21, ny: 21, quadrature: 4}
pde:
  diffusion_x: "0.01*(1 + 0.3*sin(2*pi*x)*(sin(x**3)**3 + sin((lx - x)**3)**3))"
  diffusion_y: "0.5*0.01*(1 + 0.3*sin(2*pi*y)*(sin(y**3)**3 + sin((ly - y)**3)**3))"
  advection_x: 5.0
  advection_y: -6.0
  reaction: "0.01*((pi/lx)**2 + (pi/ly)**2)"
  source_b: "source_amplitude*exp(-((x - source_x)**2 + (y - source_y)**2)/(2*source_width**2))"
  source_f: "exp(-source_decay*t)"
  initial: "sin(pi*x)*(2 + sin(2*pi*y))"
boundary:
  left: {type: dirichlet}
  right: {type: dirichlet}
  bottom: {type: dirichlet}
  top: {type: dirichlet}
time: {t_end: 10.0, dt: 0.01, scheme: bdf2}
observer: {kappa_interior: 63.0, initial: 0.0, model_source: false}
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
  dose: positive
sensors:
  sensor_0:
    edge: interior
    position: [0.34802582077172195, 0.6948454538284237]
    vehicle: {model: kinematic, v_max: 0.29510433093940525}
rationale:
  mesh.nx: "20 linear splines per direction after removing the Dirichlet nodes: 21 elements, 20 x 20 = 400 states (the other reading, 20 elements, gives 361)"
  mesh.quadrature: "4 Gauss points per axis integrate the bilinear products exactly and alpha(x) to ~1e-8"
  pde.source_b: "the paper gives no b(x, y); without a source the field is swept out within ~0.2 s, so a Gaussian plume upstream (the flow is (-5, +6)) keeps multi-second events possible"
  pde.source_f: "f_d(t) decays so the exposure at a sensor falls off over seconds, as the paper's event spacing implies (m reaches 2.5 by 1.24 s but 5 only by 5.52 s)"
  observer.model_source: "f_d is a disturbance (its subscript d): the estimator does not know it, so the error it leaves is what the sensors chase; with it known the error would vanish in 0.2 s"
  parameters.source_amplitude: "fitted (tools/tune_paper.py --scheme guidance.gradient=smoothed) to the paper's four event times on the converged scheme: each time at dt/2 and dt/4 within 5 % of dt/8 (README, what the reproduction shows)"
  parameters.source_x: "fitted with the other source values; upstream of the domain's centre"
  parameters.source_y: "fitted with the other source values"
  parameters.source_width: "fitted with the other source values"
  parameters.source_decay: "fitted: decay rate of f_d(t) = exp(-source_decay t), 1/s"
  sensors.sensor_0.position: "the paper gives no start; fitted with the source"
  sensors.sensor_0.vehicle.v_max: "the paper gives no v_max; fitted with the source, m/s per axis"
  time.dt: "the paper gives no dt; 0.01 s with event times located inside the step: on this scheme every event time at dt/2 and dt/4 is within 0.4 % of its dt/8 value (study --robustness)"
  time.scheme: "BDF2: L-stable (the 63-delta injection is stiff, design.md 5) and second order"
  guidance.neutral: "the paper's primary neutral motion: along the level set of the error"
  guidance.direction: "the paper's 2D simplification: per-axis signs of the error gradient"
  guidance.dose: "a reading is a concentration, so a negative one (the Galerkin undershoot, or noise) adds nothing to the dose: the positive part of the reading is integrated; in this scenario it changes no event time and m(10 s) by 4e-7"
  guidance.gradient: "the paper does not say how grad e is taken on the mesh; the element gradient jumps across element edges and made the later event times depend on dt (the averse sensor parks on a node), the recovered continuous gradient converges in dt and keeps the Dirac sensor, the 20 splines and the sign law"
