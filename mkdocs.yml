# The documentation site: `mkdocs serve` to preview it locally (python -m sensorless.docs
# does the same), `mkdocs build --strict` to build it into ./site (tests/test_docs_site.py
# builds it in CI). MkDocs Material + mkdocstrings: Markdown pages that GitHub renders too,
# the API reference from the numpydoc docstrings, and tutorials executed at build time.
site_name: sensorless
site_description: Position/force control of robot manipulators without force and velocity sensors
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false          # no web fonts: the site makes no request outside itself
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.integrate        # the page's contents in the left column: wider pages for tables and code
    - content.code.copy
    - search.highlight
  palette:
    primary: indigo

extra_css:
  - stylesheets/extra.css

exclude_docs: |
  *.py
  _hooks/

hooks:
  - docs/_hooks/links.py

plugins:
  - search
  - markdown-exec
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            separate_signature: true
            show_signature_annotations: false
            merge_init_into_class: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.tabbed:
      alternate_style: true

nav:
  - Home: index.md
  - Getting started: getting-started/index.md
  - Tutorials:
      - Reproduce the paper: tutorials/reproduce-the-paper.md
      - Your own arm from a URDF: tutorials/urdf-arm.md
      - The controller in your 1 kHz loop: tutorials/realtime-loop.md
      - A sweep on Dask: tutorials/dask-sweep.md
      - Online identification: tutorials/identification.md
  - How-to guides:
      - Tune the observer for your encoders: howto/tune-observer.md
      - Compare estimators fairly: howto/compare-estimators.md
      - Read a report: howto/read-a-report.md
      - Run and resume sweeps: sweeps.md
      - Add an observer, controller, robot or surface: extending.md
  - Explanations:
      - Conventions and the sign of λ: explanations/conventions.md
      - The model and the paper's equations: model.md
      - Notation: notation.md
      - Planar n-link arms: planar-scenarios.md
      - Arms in 3-D: spatial.md
      - Compliant contact in 3-D: contact.md
      - Tasks in phases (approach, touch, press, slide, leave): tasks.md
      - Real sensors and contact: explanations/realistic.md
      - MuJoCo as the plant: explanations/mujoco.md
      - Online identification: identification.md
      - The comparison: comparison.md
      - How the comparison is made fair: comparison-method.md
      - How the code is built: explanations/architecture.md
  - Reference:
      - Python API: reference/api.md
      - Scenario settings: scenario-reference.md
      - Command line: reference/cli.md
      - Exit codes: reference/exit-codes.md
      - Output files: reference/file-formats.md
      - Performance: reference/performance.md
  - Changelog: about/changelog.md
