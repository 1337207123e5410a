site_name: hcmpc
site_description: Heterogeneously constrained MPC with closed-loop performance certificates
docs_dir: docs
site_dir: site
strict: true
theme:
  name: !ENV [HCMPC_DOCS_THEME, mkdocs]   # HCMPC_DOCS_THEME=material with mkdocs-material installed
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Reading a certificate report: certificates.md
  - Choosing horizons and decay rates: horizons.md
  - Invariant sets: invariant-sets.md
  - Setpoints and input rates: setpoints.md
  - Soft constraints: soft-constraints.md
  - Disturbances and plant mismatch: disturbances.md
  - "Worked example: setpoint, disturbance, soft tail": worked-example.md
  - "Horizon design: sweeps": sweep.md
  - python-control, pandas and figures: interop.md
  - Deploying (C export): deploying.md
  - Trust and faults: trust-and-faults.md
  - Reference:
      - Configuration: configuration.md
      - Command line: cli.md
      - Solver options: solvers.md
      - Python API: api.md
  - The paper:
      - Citation: citation.md
      - Reproduction: reproduction.md
      - Scalar cross-check: crosscheck-scalar.md
      - Benchmarks: benchmarks.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
hooks:
  - tools/docs_hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            merge_init_into_class: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
