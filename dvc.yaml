# The pipeline as DVC sees it: one stage per module, the same names as `fingergait stage NAME`
# and the params.yaml sections. Each stage lists exactly the code it imports (tests/test_dvc.py
# checks this against the import graph), the data it reads and the params it uses.
# Every output is cached: `dvc checkout` after a `git checkout` restores that commit's study,
# derived files and report, `dvc push`/`dvc pull` share them through a remote, and `dvc exp`
# keeps each experiment's. The stages' summaries are DVC metrics and the key figures and tables
# DVC plots (end of file), so `dvc metrics diff`, `dvc exp show` and `dvc plots diff` compare runs.
#
# Per subject: validate, grasp, contact and cpg are split. `<stage>@<item>` runs
# `fingergait stage <stage> --only <item>` (the expensive part: read and analyse that subject's
# runs, or fit its network) and writes derived/<stage>/parts/<item>... (cpg: derived/cpg/<item>.json);
# `<stage>-collect` runs `fingergait stage <stage> --collect` (cheap: the stage's tables,
# statistics across subjects and figures, from the parts), whose code is its own module
# (<module>_collect), so a figure module is a dependency of its collect only. A part rewritten
# with the same bytes leaves its collect alone. fingertip runs per SUBJECT_CONDITION. The items
# are listed in params.yaml's study section, which `fingergait study` writes from the study folder.
stages:
  raw:
    # The study's recordings, tracked the way a lab tracks its raw data: DVC caches what
    # ${study.raw} holds as this stage's output (`dvc push`/`pull` share it, `dvc checkout` restores
    # it) and never deletes it (persist). The command writes the embedded demo study only into a
    # folder without one, so a lab's own data is never overwritten. New or changed files there
    # rerun this stage, a no-op that records the study's new state in dvc.lock (what `dvc add`
    # would do), and then the stages that read them.
    cmd: fingergait demo-data ${study.raw} --seed ${study.demo_seed} --if-missing
    deps:
      - pipeline/atomic.py
      - pipeline/demo.py
      - pipeline/demo_grasp.py
      - pipeline/demo_rotate.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/mcap_integrity.py
      - pipeline/pattern.py
      - pipeline/protoblocks.py
      - pipeline/rawio.py
    params:
      - study.demo_seed
    outs:
      - ${study.raw}:
          persist: true

  validate:
    # Every run of one subject read and checked against the raw data contract.
    foreach: ${study.subjects}
    do:
      cmd: fingergait stage validate --raw ${study.raw} --out . --params params.yaml --only ${item}
      deps:
        - ${study.raw}/dataset_description.json
        - ${study.raw}/sub-${item}
        - pipeline/atomic.py
        - pipeline/contract.py
        - pipeline/errors.py
        - pipeline/layout.py
        - pipeline/mcap_integrity.py
        - pipeline/params.py
        - pipeline/progress.py
        - pipeline/protoblocks.py
        - pipeline/rawio.py
        - pipeline/settings.py
        - pipeline/stage.py
        - pipeline/validate.py
      params:
        - validate
        - contact.reference_channel
      outs:
        - derived/validate/parts/${item}.json

  validate-collect:
    # The study's own defects (names, participants.tsv) and the subjects' parts: the run index and QC.
    cmd: fingergait stage validate --raw ${study.raw} --out . --params params.yaml --collect
    deps:
      - ${study.raw}
      - derived/validate/parts
      - pipeline/atomic.py
      - pipeline/contract.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/mcap_integrity.py
      - pipeline/params.py
      - pipeline/progress.py
      - pipeline/protoblocks.py
      - pipeline/rawio.py
      - pipeline/settings.py
      - pipeline/stage.py
      - pipeline/validate.py
    params:
      - validate
      - contact.reference_channel
      - study.subjects
    outs:
      - derived/validate/recordings.csv
      - derived/validate/qc.json

  grasp:
    # Force, EMG and pre-contact windows of one subject's grasp runs.
    foreach: ${study.grasp_subjects}
    do:
      cmd: fingergait stage grasp --raw ${study.raw} --out . --params params.yaml --only ${item}
      deps:
        - ${study.raw}/dataset_description.json
        - ${study.raw}/sub-${item}
        - pipeline/atomic.py
        - pipeline/contract.py
        - pipeline/emg.py
        - pipeline/errors.py
        - pipeline/force.py
        - pipeline/grasp.py
        - pipeline/grasp_trials.py
        - pipeline/layout.py
        - pipeline/mcap_integrity.py
        - pipeline/params.py
        - pipeline/progress.py
        - pipeline/protoblocks.py
        - pipeline/rawio.py
        - pipeline/settings.py
        - pipeline/stage.py
      params:
        - grasp
        - validate
      outs:
        - derived/grasp/parts/${item}.json

  grasp-collect:
    # The contract tables, ANOVA + Bonferroni, the mixed model across subjects and the figures.
    cmd: fingergait stage grasp --raw ${study.raw} --out . --params params.yaml --collect
    deps:
      - ${study.raw}/dataset_description.json
      - ${study.raw}/participants.tsv
      - derived/grasp/parts
      - pipeline/atomic.py
      - pipeline/contract.py
      - pipeline/emg.py
      - pipeline/errors.py
      - pipeline/force.py
      - pipeline/grasp.py
      - pipeline/grasp_collect.py
      - pipeline/grasp_figures.py
      - pipeline/grasp_statistics.py
      - pipeline/grasp_trials.py
      - pipeline/layout.py
      - pipeline/mcap_integrity.py
      - pipeline/params.py
      - pipeline/progress.py
      - pipeline/protoblocks.py
      - pipeline/rawio.py
      - pipeline/settings.py
      - pipeline/stage.py
      - pipeline/stats.py
    params:
      - grasp
      - validate
      - study.grasp_subjects
    # Listed one by one: DVC metrics may not sit inside a tracked output folder.
    outs:
      - derived/grasp/precontact.csv
      - derived/grasp/bonferroni.csv
      - derived/grasp/grasps.csv
      - derived/grasp/mixed_model.csv
      - derived/grasp/significance_grid.csv
      - derived/grasp/methods.json
      - derived/grasp/figures
    metrics:
      - derived/grasp/summary.json

  contact:
    # One subject and condition (key) of subject (item): cycles, typical pattern, raster figures.
    foreach: ${study.items}
    do:
      cmd: fingergait stage contact --raw ${study.raw} --out . --params params.yaml --only ${key}
      deps:
        - ${study.raw}/dataset_description.json
        - ${study.raw}/sub-${item}
        - pipeline/atomic.py
        - pipeline/binarize.py
        - pipeline/contact.py
        - pipeline/contact_analysis.py
        - pipeline/contract.py
        - pipeline/cycles.py
        - pipeline/errors.py
        - pipeline/layout.py
        - pipeline/mcap_integrity.py
        - pipeline/params.py
        - pipeline/pattern.py
        - pipeline/progress.py
        - pipeline/protoblocks.py
        - pipeline/rawio.py
        - pipeline/settings.py
        - pipeline/stage.py
      params:
        - contact
      outs:
        - derived/contact/parts/${key}
        - derived/contact/patterns/${key}.csv

  contact-collect:
    # cycles.csv, typical_patterns.csv, summary and the figures across subjects.
    cmd: fingergait stage contact --raw ${study.raw} --out . --params params.yaml --collect
    deps:
      - ${study.raw}/dataset_description.json
      - ${study.raw}/participants.tsv
      - derived/contact/parts
      - pipeline/atomic.py
      - pipeline/binarize.py
      - pipeline/contact.py
      - pipeline/contact_analysis.py
      - pipeline/contact_collect.py
      - pipeline/contact_figures.py
      - pipeline/contract.py
      - pipeline/cycles.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/mcap_integrity.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/protoblocks.py
      - pipeline/rawio.py
      - pipeline/settings.py
      - pipeline/stage.py
    params:
      - contact
      - study.items
    outs:
      - derived/contact/cycles.csv
      - derived/contact/typical_patterns.csv
      - derived/contact/methods.json
      - derived/contact/figures
    metrics:
      - derived/contact/summary.json

  cpg:
    # One fit per subject and condition; each depends on its own typical pattern only. A subject
    # without a network (no kept cycle, or a failed fit) gets a placeholder {"no_network": why}.
    foreach: ${study.items}
    do:
      cmd: fingergait stage cpg --out . --params params.yaml --only ${key}
      deps:
        - derived/contact/patterns/${key}.csv
        - pipeline/atomic.py
        - pipeline/contract.py
        - pipeline/errors.py
        - pipeline/params.py
        - pipeline/pattern.py
        - pipeline/progress.py
        - pipeline/settings.py
        - pipeline/stage.py
        - sim/cpg.py
        - sim/cpg_fit.py
        - sim/matsuoka.py
        - sim/matsuoka_kernel.py
      params:
        - cpg
        - contact.reference_channel
      # The fit's numbers (pattern_error, period_s, tau, beta, ...) are its metrics.
      metrics:
        - derived/cpg/${key}.json

  cpg-collect:
    # The fits' summary (quality, a QC note per subject without a network) and a figure per fitted
    # network (Fig. 5.2), from every item's cpg file: in derived/cpg_fits, since a stage's outputs
    # may not lie inside the folder it reads.
    cmd: fingergait stage cpg --out . --params params.yaml --collect
    deps:
      - derived/contact/patterns
      - derived/cpg
      - pipeline/atomic.py
      - pipeline/contract.py
      - pipeline/errors.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/settings.py
      - pipeline/stage.py
      - sim/cpg.py
      - sim/cpg_collect.py
      - sim/cpg_figures.py
      - sim/cpg_fit.py
      - sim/matsuoka.py
      - sim/matsuoka_kernel.py
    params:
      - cpg
      - study.items
    outs:
      - derived/cpg_fits/figures
    metrics:
      - derived/cpg_fits/summary.json

  fingertip:
    # The dm_control validation run of each fitted network against its human pattern. For a subject
    # with a cpg placeholder ({"no_network": why}) the JSON files say the same, nothing is simulated
    # and figures/ is empty.
    foreach: ${study.items}
    do:
      cmd: fingergait stage fingertip --out . --params params.yaml --only ${key}
      deps:
        - derived/cpg/${key}.json
        - derived/contact/patterns/${key}.csv
        - pipeline/atomic.py
        - pipeline/binarize.py
        - pipeline/contact_analysis.py
        - pipeline/contract.py
        - pipeline/cycles.py
        - pipeline/errors.py
        - pipeline/layout.py
        - pipeline/mcap_integrity.py
        - pipeline/params.py
        - pipeline/pattern.py
        - pipeline/progress.py
        - pipeline/protoblocks.py
        - pipeline/rawio.py
        - pipeline/settings.py
        - pipeline/stage.py
        - sim/contact_kernel.py
        - sim/contact_sensing.py
        - sim/fingertip.py
        - sim/fingertip_figures.py
        - sim/fingertip_model.py
        - sim/fingertip_rotation.py
        - sim/grasp_force.py
        - sim/matsuoka.py
        - sim/matsuoka_kernel.py
        - sim/physics_clock.py
        - sim/physics_util.py
        - sim/render.py
        - sim/vec3.py
      params:
        - fingertip
        - contact
      # fsr.mcap, the simulated contact log, exists only where a network was simulated (a subject
      # the cpg stage gave a placeholder has none): DVC cannot declare a file a run may not write.
      outs:
        - derived/sim/${key}/details.json
        - derived/sim/${key}/figures
      metrics:
        - derived/sim/${key}/metrics.json

  disturbance:
    cmd: fingergait stage disturbance --out . --params params.yaml
    deps:
      - pipeline/atomic.py
      - pipeline/binarize.py
      - pipeline/contact_analysis.py
      - pipeline/contract.py
      - pipeline/cycles.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/mcap_integrity.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/protoblocks.py
      - pipeline/rawio.py
      - pipeline/settings.py
      - pipeline/stage.py
      - sim/contact_kernel.py
      - sim/contact_sensing.py
      - sim/disturbance.py
      - sim/disturbance_analysis.py
      - sim/fingertip.py
      - sim/fingertip_figures.py
      - sim/fingertip_model.py
      - sim/fingertip_rotation.py
      - sim/grasp_force.py
      - sim/matsuoka.py
      - sim/matsuoka_kernel.py
      - sim/physics_clock.py
      - sim/physics_util.py
      - sim/render.py
      - sim/vec3.py
    params:
      - disturbance
      - fingertip
    outs:
      - derived/disturbance
    metrics:
      - derived/sim/disturbance.json

  size_sweep:
    cmd: fingergait stage size_sweep --out . --params params.yaml
    deps:
      - pipeline/atomic.py
      - pipeline/contract.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/mcap_integrity.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/protoblocks.py
      - pipeline/rawio.py
      - pipeline/settings.py
      - pipeline/stage.py
      - sim/contact_kernel.py
      - sim/contact_sensing.py
      - sim/grasp_force.py
      - sim/hand_figures.py
      - sim/hand_model.py
      - sim/hands/__init__.py
      - sim/matsuoka.py
      - sim/matsuoka_kernel.py
      - sim/physics_clock.py
      - sim/physics_util.py
      - sim/size_sweep.py
      - sim/size_sweep_analysis.py
      - sim/vec3.py
    params:
      - size_sweep
    outs:
      - derived/size_sweep
      - derived/sim/size_sweep.csv
    metrics:
      - derived/sim/size_sweep.json

  robot_hand:
    # Each fitted network on each robot hand of robot_hand.hands: the fingertip stage's run with a
    # described hand (sim/hands/) in place of the free fingertips. A subject the cpg stage left
    # without a network gets its placeholder, as in fingertip.
    matrix:
      hand: ${robot_hand.hands}
      item: ${study.items}
    cmd: fingergait stage robot_hand --out . --params params.yaml --only ${item.hand}/${item.item}
    deps:
      - derived/cpg/${item.item}.json
      - derived/contact/patterns/${item.item}.csv
      - pipeline/atomic.py
      - pipeline/binarize.py
      - pipeline/contact_analysis.py
      - pipeline/contract.py
      - pipeline/cycles.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/mcap_integrity.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/protoblocks.py
      - pipeline/rawio.py
      - pipeline/settings.py
      - pipeline/stage.py
      - sim/contact_kernel.py
      - sim/contact_sensing.py
      - sim/fingertip.py
      - sim/fingertip_figures.py
      - sim/fingertip_model.py
      - sim/fingertip_rotation.py
      - sim/grasp_force.py
      - sim/hands/__init__.py
      - sim/hands/allegro/__init__.py
      - sim/hands/description_file.py
      - sim/hands/rotation.py
      - sim/hands/scene.py
      - sim/hands/shadow.py
      - sim/matsuoka.py
      - sim/matsuoka_kernel.py
      - sim/physics_clock.py
      - sim/physics_util.py
      - sim/render.py
      - sim/robot_hand.py
      - sim/vec3.py
      - sim/hands/allegro/hand.yaml
      - sim/hands/allegro/right_hand.xml
    params:
      - robot_hand
      - fingertip
      - contact
    outs:
      - derived/robot_hand/${item.hand}/${item.item}/details.json
      - derived/robot_hand/${item.hand}/${item.item}/figures
    metrics:
      - derived/robot_hand/${item.hand}/${item.item}/metrics.json

  report:
    cmd: fingergait stage report --raw ${study.raw} --out . --params params.yaml
    deps:
      - ${study.raw}/dataset_description.json
      - derived/validate
      - derived/grasp
      - derived/contact
      - derived/cpg
      - derived/cpg_fits
      - derived/sim
      - derived/disturbance
      - derived/size_sweep
      - derived/robot_hand
      - pipeline/atomic.py
      - pipeline/contract.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/methods.py
      - pipeline/params.py
      - pipeline/progress.py
      - pipeline/provenance.py
      - pipeline/report.py
      - pipeline/settings.py
      - pipeline/stage.py
      - pipeline/templates
    # The report's provenance records every stage's parameters, so it depends on all of them.
    params:
      - validate
      - grasp
      - contact
      - cpg
      - fingertip
      - disturbance
      - size_sweep
      - robot_hand
      - report
    outs:
      - reports

# What `dvc plots show` / `dvc plots diff` draw for each revision or experiment: the key figures
# side by side, and the tables a comparison reads as curves.
plots:
  - derived/grasp/figures
  - derived/contact/figures/typical_patterns.png
  - derived/contact/figures/cycle_durations.png
  - derived/disturbance/figures/disturbance_phase_map.png
  - derived/size_sweep/figures/size_rotation_period.png
  - cycle durations (kept 0.7-0.8 s):
      template: scatter
      x: cycle
      y:
        derived/contact/cycles.csv: duration_s
  - periods against object size (Fig. 6.13):
      x: diameter_mm
      y:
        derived/sim/size_sweep.csv: [cycle_period_s, contact_period_s, noncontact_period_s]
