site_name: qprover
site_description: Model-based trajectory and traction control of skid-steering rovers on soft soil
repo_url: ""
docs_dir: docs
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
extra_javascript:
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src, .]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
nav:
  - Home: index.md
  - User guide: user-guide.md
  - Theory: theory.md
  - Wong-Reece model: wong-reece.md
  - Simulator: simulator.md
  - Control: control.md
  - Estimation: estimation.md
  - Allocation: allocation.md
  - Stability: stability.md
  - Robustness: robustness.md
  - Metrics: metrics.md
  - Results: results.md
  - API: api.md
validation:
  links:
    anchors: warn
