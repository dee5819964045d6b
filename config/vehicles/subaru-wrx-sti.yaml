# Subaru WRX STI (EJ257, 6-speed manual, AWD): nominal parameters; overwritten by `gearcan calibrate`.
name: subaru-wrx-sti
engine:
  j_e_kgm2: 0.25            # estimate: 2.5 l flat-four crank + single-mass flywheel
  b_e_Nms_rad: 0.02
vehicle:
  mass_kg: 1600             # estimate: ~1530 kg kerb weight plus driver
  wheel_inertia_kgm2: 4.8   # estimate: four 18-inch wheels + brakes at ~1.2 kg m^2
  tire_radius_m: 0.318      # 245/40 R18: static radius 0.327 m, dynamic ~0.97 x static
  b_w_Nms_rad: 1.0
gearbox:
  # overall crank-to-wheel ratios from the README plateaus (rpm per km/h x 3.6 x 2 pi r / 60), r = 0.318 m
  taus: [0.07292, 0.11881, 0.17448, 0.23367, 0.27377, 0.35213]
  reverse_signed: false
driveline:
  shaft_k_Nm_rad: 6000.0    # estimate: effective stiffness at the wheel (2-8 Hz shuffle, research notes)
  shaft_b_Nms_rad: 30.0
  clutch_damper_k_Nm_rad: 1500.0
clutch:
  mu_s: 0.35
  mu_d: 0.28
