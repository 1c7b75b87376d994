site_name: jaxnav
site_description: Differentiable nonlinear filters and smoothers for IMU/GPS (INS/GNSS) integration, in JAX
docs_dir: docs
hooks: [docs/hooks.py]
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.suggest]
  palette:
    - scheme: default
      toggle: {icon: material/weather-night, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/weather-sunny, name: Light mode}
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc: {permalink: true}
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets: {base_path: ["."], check_paths: true}
  - pymdownx.arithmatex: {generic: true}
plugins:
  - search
  - mkdocs-jupyter: {include: ["notebooks/*.ipynb"], execute: false, include_source: true}
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            extensions: [docs/sphinx_roles.py:SphinxRoles]
            docstring_options: {warn_unknown_params: false, warn_missing_types: false}
            show_source: false
            show_root_heading: true
            members_order: source
            show_if_no_docstring: true
            show_signature_annotations: false
            separate_signature: true
            filters: ["!^_"]
            heading_level: 2
not_in_nav: |
  /benchmark-results/**
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts and conventions: concepts.md
  - Guides:
      - Gaussian filters and smoothers: guides/gaussian.md
      - Particle filters: guides/particles.md
      - Adaptive and NN-aided filters: guides/adaptive.md
      - INS/GNSS models and simulation: guides/ins.md
      - Post-processing and calibration: guides/post-calibration.md
      - Tuning and sweeps: guides/tuning.md
      - Scaling out: guides/scaling.md
      - Processing your own logs: guides/processing.md
  - Notebooks:
      - The Gaussian core: notebooks/tour_gaussian_core.ipynb
      - An INS tour: notebooks/tour_ins.ipynb
      - Tuning, particle filters and sweeps: notebooks/tour_tuning_and_particles.ipynb
      - Post-processing two IMUs: notebooks/tour_post_processing.ipynb
      - Noise characterization and calibration: notebooks/tour_calibration.ipynb
      - A simulated survey, end to end: notebooks/process_simulated_survey.ipynb
      - A real log: notebooks/process_real_drive.ipynb
  - Architecture: architecture.md
  - Numerics and testing: numerics.md
  - Performance: performance.md
  - Results: results.md
  - API reference:
      - jaxnav: api/index.md
      - jaxnav.core: api/core.md
      - jaxnav.filters: api/filters.md
      - jaxnav.smoothers: api/smoothers.md
      - jaxnav.nav: api/nav.md
      - jaxnav.sim: api/sim.md
      - jaxnav.post: api/post.md
      - jaxnav.calib: api/calib.md
      - jaxnav.learn: api/learn.md
      - jaxnav.io: api/io.md
      - jaxnav.process: api/process.md
      - jaxnav.experiments: api/experiments.md
  - References: references.md
  - Changelog: changelog.md
