site_name: pdtorch
site_description: Policy derivation for critic-only RL in continuous action spaces
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  font: false  # no web fonts: the site builds and reads offline
hooks:
  - scripts/docs_hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
            docstring_style: sphinx
            members_order: source
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Running: running.md
  - Reproducibility: reproducibility.md
  - Extending: extending.md
  - The library:
      - library/index.md
      - Tutorial: library/tutorial.md
  - Studies:
      - studies/index.md
      - Resolution: studies/resolution.md
      - Smoothness: studies/smoothness.md
      - Action dimension: studies/action-dimension.md
      - Critic improvement: studies/critic-improvement.md
      - Gymnasium: studies/gymnasium.md
      - Optimality: studies/optimality.md
  - Reference:
      - Command line: reference/cli.md
      - Config keys: reference/config.md
      - Tables: reference/tables.md
      - Metrics: reference/metrics.md
      - Systems: reference/systems.md
      - Representations: reference/representations.md
      - Python API: reference/api.md
  - Development:
      - development/index.md
      - How it works: design.md
      - Benchmarks: development/benchmarks.md
  - Changelog: changelog.md
