# Section 3 validation (Table 2): a sprung mass crossing a simply supported
# beam, from an undeformed beam with the mass statically on its spring.
track:
  kind: simply_supported_beam
  length: 25.0
  rail: {mass_per_length: 2303.0, youngs_modulus: 2.87e+9, second_moment: 2.9, modes: 10}
vehicle:
  kind: sprung_mass
  speed: 27.78
  sprung_mass: 5750.0
  suspension_stiffness: 1.595e+6
  suspension_damping: 0.0
  axle_offsets: [0.0]
  start_position: 0.0
solver: {dt: 1.0e-4, duration: auto, initial: zero, output_interval: 1.0e-3}
gravity: 9.81
