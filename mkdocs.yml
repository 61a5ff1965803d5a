# The documentation site: `make docs` builds it into site/ (strict: a broken link, a missing page or a
# missing reference fails the build); `mkdocs serve` serves it while you edit. Offline by construction:
# no web fonts, the search and every script bundled, pages that open from file:// (the offline plugin).
site_name: neuralpd
site_description: Adaptive neural PD control experiments for mobile manipulators
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - search.highlight
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo

plugins:
  - search
  - offline
  - gen-files:
      scripts:
        - docs/gen_reference.py
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

exclude_docs: |
  gen_reference.py
  results/make_pages.py

nav:
  - Home: index.md
  - Getting started:
      - Install: getting-started/install.md
      - A first experiment: getting-started/first-experiment.md
      - A first comparison: getting-started/first-comparison.md
  - Guides:
      - Specs and overrides: guides/specs.md
      - Running experiments: guides/running.md
      - Controllers and plugins: guides/controllers.md
      - Trajectories: guides/trajectories.md
      - Disturbances and the identified plant: guides/disturbances.md
      - Robots and URDF: guides/robots.md
      - Seeds, sweeps, tuning and Dask: guides/studies.md
      - Statistics and comparisons: guides/statistics.md
      - Reproducing the paper: guides/paper.md
      - Sim-to-real: guides/sim2real.md
      - Your own robot's logs: guides/robot-logs.md
      - The dynamics plant: guides/dynamics.md
      - Gymnasium, vector env and SB3: guides/gym.md
      - From Python: guides/python-api.md
      - Outputs and viewers: guides/outputs.md
  - Reference:
      - Command line: reference/cli.md
      - Spec: reference/spec.md
      - Kinds: reference/kinds.md
      - Python API: reference/api.md
      - File formats: reference/files.md
      - Exit codes: reference/exit-codes.md
  - Results:
      - results/index.md
      - The paper: results/paper.md
      - Sim-to-real: results/sim2real.md
      - Tuning studies: results/studies.md
      - Robustness: results/robustness.md
      - Dynamics: results/dynamics.md
      - Reinforcement learning: results/rl.md
      - Speed: results/bench.md
  - Design:
      - Architecture: design/architecture.md
      - Extending neuralpd: design/extending.md
      - Testing: design/testing.md
      - Where the time goes: design/performance.md
      - Compatibility: design/compatibility.md
  - Changelog: changelog.md

extra:
  # the offline plugin's search shim, vendored (it would load it from unpkg.com)
  polyfills:
    - assets/javascripts/iframe-worker-shim.js
