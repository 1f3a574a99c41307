# Vehicle configuration for `ident resultant`. THE TANK POSITIONS ARE ASSUMPTIONS, NOT THE PAPER'S.
name: "Example lifting-body RLV of Liao et al. 2026 - assumed tank positions"
assumptions: >-
  The paper does not give the tank positions. These are assumed, made consistent with Table 1
  and the description of Figure 1: the liquid-oxygen tank (3 m long) forward of the CG and the
  kerosene tank (2 m long) aft of it, in a 10 m body whose CG is taken at mid-length. The tank
  frames are taken parallel to the body frame, with their origins at the tank centres. Nothing
  computed from this file is the paper's.
length_unit: m
frame: "body: x forward, y right, z down; origin at the CG"
tanks:
  lox:
    position_m: [2.0, 0.0, 0.0]
    note: "assumed: tank centre 2.0 m forward of the CG (the tank spans 0.5-3.5 m forward)"
  kerosene:
    position_m: [-2.5, 0.0, 0.0]
    note: "assumed: tank centre 2.5 m aft of the CG (the tank spans 1.5-3.5 m aft)"
