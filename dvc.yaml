# The pipeline as DVC sees it: one stage per module, the same names as `fingergait stage NAME`
# and the params.yaml sections. Each stage lists exactly the code it imports (tests/test_dvc.py
# checks this against the import graph), the data it reads and the params sections it uses.
# Outputs are not cached (cache: false): DVC records their hashes in dvc.lock and skips
# unchanged stages; the files themselves stay plain files under derived/ and reports/.
stages:
  demo-data:
    # Writes the embedded demo study only when ${study.raw} holds no study yet, so a user's own
    # data (or an edited demo file) is never overwritten; persist keeps DVC from deleting it.
    cmd: fingergait demo-data ${study.raw} --seed ${study.demo_seed} --if-missing
    deps:
      - pipeline/atomic.py
      - pipeline/demo.py
      - pipeline/demo_grasp.py
      - pipeline/demo_rotate.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/pattern.py
      - pipeline/rawio.py
    params:
      - study.demo_seed
    outs:
      - ${study.raw}:
          persist: true
          cache: false

  validate:
    cmd: fingergait stage validate --raw ${study.raw} --out . --params params.yaml
    deps:
      - ${study.raw}
      - pipeline/atomic.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/params.py
      - pipeline/progress.py
      - pipeline/rawio.py
      - pipeline/stage.py
      - pipeline/validate.py
    params:
      - validate
    outs:
      - derived/validate:
          cache: false

  grasp:
    cmd: fingergait stage grasp --raw ${study.raw} --out . --params params.yaml
    deps:
      - ${study.raw}
      - pipeline/atomic.py
      - pipeline/emg.py
      - pipeline/errors.py
      - pipeline/force.py
      - pipeline/grasp.py
      - pipeline/grasp_figures.py
      - pipeline/layout.py
      - pipeline/params.py
      - pipeline/progress.py
      - pipeline/rawio.py
      - pipeline/stage.py
      - pipeline/stats.py
      - pipeline/validate.py
    params:
      - grasp
      - validate
    # Listed one by one: DVC metrics may not sit inside a tracked output folder.
    outs:
      - derived/grasp/precontact.csv:
          cache: false
      - derived/grasp/bonferroni.csv:
          cache: false
      - derived/grasp/grasps.csv:
          cache: false
      - derived/grasp/mixed_model.csv:
          cache: false
      - derived/grasp/significance_grid.csv:
          cache: false
      - derived/grasp/methods.json:
          cache: false
      - derived/grasp/figures:
          cache: false
    metrics:
      - derived/grasp/summary.json:
          cache: false

  contact:
    cmd: fingergait stage contact --raw ${study.raw} --out . --params params.yaml
    deps:
      - ${study.raw}
      - pipeline/atomic.py
      - pipeline/binarize.py
      - pipeline/contact.py
      - pipeline/contact_figures.py
      - pipeline/cycles.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/rawio.py
      - pipeline/stage.py
    params:
      - contact
    outs:
      - derived/contact:
          cache: false

  cpg:
    # One fit per subject and condition; each depends on its own typical pattern only.
    foreach: ${study.items}
    do:
      cmd: fingergait stage cpg --out . --params params.yaml --only ${item}
      deps:
        - derived/contact/patterns/${item}.csv
        - pipeline/atomic.py
        - pipeline/errors.py
        - pipeline/params.py
        - pipeline/pattern.py
        - pipeline/progress.py
        - pipeline/stage.py
        - sim/cpg.py
        - sim/cpg_figures.py
        - sim/matsuoka.py
      params:
        - cpg
      outs:
        - derived/cpg/${item}.json:
            cache: false
        - derived/cpg/figures/${item}.png:
            cache: false

  fingertip:
    # The dm_control validation run of each fitted network against its human pattern.
    foreach: ${study.items}
    do:
      cmd: fingergait stage fingertip --out . --params params.yaml --only ${item}
      deps:
        - derived/cpg/${item}.json
        - derived/contact/patterns/${item}.csv
        - pipeline/atomic.py
        - pipeline/binarize.py
        - pipeline/contact.py
        - pipeline/contact_figures.py
        - pipeline/cycles.py
        - pipeline/errors.py
        - pipeline/layout.py
        - pipeline/params.py
        - pipeline/pattern.py
        - pipeline/progress.py
        - pipeline/rawio.py
        - pipeline/stage.py
        - sim/fingertip.py
        - sim/fingertip_figures.py
        - sim/fingertip_model.py
        - sim/matsuoka.py
        - sim/physics_util.py
        - sim/render.py
      params:
        - fingertip
        - contact
      outs:
        - derived/sim/${item}/fsr.mcap:
            cache: false
        - derived/sim/${item}/details.json:
            cache: false
        - derived/sim/${item}/figures:
            cache: false
      metrics:
        - derived/sim/${item}/metrics.json:
            cache: false

  disturbance:
    cmd: fingergait stage disturbance --out . --params params.yaml
    deps:
      - pipeline/atomic.py
      - pipeline/binarize.py
      - pipeline/contact.py
      - pipeline/contact_figures.py
      - pipeline/cycles.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/rawio.py
      - pipeline/stage.py
      - sim/disturbance.py
      - sim/fingertip.py
      - sim/fingertip_figures.py
      - sim/fingertip_model.py
      - sim/matsuoka.py
      - sim/physics_util.py
      - sim/render.py
    params:
      - disturbance
      - fingertip
    outs:
      - derived/disturbance:
          cache: false
    metrics:
      - derived/sim/disturbance.json:
          cache: false

  size_sweep:
    cmd: fingergait stage size_sweep --out . --params params.yaml
    deps:
      - pipeline/atomic.py
      - pipeline/errors.py
      - pipeline/params.py
      - pipeline/pattern.py
      - pipeline/progress.py
      - pipeline/stage.py
      - sim/hand_figures.py
      - sim/hand_model.py
      - sim/matsuoka.py
      - sim/size_sweep.py
    params:
      - size_sweep
    outs:
      - derived/size_sweep:
          cache: false
      - derived/sim/size_sweep.csv:
          cache: false
    metrics:
      - derived/sim/size_sweep.json:
          cache: false

  report:
    cmd: fingergait stage report --raw ${study.raw} --out . --params params.yaml
    deps:
      - ${study.raw}/dataset_description.json
      - derived/validate
      - derived/grasp
      - derived/contact
      - derived/cpg
      - derived/sim
      - derived/disturbance
      - derived/size_sweep
      - pipeline/atomic.py
      - pipeline/errors.py
      - pipeline/layout.py
      - pipeline/methods.py
      - pipeline/params.py
      - pipeline/progress.py
      - pipeline/provenance.py
      - pipeline/report.py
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
      - report
    outs:
      - reports:
          cache: false
