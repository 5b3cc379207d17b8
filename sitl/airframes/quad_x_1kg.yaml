# Default airframe of the bundled SITL: a ~1 kg, 450-class X quadrotor on a 3S LiPo.
# Every value carries its unit and where it comes from. "estimate" means a value chosen to be
# typical of this class of vehicle, derived as the source says; nothing here is a measurement.
name: quad_x_1kg
mass: {value: 1.0, unit: kg, source: "design point: 450-class frame, 2212 motors, 10 in props, 3S 4000 mAh pack"}
arm_length: {value: 0.225, unit: m, source: "450 mm motor-to-motor diagonal of a 450-class frame, halved"}
inertia_xx: {value: 0.0077, unit: kg*m^2, source: "estimate: 4 motors of 60 g at 0.159 m from the x axis plus a 0.76 kg 15x15x6 cm central box"}
inertia_yy: {value: 0.0077, unit: kg*m^2, source: "estimate: symmetric X frame, equal to inertia_xx"}
inertia_zz: {value: 0.0150, unit: kg*m^2, source: "estimate: 4 motors of 60 g at 0.225 m plus the central box"}
motor_max_thrust: {value: 6.0, unit: N, source: "estimate: static thrust of a 2212 920 KV motor with a 10x4.5 prop at 3S, about 610 gf"}
motor_time_constant: {value: 0.03, unit: s, source: "estimate: first-order spin-up time constant typical of 10 in props (20-50 ms)"}
motor_idle: {value: 0.05, unit: fraction, source: "estimate: armed idle thrust as a fraction of maximum, like PX4 PWM_MAIN_MINx idle spin"}
yaw_moment_coefficient: {value: 0.016, unit: m, source: "estimate: rotor drag torque per newton of thrust for 10 in props"}
linear_drag: {value: 0.4, unit: N*s/m, source: "estimate: gives about 24 m/s top speed at 45 deg tilt"}
rate_damping: {value: 0.002, unit: N*m*s/rad, source: "estimate: aerodynamic damping of body rates"}
rotor_radius: {value: 0.127, unit: m, source: "10 in propeller, halved"}
figure_of_merit: {value: 0.6, unit: fraction, source: "estimate: typical hover figure of merit of small propellers (0.5-0.7)"}
drive_efficiency: {value: 0.75, unit: fraction, source: "estimate: motor times ESC efficiency"}
avionics_current: {value: 0.4, unit: A, source: "estimate: flight controller, GPS and radio"}
battery_cells: {value: 3, unit: count, source: "3S LiPo"}
battery_capacity: {value: 4000, unit: mAh, source: "design point"}
battery_internal_resistance: {value: 0.03, unit: ohm, source: "estimate: pack resistance of a 3S 4000 mAh 25C LiPo"}
battery_ocv_soc: {value: [0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0], unit: fraction, source: "state-of-charge breakpoints of the cell curve below"}
battery_ocv_cell: {value: [3.27, 3.61, 3.69, 3.73, 3.77, 3.79, 3.82, 3.87, 3.92, 3.97, 4.06, 4.20], unit: V, source: "estimate: typical LiPo open-circuit cell voltage at low C-rate"}
collision_radius: {value: 0.35, unit: m, source: "arm length plus rotor radius: rotor tips"}
hard_landing_speed: {value: 3.0, unit: m/s, source: "estimate: touchdown speed above which landing gear or props are damaged"}
