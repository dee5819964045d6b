# gearcan config for a Subaru WRX STI (pre-global platform, 6-speed manual, AWD): the real road log in
# ../shared/data/subaru-wrx-sti/ (candump of one bus, rolling upshifts 1->6). Paths are relative to this file.
#
#   gearcan calibrate ../shared/data/subaru-wrx-sti/allgears.log --config config/subaru-wrx-sti.yaml \
#       --gears 6 -o config/vehicles/subaru-wrx-sti.yaml
#   gearcan analyze ../shared/data/subaru-wrx-sti/allgears.log --config config/subaru-wrx-sti.yaml --out out/subaru
#
# Quirks of this DBC (opendbc, MIT): no GenMsgCycleTime (every input has timeout_ms), min/max ranges that the data
# exceeds (Engine_Torque is declared [0|255] but reads 10000-13000), no scale for the torque, and neither the clutch
# switch nor the ECU's gear estimate is defined: they are user-added signals below.
bus:
  interface: socketcan        # on the car; `analyze`, `calibrate` and `replay -i ...` do not open this bus
  channel: can0
dbc: ../../shared/data/subaru-wrx-sti/subaru_preglobal_2015.dbc
user_signals:
  # ECU gear estimate: 0x141 byte 6, low nibble: 1-6 gear, 7 neutral (wrong values while the clutch is pressed)
  - {name: ECU_Gear, frame_id: 0x141, byte: 6, bit: 0, length: 4}
vehicle: vehicles/subaru-wrx-sti.yaml
signals:
  engine_speed:
    signal: Throttle.Engine_RPM         # 14 bit, 1 rpm (the 12-bit copy in 0x141 wraps above 4095 rpm)
    unit: rpm
    timeout_ms: 50                      # 0x140 every 10 ms
  wheel_speed:
    signals: {FL: Wheel_Speeds.FL, FR: Wheel_Speeds.FR, RL: Wheel_Speeds.RL, RR: Wheel_Speeds.RR}
    combine: mean                       # AWD: all four wheels are driven
    unit: kmh                           # 0.0592 km/h per bit (DBC)
    timeout_ms: 100                     # 0xD4 every 20 ms
  engine_torque:
    signal: Engine.Engine_Torque        # raw counts, no scale in the DBC
    unit: Nm
    # Estimate from vehicle dynamics (data README: 0.085-0.092 Nm per count, zero near 10160 counts), not verified;
    # `gearcan calibrate --fit-torque` could not confirm it from this short log (its fit is reported "unknown").
    scale: 0.088
    offset: -894.0
    timeout_ms: 50
    required: false
  clutch:
    # Clutch pedal switch: 0x140 byte 1, bit 7, 1 = pressed. The opendbc DBC has an unnamed 1-bit signal there
    # (Throttle.Signal2), so a user signal at that bit would overlap it: the signal map uses the DBC's bit.
    signal: Throttle.Signal2
    timeout_ms: 50
  reference_gear:
    signal: Engine.ECU_Gear
    values: {1: "1", 2: "2", 3: "3", 4: "4", 5: "5", 6: "6", 7: N, 0: N}   # raw -> location
    timeout_ms: 50
estimator:
  method: bayes-fast        # 99.9 % agreement with the ECU, no wrong gear (paper: 99.4 %, 3.3 % wrong gear)
output:
  dbc: ../dbc/gearcan_output.dbc
