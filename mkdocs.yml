# The documentation site: mkdocs build --strict (CI builds it; tests/test_docs.py too).
site_name: ipwec
site_description: Models, identification and sim-to-real diagnosis for an inverted-pendulum wave energy converter bench
docs_dir: docs
strict: true
# docs/hooks.py is the build's own code, not a page
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py

theme:
  name: material
  # the system's fonts: the pages load nothing from off the machine
  font: false
  features:
    - navigation.sections
    - content.code.copy
    - search.suggest

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - attr_list
  - pymdownx.superfences
  - pymdownx.highlight
  # LaTeX math: $...$ inline, $$...$$ display; kept as TeX in \( \) / \[ \] spans
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true

nav:
  - Home: index.md
  - The model:
      - Equations: model.md
      - Parameters and units: parameters.md
      - Trial files and sensors: trials.md
  - Using ipwec:
      - Identification: identification.md
      - Effects and the gap diagnosis: effects.md
      - Reproducing the original study: reproduction.md
      - Linear validity, frequency response, power: analysis.md
      - Command line: cli.md
      - REST API: api.md
      - Dashboard: dashboard.md
      - Deployment: deployment.md
  - Evidence:
      - Benchmarks: benchmarks.md
  - Development: development.md
  - Python API reference:
      - reference/index.md
      - Parameters and effects: reference/core.md
      - Simulation: reference/sim.md
      - Trials and signals: reference/data.md
      - Identification: reference/identification.md
      - Gap diagnosis: reference/gap.md
      - Analyses: reference/analysis.md
