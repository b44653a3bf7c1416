# fingergait parameters: one section per stage (same name in the CLI, dvc.yaml and the module).
# Every key is documented where its stage declares it: pipeline/settings.py for the pipeline stages,
# the Params dataclass of the sim/ stage module for the simulations; values here are the defaults.
# `fingergait run --params FILE` takes any subset of this file; dvc.yaml tracks these sections.

# The study DVC runs on, and the items its foreach stages fan out over (DVC needs them written
# out; `fingergait run` finds them itself and ignores this section):
#   subjects: every subject (validate@<subject>); grasp_subjects: those with grasp runs
#   (grasp@<subject>); items: SUBJECT_CONDITION of every rotate recording, each with its subject
#   (contact@, cpg@ and fingertip@<subject>_<condition>).
study:
  raw: raw
  demo_seed: 0
  subjects: [A, B, C, D, E, F]
  grasp_subjects: [A, B, C, D, E, F]
  items: {A_d65: A, B_d65: B, C_d65: C, D_d65: D, E_d65: E}

validate: {strict: false}

grasp:
  emg_chain: thesis
  filter_order: 4
  thesis_lowpass_hz: 30.0
  seniam_band_hz: [20.0, 450.0]
  seniam_envelope_hz: 6.0
  remove_dc: true
  contact_threshold_n: 0.2
  release_threshold_n: 0.1
  min_contact_s: 0.2
  min_release_s: 0.3
  min_touch_s: 0.01
  precontact_window_s: 0.4
  saturation_level: null
  saturation_min_samples: 3
  hold_load_fraction: 0.9
  friction_coefficient: null
  adjust: bonferroni
  figure_muscle: AbPB
  timelock_s: [-1.0, 1.5]

contact:
  topic: /fsr
  reference_channel: thumb
  channels: []
  min_cycle_s: 0.7
  max_cycle_s: 0.8
  target_period_s: 0.8
  level_fraction: 0.1
  hysteresis: 0.05
  level_window_s: 6.0
  min_touch_s: 0.08
  min_release_s: 0.08
  min_contrast: 5.0
  rules: [thumb>ring, ring>index, index>thumb]
  rule_tolerance: 0.05
  raster_window_s: 4.0
  figures: true

cpg:
  u0: 7.0
  tau_prime_ratio_range: [1.5, 20.0]
  beta_range: [0.5, 10.0]
  weight_max: 5.0
  self_inhibition: true
  period_weight: 1.0
  unsteady_penalty: 0.5
  population: 32
  generations: 80
  initial_samples: 96
  target_error: 0.02
  seed: 0
  fit_starts: 2
  check_starts: 8
  start_tolerance: 0.05
  steps_per_tau: 10
  horizon_tau: 150.0
  record_tau: 50.0
  target_period_s: 0.8
  figures: true
  figure_cycles: 3

fingertip:
  duration_s: 60.0
  control_dt_s: 0.01
  settle_s: 0.5
  object_diameter_mm: 65.0
  object_mass_kg: 1.0
  gravity_m_s2: 0.1
  friction: 1.0
  torsional_friction_m: 0.02
  finger_sweep_rad: 1.0471975511965976
  sweep_fraction: 1.0
  grip_law: eq_5_7
  drop_distance_m: 0.02
  fsr_threshold_n: 0.1
  cycle_tolerance: 0.15
  figure_window_s: [20.0, 40.0]
  filmstrip_frames: 6
  figures: true
  feedback: true
  feedback_gain: 2.0
  s_min_n: -0.3
  log_encoding: json

disturbance:
  force_n: 3.0
  start_s: 25.0
  end_s: 26.5
  duration_s: 40.0
  network: thesis_table5.1
  feedback_gain: 2.0
  s_min_n: -0.3
  sweep_fraction: 0.25
  grip_law: eqs_6_5_to_6_7
  before_window_s: 5.0
  figure_window_s: [20.0, 40.0]
  phase_map_onsets: 8
  figures: true

size_sweep:
  rotate_diameters_mm: [50.0, 60.0, 75.0]
  lift_diameters_mm: [50.0, 60.0, 75.0, 80.0]
  duration_s: 48.0
  settle_cycles: 1
  timestep_s: 0.001
  feedback_gain: 28.0
  back_duration_s: 2.5
  velocity_gain: 0.031
  lift_gain: 0.0006
  min_normal_force_n: 2.0
  friction_safety: 1.4
  object_mass_kg: 0.05
  rotate_object_length_m: 0.08
  lift_object_length_m: 0.36
  lift_grasp_offset_m: 0.12
  lift_grasp_depth_m: 0.1
  lift_feedback_gain: 20.0
  lift_back_duration_s: 0.8
  slide_diameters_mm: [60.0]
  drop_distance_m: 0.03
  max_tilt_rad: 0.5

robot_hand:
  hands: [allegro_right]
  duration_s: 60.0
  filmstrip_frames: 6
  fsr_threshold_n: null

report: {title: fingergait report, figure_max_width_px: 1200, max_figures_per_section: 8, max_table_rows: 400}
