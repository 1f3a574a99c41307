# Vehicle configuration for `ident resultant`. THE TANK POSITIONS ARE DERIVED OR ASSUMED, NOT THE PAPER'S.
name: "Example lifting-body RLV of Liao et al. 2026 - tank positions from the Fsz inertia terms"
assumptions: >-
  The paper does not give the tank positions. Their x positions are derived from the data: a tank
  of liquid mass m at x forward of the CG, rocked in pitch, feels the rigid inertial load
  Fsz = m x s^2 + ..., so x = c2/m with c2 the s^2 coefficient of the quasi-static Fsz model
  (ident fit: 1186 N s^2/rad for LOX, -142.7 for kerosene) and m the masses stated in the
  paper's text (500 kg of LOX, 100 kg of kerosene): x = +2.37 m (LOX, forward) and -1.43 m
  (kerosene, aft), which `ident resultant` recomputes and checks. The vertical and lateral
  offsets (0 m) and the tank frames (parallel to the body frame, origins at the tank centres)
  are assumed. Nothing computed from this file is the paper's.
length_unit: m
frame: "body: x forward, y right, z down; origin at the CG"
tanks:
  lox:
    position_m: [2.37, 0.0, 0.0]
    propellant_mass_kg: 500
    note: "x from the Fsz inertia term (1186 / 500 kg); y and z offsets assumed 0"
  kerosene:
    position_m: [-1.43, 0.0, 0.0]
    propellant_mass_kg: 100
    note: "x from the Fsz inertia term (-142.7 / 100 kg); y and z offsets assumed 0"
