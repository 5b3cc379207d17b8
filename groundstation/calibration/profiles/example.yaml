# gs operator profile: example (see the profile contract for the keys)
format: gs-profile
version: 1
name: example
created: '2026-12-13T00:00:00Z'
recording: null
method: default
filter: {min_cutoff_hz: 1.0, beta: 0.02, d_cutoff_hz: 1.0, neutral_tau_s: 5.0, rest_zone: 0.15}
meta: {source: synthetic, subject: common/mild, seed: 0, frames: 5220}
dofs:
  x:
    mode: position
    features: [right.palm.x]
    weights: [0.629686968]
    mean: [112.253534879]
    std: [48.757530514]
    intercept: 4.8e-08
    ridge: 1.4171
    lag_s: 0.3
    rest: 0.0
    range: 2.0
    rate: 1.071353
    hands: [right]
    trusted: true
    warnings: []
    quality: {r2_fit: 0.9825, r2_cv: 0.9709, r2_cv_other_mode: 0.327, df: 0.9994, n: 2520.0, n_eff: 68.9631}
    ranking:
    - [right.palm.x, 0.9709]
    - [both.palm.x, 0.9206]
    - [both.palm_gap, 0.7769]
    - ['int:right.palm.x', 0.327]
    - ['int:both.palm.x', 0.3268]
  y:
    mode: position
    features: [right.palm.z]
    weights: [-0.631160452]
    mean: [21.041703325]
    std: [52.893000358]
    intercept: -1.3e-08
    ridge: 0.796894
    lag_s: 0.3
    rest: 0.0
    range: 2.0
    rate: 1.071358
    hands: [right]
    trusted: true
    warnings: []
    quality: {r2_fit: 0.9866, r2_cv: 0.9785, r2_cv_other_mode: 0.3267, df: 0.9997, n: 2520.0, n_eff: 78.8451}
    ranking:
    - [right.palm.z, 0.9785]
    - [both.palm.z, 0.9295]
    - ['int:right.palm.z', 0.3267]
    - ['int:both.palm.z', 0.3222]
    - ['int:left.middle.y', 0.1757]
  z:
    mode: position
    features: [right.palm.y, right.palm.x]
    weights: [0.479654049, -0.075632183]
    mean: [219.300511388, 112.253534879]
    std: [35.122368707, 48.757530514]
    intercept: -6.2e-08
    ridge: 0.796894
    lag_s: 0.3
    rest: 0.0
    range: 1.5
    rate: 0.803517
    hands: [right]
    trusted: true
    warnings: []
    quality: {r2_fit: 0.9868, r2_cv: 0.9657, r2_cv_other_mode: 0.4154, df: 1.9994, n: 2520.0, n_eff: 202.8322}
    ranking:
    - [right.palm.y, 0.9423]
    - [both.palm.y, 0.8638]
    - ['int:both.palm.y', 0.3243]
    - ['int:right.palm.y', 0.3178]
    - ['int:left.pinky.z', 0.1476]
  s:
    mode: position
    features: [right.middle.z, right.index.z]
    weights: [-0.204688746, -0.16898673]
    mean: [-65.998090752, -61.688703708]
    std: [6.490497271, 5.837733807]
    intercept: 1.54464284
    ridge: 4.481264
    lag_s: 0.3
    rest: 1.5
    range: 1.5
    rate: 0.803522
    hands: [right]
    trusted: true
    warnings: []
    quality: {r2_fit: 0.9736, r2_cv: 0.9615, r2_cv_other_mode: 0.3273, df: 1.9654, n: 2520.0, n_eff: 2445.7456}
    ranking:
    - [right.middle.z, 0.9156]
    - [right.grasp, 0.9115]
    - [right.index.z, 0.898]
    - [right.ring.z, 0.8921]
    - [right.pinky.z, 0.788]
