# The user guide (docs/*.md) and the API reference generated from the numpydoc docstrings.
# Build with `mkdocs build --strict` (warnings are errors; CI does that), preview with `mkdocs serve`.
site_name: puio
site_description: State and unknown-input estimation for singular (descriptor) LPV systems, Rust-accelerated
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.py

nav:
  - User guide:
      - index.md
      - Quick start: quickstart.md
      - The paper, step by step: paper.md
      - Building a column model: column.md
      - Designing an observer: observer.md
      - Estimating a nonlinear column: nonlinear-observer.md
      - Four temperature sensors: sensors.md
      - Operating points as plants run them: operating-points.md
      - Running on recorded data: recorded-data.md
      - Running beside a plant: online.md
      - Uncertainty of the estimates: uncertainty.md
      - When a sensor lies: diagnosis.md
      - Historian data, tuning and plots: historian.md
      - Serving estimates over OPC UA: serving.md
      - Scaling and batches: scaling.md
      - What stops a run: checks.md
      - The mathematics: mathematics.md
      - What puio reproduce draws: reproduce.md
      - Benchmarks: benchmarks.md
      - Benchmarks of the estimator in use: benchmarks-in-use.md
      - Developing puio: development.md
      - Renamed names: renamed.md
  - API reference:
      - api/index.md
      - Column models: api/column.md
      - Operating points and observability: api/operating-points.md
      - Descriptor and LPV systems: api/systems.md
      - Observer design: api/observer.md
      - Simulation and estimation: api/simulation.md
      - Historian data, tuning and plots: api/historian.md
      - Serving over OPC UA: api/serving.md
      - Diagnosis: api/diagnosis.md
      - Saving and loading: api/io.md
      - Errors: api/errors.md
      - Examples and reference implementation: api/examples.md

theme:
  name: mkdocs

markdown_extensions:
  - toc:
      permalink: true
  - admonition

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # griffe reads the sources statically (puio need not be importable; the compiled core's
          # stub _core.pyi stands in for the extension)
          paths: [python]
          options:
            # the Sphinx roles of the docstrings (:func:`simulate`) shown as code
            extensions: [docs/api/sphinx_roles.py]
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
