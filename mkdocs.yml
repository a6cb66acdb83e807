site_name: vpf-qp
site_description: Real-time obstacle avoidance for manipulators beside people, an improved velocity potential field resolved by a per-step QP.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false            # no Google Fonts: the site works offline
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
    - toc.follow
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - pymdownx.superfences

# MathJax renders the LaTeX that arithmatex marks up (\( \) and \[ \], MathJax 3's defaults).
# Building needs no network; reading the equations in a browser loads MathJax from this URL.
extra_javascript:
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - Overview: concepts.md
      - Velocity fields: fields.md
      - The velocity QP: qp.md
      - Virtual target: virtual_target.md
      - Module contracts: internals.md
  - Tutorial: tutorial.md
  - Scenarios: scenarios.md
  - Safety: safety.md
  - Safety results: safety_results.md
  - 3D replay: replay.md
  - Table 1 results: table1.md
  - Guarantees: guarantees.md
  - Benchmarks: benchmarks.md
  - Figures: figures.md
  - API reference:
      - api/index.md
      - vpf_qp.planner: api/planner.md
      - vpf_qp.config: api/config.md
      - vpf_qp.geometry: api/geometry.md
      - vpf_qp.sim: api/sim.md
      - vpf_qp.scenarios: api/scenarios.md
      - vpf_qp.metrics: api/metrics.md
      - vpf_qp.solvers: api/solvers.md
      - vpf_qp.robots: api/robots.md
      - vpf_qp.errors: api/errors.md
      - vpf_qp.plots: api/plots.md
      - vpf_qp.replay: api/replay.md
      - vpf_qp.tracking: api/tracking.md
      - vpf_qp.ssm: api/ssm.md
      - Stages of a step:
          - vpf_qp.distance: api/distance.md
          - vpf_qp.fields: api/fields.md
          - vpf_qp.oscillation: api/oscillation.md
          - vpf_qp.virtual_target: api/virtual_target.md
          - vpf_qp.detour: api/detour.md
          - vpf_qp.tasks: api/tasks.md
          - vpf_qp.limits: api/limits.md
          - vpf_qp.qp: api/qp.md
          - vpf_qp.escape: api/escape.md
          - vpf_qp.validation: api/validation.md
