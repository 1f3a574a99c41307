# Tank file for `ident fit --model emm --tanks`: the paper's two tanks (Table 1 and Section 2.2).
name: "LOX and kerosene tanks of the example RLV of Liao et al. 2026"
sources: >-
  Lengths and diameters: the paper's Table 1 (LOX 3 m x 1.4 m, kerosene 2 m x 1.2 m). Propellant
  masses: its Section 2.2 (500 kg of LOX, about 10 %; 100 kg of kerosene, about 6 %). The tanks lie
  along the vehicle axis ("distributed axially"), so they are taken as horizontal cylinders with
  their axes along body x; their domes and the circular baffles the paper mentions are not
  modelled. Densities are not the paper's: LOX 1141 kg/m3 at its normal boiling point, kerosene
  (RP-1) 810 kg/m3; with them the fills are 9.5 % and 5.5 % of the cylinders' volumes. No
  position_x_m: the paper gives no tank positions (the example vehicle's x are derived from
  the Fsz data, so checking the data against them would be circular).
tanks:
  lox:
    geometry: horizontal_cylinder
    diameter_m: 1.4
    length_m: 3.0
    propellant_mass_kg: 500
    density_kg_m3: 1141
  kerosene:
    geometry: horizontal_cylinder
    diameter_m: 1.2
    length_m: 2.0
    propellant_mass_kg: 100
    density_kg_m3: 810
